"""Friction perturbation of the simulator: bounded, non-negative, seeded."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.friction import friction_laws
from drake_crane.scenario import load_scenario
from drake_crane.simulation.uncertainty import dry_profiles, simulator_friction

SCENARIO = load_scenario("three_obstacles")
TRAVEL = (SCENARIO.limits.trolley_x, SCENARIO.limits.trolley_y, SCENARIO.limits.rope_length)


def test_nominal_is_exactly_cm():
    laws = simulator_friction(SCENARIO, 0.0, seed=5)
    cm = friction_laws(SCENARIO, "CM")
    for sim_axis, axis, (lo, hi) in zip(laws.axes, cm.axes, TRAVEL):
        for q in np.linspace(lo, hi, 13):
            c_pos, c_neg = axis.dry_bounds(q)
            assert sim_axis.dry_pos(q) == pytest.approx(c_pos, abs=1e-14)
            assert sim_axis.dry_neg(q) == pytest.approx(c_neg, abs=1e-14)
        assert (sim_axis.viscous_pos, sim_axis.viscous_neg) == (axis.viscous_pos, axis.viscous_neg)


@pytest.mark.parametrize("p", [0.02, 0.3, 1.0, 1.5])
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_perturbation_bounded_by_p_and_non_negative(p, seed):
    laws = simulator_friction(SCENARIO, p, seed)
    cm = friction_laws(SCENARIO, "CM")
    for sim_axis, axis, (lo, hi) in zip(laws.axes, cm.axes, TRAVEL):
        q = np.linspace(lo, hi, 101)
        for fn, nominal in ((sim_axis.dry_pos, axis.dry_bounds(q)[0]), (sim_axis.dry_neg, axis.dry_bounds(q)[1])):
            values = np.array([fn(v) for v in q])
            assert np.all(values >= 0.0)
            assert np.all(np.abs(values - nominal) <= p * nominal + 1e-12)
        assert sim_axis.viscous_pos == axis.viscous_pos


def test_seeded_and_varied():
    a = dry_profiles(simulator_friction(SCENARIO, 0.5, 3), SCENARIO)
    b = dry_profiles(simulator_friction(SCENARIO, 0.5, 3), SCENARIO)
    c = dry_profiles(simulator_friction(SCENARIO, 0.5, 4), SCENARIO)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert any(not np.allclose(a[k], c[k]) for k in a if "dry" in k)
    nominal = dry_profiles(simulator_friction(SCENARIO, 0.0), SCENARIO)
    # The profiles are not a mere rescaling: the relative change varies along the axis.
    ratio = a["x_dry_pos"] / nominal["x_dry_pos"]
    assert np.ptp(ratio) > 1e-3
    assert np.allclose(a["hoist_dry_pos"], a["hoist_dry_neg"])  # one hoist constant


def test_rejects_out_of_range_variation():
    with pytest.raises(ValueError):
        simulator_friction(SCENARIO, 1.6)
    with pytest.raises(ValueError):
        simulator_friction(SCENARIO, -0.1)


def _recipe(scenario, p: float, seed: int) -> list[list]:
    """C~ rebuilt from the documented recipe (uncertainty.py, docs/SIMULATION.md), without
    the package's perturbation code: per function, in the order C_x+, C_x-, C_y+, C_y-, C_l,
    coefficients a ~ U(-1, 1) (3 of them; 1 for the hoist) from ``default_rng(seed)``,
    divided by max(1, sum |a|); C~(q) = max(0, C(q) (1 + p r(xi))), r = sum a_j T_j(xi),
    xi = normalized position over the travel range, clipped to [-1, 1]."""
    rng = np.random.default_rng(seed)
    cm = friction_laws(scenario, "CM")
    travel = (scenario.limits.trolley_x, scenario.limits.trolley_y, scenario.limits.rope_length)
    out = []
    for axis, (lo, hi), n in zip(cm.axes, travel, (3, 3, 1)):
        draws = []
        for _ in range(2 if n == 3 else 1):
            a = rng.uniform(-1.0, 1.0, n)
            draws.append(a / max(1.0, np.abs(a).sum()))
        if n == 1:
            draws.append(draws[0])  # one hoist constant for both directions

        def perturbed(q, a, side, axis=axis, lo=lo, hi=hi):
            xi = np.clip((2 * q - lo - hi) / (hi - lo), -1.0, 1.0)
            nominal = axis.dry_bounds(q)[side]
            return np.maximum(0.0, nominal * (1 + p * np.polynomial.chebyshev.chebval(xi, a)))

        out.append([lambda q, a=draws[0], f=perturbed: f(q, a, 0),
                    lambda q, a=draws[1], f=perturbed: f(q, a, 1)])
    return out


@pytest.mark.parametrize("p, seed", [(0.02, 0), (0.3, 7), (1.0, 3), (1.5, 11)])
def test_perturbation_is_the_documented_recipe(p, seed):
    """The simulator's perturbed dry friction equals C~ rebuilt from the recipe and the seed,
    pointwise over (and beyond) the travel range: a perturbation applied at p/10, with another
    draw order or another normalization, fails here."""
    laws = simulator_friction(SCENARIO, p, seed)
    expected = _recipe(SCENARIO, p, seed)
    for sim_axis, (pos, neg), (lo, hi) in zip(laws.axes, expected, TRAVEL):
        q = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 61)
        got_pos = np.array([sim_axis.dry_pos(v) for v in q])
        got_neg = np.array([sim_axis.dry_neg(v) for v in q])
        np.testing.assert_allclose(got_pos, pos(q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got_neg, neg(q), rtol=1e-12, atol=1e-12)
    # And the perturbation is not negligible: at least one function moves by > p/4 of nominal.
    cm = friction_laws(SCENARIO, "CM")
    rel = max(float(np.max(np.abs(np.array([fn(v) for v in np.linspace(lo, hi, 31)])
                                      / axis.dry_bounds(np.linspace(lo, hi, 31))[side] - 1)))
              for sim_axis, axis, (lo, hi) in zip(laws.axes, cm.axes, TRAVEL)
              for side, fn in ((0, sim_axis.dry_pos), (1, sim_axis.dry_neg)))
    assert rel > p / 4
