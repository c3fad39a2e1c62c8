"""Repeated warnings are summarized once per run: a sweep of loads outside a plan's range
warns once with the count, not once per simulation (drake_crane.notices).

Independent evidence: real closed-loop runs of a nominal plan at loads it was not made for
(each raises the simulator's outside-the-range warning), counted against the loads given.
"""

from __future__ import annotations

import warnings

import pytest

from drake_crane.files import npz_bytes
from drake_crane.notices import WarningSummary, recorded_warnings, warning_kind
from drake_crane.scenario import load_scenario
from drake_crane.study import tasks
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
OUTSIDE = (0.36, 0.41, 0.58, 0.64)  # kg: all outside the plan's 0.5 kg


def test_messages_that_differ_only_in_numbers_are_one_kind_counted():
    summary = WarningSummary()
    summary.add([f"the payload mass {0.35 + 0.3 * k / 499:g} kg is outside the plan's range" for k in range(500)])
    summary.add(["another warning"])
    assert summary.total == 501 and len(summary.kinds) == 2
    first, other = summary.lines()
    assert first.startswith("the payload mass 0.35 kg is outside") and "500 in this run" in first
    assert other == "another warning"
    assert warning_kind("m 0.36 kg, 1e-3 s, -2 N") == "m # kg, # s, # N"


def test_recorded_warnings_keep_other_categories_and_catch_user_warnings():
    with warnings.catch_warnings(record=True) as outer:
        warnings.simplefilter("always")
        with recorded_warnings() as caught:
            warnings.warn("a user warning", UserWarning)
            warnings.warn("a deprecation", DeprecationWarning)
    assert caught == ["a user warning"]
    assert [str(w.message) for w in outer] == ["a deprecation"]


def test_sweep_runs_outside_the_range_return_their_warning_and_print_none():
    plan = make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3)  # made for 0.5 kg only
    plan_arg = {"model": "CM", "file": npz_bytes(plan.to_arrays())}
    summary = WarningSummary()
    with warnings.catch_warnings(record=True) as escaped:
        warnings.simplefilter("always")
        for i, mass in enumerate(OUTSIDE):
            row = tasks.sweep_task(SCENARIO.source_text, plan_arg, None, {"scenario": "hoist_over"}, i, 0.02, i,
                                   mass, "lift")
            assert len(row[tasks.WARNINGS_KEY]) == 1 and f"{mass:g} kg" in row[tasks.WARNINGS_KEY][0]
            summary.add(row.pop(tasks.WARNINGS_KEY))
        inside = tasks.sweep_task(SCENARIO.source_text, plan_arg, None, {"scenario": "hoist_over"}, 9, 0.02, 9,
                                  0.5, "lift")
    assert tasks.WARNINGS_KEY not in inside  # the plan's own mass: nothing to say
    assert [w for w in escaped if issubclass(w.category, UserWarning)] == []
    (line,) = summary.lines()
    assert "outside the plan's range" in line and f"{len(OUTSIDE)} in this run" in line


@pytest.mark.slow
def test_a_study_of_loads_outside_its_plans_warns_once(tmp_path, planned):
    """A study with --payload-mass on nominal plans (made for 0.5 kg): every sweep run is
    outside, and the study says so once, with the count."""
    from drake_crane.models import MODELS
    from drake_crane.planning.options import PlannerOptions
    from drake_crane.study import study_scenario

    plans = {m: planned("hoist_over", m) for m in MODELS}
    said: list[str] = []
    runs = 2
    study_scenario(SCENARIO, tmp_path / "study", runs=runs, seed=3, jobs=2, tune=False, plans=plans,
                   progress=said.append, options=PlannerOptions(payload_mass=[0.35, 0.45]))
    warned = [m for m in said if m.startswith("warning: ")]
    assert len(warned) == 1, said
    assert f"{runs * len(MODELS) * 2} in this run" in warned[0]  # runs x models x feedforward modes
    assert "warnings" not in (tmp_path / "study" / "runs.jsonl").read_text()
