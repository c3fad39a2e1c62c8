"""One plan for every load, in closed loop, on the shared scenarios (``-m slow``: several long
plans and many simulations).

The CM plans for ``--payload-mass 0.35:0.65`` and for ``0.4:0.6`` with
``--friction-uncertainty 0.2``: verified by the re-check, their forces recomputed through the
flat map at both mass ends and inside (and at the band's corners) within the limits, and
simulated with the default gains at masses across the range (and friction variations within
the band), with both feedforward modes: no collision and at rest (or creeping within 1 mm
of the goal, the paper PI's known end, docs/SIMULATION.md "Coming to rest") in every run.
The time-optimal plan carrying 0.6 kg collides (the runs have teeth).
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.feedforward import scenario_with_payload
from test_planning_mass_range import force_excess
from test_planning_robust import band_excess

CASES = {"wide": ((0.35, 0.65), 0.0), "band": ((0.4, 0.6), 0.2)}
# hoist_over's 0.35-0.65 kg plan is long (lifting 0.65 kg over the wall: at most 0.021 m/s
# within the hoist's 7.5 N; T ~ 17 s): a long plan of docs/PLANNING.md.
SCENARIOS = ["three_obstacles", "hoist_over"]
_PLANS: dict = {}

pytestmark = pytest.mark.slow


def range_plan(name: str, case: str):
    if (name, case) not in _PLANS:
        masses, P = CASES[case]
        result = plan_trajectory(load_scenario(name), "CM", seed=0, progress=None, payload_mass=masses,
                                 friction_uncertainty=P)
        assert result.success, result.summary()
        _PLANS[(name, case)] = result
    return _PLANS[(name, case)]


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", SCENARIOS)
def test_range_plan_holds_for_every_mass_of_the_range(name, case):
    result = range_plan(name, case)
    scenario = load_scenario(name)
    (lo, hi), P = CASES[case]
    assert result.recheck.passed and result.plan.payload_mass == (lo, hi)
    for m in np.linspace(lo, hi, 5):
        assert force_excess(scenario, result.plan, m) <= 7.5e-3, m
        if P > 0:
            assert band_excess(scenario_with_payload(scenario, m), result.plan, P) <= 7.5e-3, m


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", SCENARIOS)
def test_range_plan_carries_every_load_in_closed_loop(name, case):
    result = range_plan(name, case)
    scenario = load_scenario(name)
    (lo, hi), P = CASES[case]
    variations = [(0.0, 0)] if P == 0 else [(0.0, 0), (P, 11), (P, 12)]
    failures = []
    for m in (lo, 0.5 * (lo + hi), hi):
        for variation, seed in variations:
            for mode in ("lift", "plan"):
                metrics = simulate_plan(scenario, result.plan, friction_variation=variation, seed=seed,
                                        payload_mass=float(m), feedforward=mode).metrics
                rest = metrics["rest"]
                off = max(abs(a["final_error"]) for a in rest["axes"].values())
                ok_rest = rest["state"] == "at rest" or (rest["state"] == "creeping" and off <= 1e-3)
                if metrics["collisions"]["any"] or not ok_rest:
                    failures.append(f"{m:.3f} kg, variation {variation} seed {seed}, {mode}: collision "
                                    f"{metrics['collisions']['any']}, {rest['state']} {off * 1000:.2f} mm off, "
                                    f"max error {metrics['tracking']['max'] * 1000:.1f} mm")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("name", ["three_obstacles", "hoist_over"])
def test_time_optimal_plan_carrying_0_6_kg_collides(planned, name):
    """The nominal plan on the crane carrying 0.6 kg, fed its own feedforward: it collides."""
    metrics = simulate_plan(load_scenario(name), planned(name, "CM"), payload_mass=0.6, feedforward="plan").metrics
    assert metrics["collisions"]["any"]
