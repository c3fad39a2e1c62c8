"""Closed loop on a real plan from the planner (slow: the NLP takes minutes)."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan


@pytest.mark.slow
def test_cm_plan_from_the_planner_on_the_cm_crane():
    """hoist_over, CM plan, nominal CM simulator: tracks it closely, no collision, stops at
    the goal with a tiny residual swing (measured: 0.47 mm max error, 0.40 mm swing)."""
    from drake_crane.planning import plan_trajectory

    scenario = load_scenario("hoist_over")
    result = plan_trajectory(scenario, "CM", seed=0, progress=None)
    assert result.success
    sim = simulate_plan(scenario, result.plan)
    m = sim.metrics
    print({k: m[k] for k in ("max_tracking_error", "residual_oscillation", "saturation_time", "final")})
    assert m["max_tracking_error"] < 2e-3
    assert not m["collisions"]["any"]
    assert m["stopped"] and m["final"]["goal_error"] < 1e-3
    assert m["residual_oscillation"] < 2e-3
    # A time-optimal plan rides its force limits: the feedback may clip briefly, not for long.
    assert all(v < 1.0 for v in m["saturation_time"].values()), m["saturation_time"]  # measured <= 0.32 s
    modes, v = sim.extras["modes"], sim.states[:, [1, 3, 5]]
    assert np.all(v[modes == 0] == 0.0)
