"""Coming to rest at the goal: the paper's PI creeps its last millimetre against stiction
(the integrator winds up on a stuck axis's residual error until it breaks the axis away);
the rest-hold option keeps the crane stuck where it first stopped. ``metrics["rest"]``
tells the two apart."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.controller import PIGains
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
HOLD = 1e-3  # [m]


@pytest.fixture(scope="module")
def plan():
    """5 s rest-to-rest over the wall: every axis sticks within 0.4 mm of the goal near the
    plan's end (measured), then the integrators wind up on that error."""
    return make_plan(SCENARIO, duration=5.0, dt=0.01, model="CM", lift=0.3)


@pytest.fixture(scope="module")
def paper_pi(plan):
    return simulate_plan(SCENARIO, plan)


@pytest.fixture(scope="module")
def held(plan):
    return simulate_plan(SCENARIO, plan, rest_hold=HOLD)


def test_paper_pi_breaks_a_stuck_axis_away_and_creeps(plan, paper_pi):
    """The case that did not come to rest: all axes stuck at the plan's end, then the
    integrator (not the swing) pushes the hoist off its sub-mm error: it moves again without
    its error changing sign (creep, not a limit cycle)."""
    rest = paper_pi.metrics["rest"]
    assert rest["first_stop"] is not None and rest["first_stop"] <= plan.duration + 1e-9
    assert not paper_pi.metrics["stopped"]
    assert rest["state"] == "creeping"
    hoist = rest["axes"]["hoist"]
    assert hoist["moved_after_first_stop"] > 1e-5 and hoist["error_sign_changes"] == 0
    assert hoist["final_speed"] < 1e-3


def test_rest_hold_comes_to_rest_and_stays(plan, paper_pi, held):
    """With the hold: at rest at the end, not a micrometre moved after the first stop, the
    rest point within the hold band (+ the swing-free geometry) of the goal, and the run is
    the paper's PI until the plan's end (same tracking)."""
    m = held.metrics
    assert m["stopped"] and m["rest"]["state"] == "at rest"
    assert m["rest"]["first_stop"] == paper_pi.metrics["rest"]["first_stop"]
    assert all(a["moved_after_first_stop"] == 0.0 for a in m["rest"]["axes"].values())
    assert all(abs(a["final_error"]) <= HOLD for a in m["rest"]["axes"].values())
    assert m["final"]["goal_error"] < 1e-3
    during = held.t <= plan.duration
    np.testing.assert_allclose(held.states[during], paper_pi.states[during], atol=1e-9)
    # the integrators are frozen after the plan's end: the feedback is constant there
    after = held.t > plan.duration + 0.05
    assert np.ptp(held.extras["u_fb"][after], axis=0).max() < 1e-9


def test_rest_hold_outside_the_band_is_the_paper_pi(plan, paper_pi):
    """A band too narrow to contain the residual errors changes nothing (the hold acts only
    within it)."""
    narrow = simulate_plan(SCENARIO, plan, rest_hold=1e-9)
    np.testing.assert_allclose(narrow.states, paper_pi.states, atol=1e-9)


def test_sweep_records_and_the_report_count_how_runs_end(paper_pi, held):
    """The study's record carries the rest state; the report's sweep table counts the runs
    not stopped and, among them, the creeping and hunting ones."""
    from drake_crane.study.claims import sweep_summary
    from drake_crane.study.report import _sweep_table
    from drake_crane.study.tasks import record

    rows = [record({"scenario": "hoist_over"}, "CM", i, 0.0, i, sim) for i, sim in enumerate((paper_pi, held))]
    assert [r["rest_state"] for r in rows] == ["creeping", "at rest"]
    summary = sweep_summary(rows)["CM"]
    assert (summary["not_stopped"], summary["creeping"], summary["hunting"]) == (1, 1, 0)
    assert _sweep_table({"CM": summary}).splitlines()[-1].endswith("| 1 (1, 0) |")
