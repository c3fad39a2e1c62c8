"""Closed loop on a real plan from the planner (the session's cached hoist_over CM plan).

Everything is judged from the arrays against the plan's own exact quartic pieces
(``Plan.derivatives_at``), not from the metrics under test.
"""

from __future__ import annotations

import numpy as np

from drake_crane.shapes import point_distance
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan


def test_cm_plan_from_the_planner_on_the_cm_crane(planned):
    """hoist_over, CM plan, nominal CM simulator: tracks it closely, no collision, stops at
    the goal with a tiny residual swing (measured: 0.47 mm max error, 0.40 mm swing)."""
    scenario = load_scenario("hoist_over")
    plan = planned("hoist_over", "CM")
    sim = simulate_plan(scenario, plan)
    m = sim.metrics
    # The reference the run is judged against is the plan itself (held at the goal after T).
    reference = plan.derivatives_at(sim.t)[:, :, 0]
    np.testing.assert_allclose(sim.extras["planned_payload"], reference, rtol=0, atol=1e-12)
    assert np.allclose(reference[sim.t > plan.duration], scenario.goal, atol=1e-7)
    error = np.linalg.norm(sim.payload - reference, axis=1)
    assert error.max() < 2e-3
    assert abs(m["tracking"]["max"] - error.max()) < 1e-12
    # Clear of every box (with the payload a point), on every sample.
    for box in scenario.obstacles:
        assert point_distance(box, sim.payload).min() > 0.0
    assert not m["collisions"]["any"]
    # At rest at the goal at the end: position, trolley/rope speeds and swing from the states.
    assert np.linalg.norm(sim.payload[-1] - scenario.goal) < 1e-3
    assert np.all(np.abs(sim.states[-1, [1, 3, 5]]) < 1e-3)  # trolley x, y and hoist at rest
    speed = np.linalg.norm(np.diff(sim.payload[-2:], axis=0)) / np.diff(sim.t[-2:])[0]
    assert speed < 2e-3  # [m/s] what is left of the swing
    # Residual swing: after the plan's end the payload stays within 2 mm of where it ends.
    after = sim.t >= plan.duration
    assert np.linalg.norm(sim.payload[after] - sim.payload[-1], axis=1).max() < 2e-3
    # A time-optimal plan rides its force limits: the feedback may clip briefly, not for long.
    lo, hi = scenario.limits.force_bounds()
    command = np.asarray(sim.extras["u_ff"]) + np.asarray(sim.extras["u_fb"])
    clipped = (command < lo) | (command > hi)
    assert np.all(clipped.sum(axis=0) * np.diff(sim.t).mean() < 1.0), clipped.sum(axis=0)  # measured <= 0.32 s
    modes, v = sim.extras["modes"], sim.states[:, [1, 3, 5]]
    assert np.all(v[modes == 0] == 0.0)
