"""The PI tuning's objective (summed IAE + feedback effort, ``study/tuning.py``): its parts
re-measured from a fresh simulation, the search ending inside the crane's box, axes a plan
does not move left alone, and the records read back.

Fast: a short tuning on the cached hoist_over NFM plan. Slow: the full budget on both shared
scenarios, and the main job's CM plan coming to rest with the tuned gains."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.controller import GAIN_AXES, AxisGains, PIGains
from drake_crane.simulation.default_gains import axis_models, default_gains
from drake_crane.study.tuning import (DECAY_SHARE, IAE_NAMES, ObjectiveParts, TuningResult, admissible, decay_rates,
                                      effort_scales, objective_parts, search_box, tune_gains)


def inside_box(result: TuningResult) -> bool:
    return all(lo <= getattr(g, name) <= hi for axis, g in zip(GAIN_AXES, result.gains.axes)
               for name, (lo, hi) in result.bounds[axis].items())


def test_objective_parts_are_the_runs_iae_and_feedback_impulse(planned):
    """Each part from one fresh run: IAE as the metrics state it, effort = integral |u_fb| dt
    over the default kp of the axis (trapezoid on the output samples); J is their sum."""
    scenario = load_scenario("hoist_over")
    plan = planned("hoist_over", "NFM")
    gains = default_gains(scenario)
    parts = objective_parts(scenario, plan, gains)
    sim = simulate_plan(scenario, plan, gains)
    u_fb = np.asarray(sim.extras["u_fb"])
    for k, axis in enumerate(GAIN_AXES):
        assert parts.iae[axis] == pytest.approx(sim.metrics["iae"][IAE_NAMES[axis]], rel=1e-9)
        impulse = np.sum(0.5 * (np.abs(u_fb[1:, k]) + np.abs(u_fb[:-1, k])) * np.diff(sim.t))
        assert parts.effort[axis] == pytest.approx(impulse / gains.axes[k].kp, rel=1e-9)
    assert effort_scales(scenario) == {axis: g.kp for axis, g in zip(GAIN_AXES, gains.axes)}
    assert parts.total == pytest.approx(sum(parts.iae.values()) + sum(parts.effort.values()), rel=1e-12)
    assert parts.effort["x"] > 0 and parts.effort["hoist"] > 0  # the plan moves x and L


def test_a_short_tuning_ends_inside_the_box_and_reports_its_parts(planned):
    """hoist_over never moves the trolley in y: y keeps the crane's default gains; the tuned
    axes end inside the box, and a fresh run of the tuned gains gives the reported parts."""
    scenario = load_scenario("hoist_over")
    plan = planned("hoist_over", "NFM")
    result = tune_gains(scenario, plan, max_evaluations=16)
    start = default_gains(scenario)
    assert result.untuned == ["y"] and result.gains.y == start.y
    assert result.bounds == search_box(scenario) and inside_box(result) and result.at_bounds == []
    assert result.objective <= result.initial_objective
    assert result.decay == decay_rates(scenario, result.gains)
    assert all(rate >= floor for rate, floor in result.decay.values())
    fresh = objective_parts(scenario, plan, result.gains)
    assert result.parts.total == pytest.approx(fresh.total, rel=1e-9) == pytest.approx(result.objective, rel=1e-9)
    assert result.iae == pytest.approx(fresh.summed_iae, rel=1e-9)
    assert result.initial_iae == pytest.approx(objective_parts(scenario, plan, start).summed_iae, rel=1e-9)
    text = result.describe()
    assert "objective" in text and "summed IAE" in text and "kept at the start" in text and ": y" in text
    again = TuningResult.from_dict(result.to_dict())
    assert again.parts == result.parts and again.untuned == ["y"] and again.objective == result.objective


def test_gains_that_trade_away_the_loops_decay_are_refused():
    """The rule's poles all decay at D / (3 M) (analytic); the floor is half that; a trolley
    loop whose pole pair sits near the imaginary axis (stable: ki < kp D / M) is refused."""
    scenario = load_scenario("hoist_over")
    rule = default_gains(scenario)
    for axis, model in axis_models(scenario).items():
        rate, floor = decay_rates(scenario, rule)[axis]
        assert rate == pytest.approx(model.damping / (3 * model.mass), rel=1e-6)
        assert floor == pytest.approx(DECAY_SHARE * rate, rel=1e-6)
    assert admissible(scenario, rule)
    x = axis_models(scenario)["x"]
    ringing = AxisGains(kp=1100.0, ki=0.99 * 1100.0 * x.damping / x.mass)  # just inside Routh's bound
    assert not admissible(scenario, PIGains(x=ringing, y=rule.y, hoist=rule.hoist))
    result = TuningResult(gains=rule, iae=0.1, initial_iae=0.2, evaluations=3, wall_time=1.0, history=[],
                          bounds=search_box(scenario), decay={"x": [0.3851, 0.385], "hoist": [2.0, 1.1]})
    assert result.at_decay_floor == ["x decays at its floor 0.385 1/s"] and "x decays at its floor" in result.describe()


def test_a_tuning_record_of_iae_alone_still_reads():
    """A ``tuning.json`` written before the objective had parts: IAE fields only."""
    record = {"gains": default_gains(load_scenario("hoist_over")).to_dict(), "iae": 0.08, "initial_iae": 0.1,
              "evaluations": 121, "wall_time": 30.0, "history": [[[1, 2, 3, 4, 5, 6], 0.08]]}
    result = TuningResult.from_dict(record)
    assert result.objective is None and result.parts is None and result.untuned == []
    assert "objective" not in result.describe() and "0.1 -> 0.08 m s" in result.describe()
    assert ObjectiveParts.from_dict({"iae": {"x": 1}, "effort": {"x": 2}}).total == 3.0


def test_sweep_figure_without_any_stop_time_draws_no_empty_legend(tmp_path: Path):
    """A sweep where no run stops (every stop time null) still draws, without matplotlib's
    "No artists with labels" warning."""
    from drake_crane.study import figures

    records = [{"model": m, "variation": v, "stop_time": None, "residual_oscillation": 1e-3, "collision": False}
               for m in ("CM", "SM", "NFM") for v in (0.1, 0.5)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = figures.sweep("hoist_over", records, tmp_path / "fig_sweep.png")
        paths += figures.collision_rate("hoist_over", [], tmp_path / "fig_rate.png")
    assert all(p.exists() and p.stat().st_size > 1000 for p in paths)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hoist_over", "three_obstacles"])
def test_the_full_tuning_ends_inside_the_box_and_the_cm_plan_comes_to_rest(planned, name):
    """The run/study budget on both shared scenarios: every tuned gain inside the box, and the
    nominal CM run with the tuned gains comes to rest (a stop time) without a collision."""
    scenario = load_scenario(name)
    result = tune_gains(scenario, planned(name, "NFM"))
    assert result.at_bounds == [] and inside_box(result), result.describe()
    assert result.objective < result.initial_objective
    metrics = simulate_plan(scenario, planned(name, "CM"), result.gains).metrics
    assert metrics["stopped"] and metrics["stop_time"]["crane"] is not None, metrics["rest"]
    assert not metrics["collisions"]["any"]
