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
