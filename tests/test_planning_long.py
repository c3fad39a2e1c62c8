"""Long plans: a plan longer than ``max_intervals`` x dt spreads that many knot intervals
over its duration (``mesh.knot_spacing``), and the dense re-check holds it to that spacing.

Independent evidence: the same task planned on the normal mesh (dt apart) gives the T the
long-plan path must reproduce, and the re-check (10 samples per interval, exact friction
sign) verifies the spread plan's constraints between its knots.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.planning import plan_trajectory
from drake_crane.planning.mesh import MAX_INTERVALS, knot_spacing
from drake_crane.planning.recheck import recheck
from drake_crane.scenario import scenario_from_text
from test_reliability_cli import OPEN_FLOOR

SCENARIO = scenario_from_text(OPEN_FLOOR)  # dt 20 ms


def test_knot_spacing_is_dt_up_to_max_intervals_then_spreads():
    assert knot_spacing(0.01, 3.149) == 0.01
    assert knot_spacing(0.01, MAX_INTERVALS * 0.01) == 0.01
    assert knot_spacing(0.01, 17.0) == pytest.approx(17.0 / MAX_INTERVALS)
    assert knot_spacing(0.02, 2.0, 50) == pytest.approx(0.04)


@pytest.fixture(scope="module")
def plans():
    normal = plan_trajectory(SCENARIO, "CM", seed=0, progress=None)
    assert normal.success, normal.summary()
    lines: list[str] = []
    # Half the normal plan's intervals: this plan is "long" (knots ~40 ms apart instead of 20).
    limit = max(8, (len(normal.plan.t) - 1) // 2)
    spread = plan_trajectory(SCENARIO, "CM", seed=0, progress=lines.append, max_intervals=limit)
    return normal, spread, limit, lines


def test_a_long_plan_spreads_its_knots_and_passes_the_recheck(plans):
    normal, spread, limit, lines = plans
    assert spread.success, spread.summary()
    assert len(spread.plan.t) - 1 == limit
    h = np.diff(spread.plan.t)
    assert np.allclose(h, spread.T / limit, rtol=1e-9)
    assert h[0] > 1.5 * SCENARIO.planner.dt
    assert any(line.startswith("long plan") for line in lines), lines
    assert spread.recheck.passed and spread.recheck.worst("knot_spacing").ok
    assert int(spread.plan.extras["max_intervals"]) == limit
    # About the same optimum on knots twice as far apart (a coarser piecewise-constant snap
    # has less freedom).
    assert 0.995 * normal.T <= spread.T <= 1.05 * normal.T, (spread.T, normal.T)
    # Re-checked against the default limit the spread plan's knots are too far apart.
    assert not recheck(SCENARIO, "CM", spread.plan.t, spread.plan.flat, spread.plan.snap).worst("knot_spacing").ok


def test_the_recheck_accepts_dt_knots_on_a_long_plan_and_rejects_wider_ones(plans):
    normal, _, _, _ = plans
    p = normal.plan
    # Any spacing from dt to T / max_intervals is the plan's own: dt knots pass with a lower limit.
    limit = max(8, (len(p.t) - 1) // 3)
    assert recheck(SCENARIO, "CM", p.t, p.flat, p.snap, max_intervals=limit).worst("knot_spacing").ok
    wider = recheck(SCENARIO, "CM", 1.25 * p.t, p.flat, p.snap)  # 25 % longer intervals than dt
    assert not wider.worst("knot_spacing").ok


def test_bad_max_intervals_is_refused():
    with pytest.raises(ValueError, match="max_intervals"):
        plan_trajectory(SCENARIO, "CM", progress=None, max_intervals=3)
