"""The coarse-to-fine stages of ``plan_trajectory`` and the guess's duration search.

* The plan records its stages: a cold first stage on every path row, then warm coarse
  stages and the fine stage on the screened (near-active) rows, knot spacings of about 40,
  20 ms and dt after the cold 80 ms mesh.
* Screening and the early stop of the warm coarse stages only change how the optimum is
  reached: with every row and full convergence in those stages the plan has the same T
  (``-m slow``: a second solve).
* The guess's duration is the smallest one on the geometric grid that meets every limit
  (the clearance is only evaluated where the other limits hold, so the grid point must be
  checked against the full list of violations).
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from drake_crane.friction import DEFAULT_V_EPS, friction_laws
from drake_crane.planning import PlannerOptions, StageTuning, plan_trajectory
from drake_crane.planning.initial_guess import Guess, guess_violations, make_initial_guess
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.scenario import load_scenario


def _stages(plan) -> list[dict]:
    return json.loads(str(plan.extras["solves"]))


def _row_share(label: str) -> float | None:
    m = re.search(r"\((\d+)% of path rows\)", label)
    return None if m is None else int(m.group(1)) / 100.0


def test_warm_stages_run_on_screened_rows(planned):
    """The stage layout is the planner's design, not the solver's path: a cold stage on
    every row, warm stages on the screened rows, meshes of 80, 40, 20 ms and dt. Which rows
    are near-active, how many iterations a stage takes and whether a warm coarse stage stops
    early move with the CPU and the libraries, so they are not asserted."""
    plan = planned("hoist_over", "CM")
    stages = _stages(plan)
    assert len(stages) >= 4, stages
    dt = load_scenario("hoist_over").planner.dt
    spacing = [s["T"] / s["N"] for s in stages]
    # The cold stage sees every row; every later stage only a strict subset.
    assert _row_share(stages[0]["stage"]) is None, stages[0]
    for s in stages[1:]:
        share = _row_share(s["stage"])
        assert share is not None and 0.0 < share < 1.0, s
    # Meshes: the cold stage has half the guess's duration in 80 ms intervals; the warm ones
    # 40 and 20 ms at the previous stage's T (spacing moves with T), then dt.
    guess_T = float(plan.extras["guess_t"][-1])
    assert stages[0]["N"] == max(8, round(0.5 * guess_T / (8 * dt))), (stages[0], guess_T)
    for h, factor in zip(spacing[1:3], (4, 2)):
        assert abs(h - factor * dt) < 0.1 * factor * dt, (spacing, factor)
    assert abs(spacing[-1] - dt) <= 0.1 * dt, spacing
    assert stages[-1]["converged"] and plan.success, stages[-1]


@pytest.mark.slow
def test_coarse_screening_and_early_stop_keep_the_optimum(planned):
    """Every row and full convergence in the warm coarse stages: same T within 0.05 %."""
    plan = planned("hoist_over", "CM")
    full = plan_trajectory(load_scenario("hoist_over"), "CM", seed=0, progress=None,
                           coarse_screen=False,
                           coarse_options={"acceptable_compl_inf_tol": 1e-6,
                                           "acceptable_obj_change_tol": 1e-6, "acceptable_iter": 5})
    assert full.success, full.summary()
    assert all(_row_share(s["stage"]) is None for s in full.solves[:3]), full.solves
    assert abs(full.T - plan.duration) <= 5e-4 * plan.duration, (full.T, plan.duration)


@pytest.mark.parametrize("name, model", [("hoist_over", "CM"), ("three_obstacles", "NFM")])
def test_guess_duration_is_the_smallest_admissible_grid_point(name, model):
    scenario = load_scenario(name)
    laws = friction_laws(scenario, model)
    guess = make_initial_guess(scenario, laws, seed=0)
    v_eps = DEFAULT_V_EPS
    ok = guess_violations(scenario, laws, guess, v_eps=v_eps)
    assert set(ok) >= {"force", "clearance"} and max(ok.values()) <= 0.0, ok
    shorter = Guess(T=guess.T / 1.08, waypoints=guess.waypoints, rrt_path=guess.rrt_path,
                    spline=guess.spline)
    length = float(np.sum(np.linalg.norm(np.diff(guess.waypoints, axis=0), axis=1)))
    if shorter.T >= max(0.5, length) * (1 - 1e-9):  # the grid starts at max(0.5 s, length / 1 m/s)
        worse = guess_violations(scenario, laws, shorter, v_eps=v_eps)
        assert max(worse.values()) > 0.0, worse
    # The clearance-free variant reports the same values without the clearance.
    cheap = guess_violations(scenario, laws, guess, v_eps=v_eps, clearance=False)
    assert "clearance" not in cheap
    assert all(np.isclose(cheap[k], ok[k]) for k in cheap), (cheap, ok)


def _first_stage_reports(monkeypatch, status: str, solution_result: str,
                         violation: float) -> list[int]:
    """Make the first NLP solve of the next plan end with ``status`` (a real solve runs; only
    its verdict is replaced), so a test creates a failed or stopped cold stage on any
    machine instead of hoping IPOPT takes the same path as on the machine it was written on.
    Returns the list of each solve's N, filled as the plan runs."""
    real = TrajectoryProblem.solve
    meshes: list[int] = []

    def solve(self, *args, **kwargs):
        out = real(self, *args, **kwargs)
        meshes.append(self.mesh.N)
        if len(meshes) == 1:
            out = dataclasses.replace(out, converged=False, status=status, details={
                **out.details, "solution_result": solution_result,
                "constraint_violation": violation})
        return out

    monkeypatch.setattr(TrajectoryProblem, "solve", solve)
    return meshes


def _verified_near(result, plan) -> None:
    """The plan succeeded, passed the dense re-check and is the same optimum as the
    undisturbed plan (within the 1 % of docs/PLANNING.md's time-optimality check)."""
    assert result.success and result.recheck.passed, result.summary()
    assert abs(result.T - plan.duration) <= 0.01 * plan.duration, (result.T, plan.duration)


def test_cold_stage_ending_locally_infeasible_is_retried_on_the_guess_spacing(monkeypatch, planned):
    """A cold coarse stage that fails (not converged, no usable iterate) on a mesh coarser
    than its level's spacing is solved once more at that spacing on the guess's own duration,
    then the warm stages follow; no cold solve on the fine mesh. The failure is injected (on
    the machine this was written on, hoist_over NFM at force_scale 1.25 failed so by itself;
    elsewhere the same stage stops at an acceptable point)."""
    reference = planned("hoist_over", "CM")
    meshes = _first_stage_reports(monkeypatch, "Local infeasibility",
                                  "SolutionResult.kInfeasibleConstraints", 0.3)
    messages: list[str] = []
    result = plan_trajectory(load_scenario("hoist_over"), "CM", seed=0, progress=messages.append)
    stages = result.solves
    hc = 8 * load_scenario("hoist_over").planner.dt
    retry = max(8, round(result.guess.T / hc))
    assert meshes[0] < retry, (meshes, retry)  # the cold mesh was coarser than 80 ms
    assert any(f"again with N = {retry}" in m for m in messages), messages
    assert stages[1]["stage"].startswith("coarse solve 1") and stages[1]["N"] == retry, stages
    # The warm stages start from the retried stage: every later stage is screened (a cold
    # fall-back solve on the fine mesh would see every row).
    assert all(_row_share(s["stage"]) is not None for s in stages[2:]), stages
    assert stages[-1]["stage"].startswith("solve"), stages
    _verified_near(result, reference)


def test_cold_stage_stopped_at_its_limit_starts_the_warm_stages(monkeypatch, planned):
    """A cold stage stopped by its iteration limit at a feasible iterate (violation <= 1e-6)
    hands that iterate to the warm stages (said in the progress), with no retry and no cold
    fine solve; the plan is the same optimum. Injected, as above."""
    reference = planned("hoist_over", "CM")
    _first_stage_reports(monkeypatch, "Maximum iterations exceeded",
                         "SolutionResult.kIterationLimit", 1e-8)
    messages: list[str] = []
    result = plan_trajectory(load_scenario("hoist_over"), "CM", seed=0, progress=messages.append)
    stages = result.solves
    assert any("stopped at its iteration limit at a feasible point" in m for m in messages), messages
    assert not any("again with N" in m for m in messages), messages
    assert [s["stage"].split(" (")[0] for s in stages[1:3]] == ["coarse solve 2", "coarse solve 3"], stages
    assert all(_row_share(s["stage"]) is not None for s in stages[1:]), stages
    _verified_near(result, reference)


def test_cold_stage_stopped_at_an_infeasible_iterate_is_not_a_start(monkeypatch, planned):
    """The same iteration-limit stop at an infeasible iterate (violation 1e-3) is no start
    for the warm stages: the stage is retried on the guess spacing instead."""
    reference = planned("hoist_over", "CM")
    _first_stage_reports(monkeypatch, "Maximum iterations exceeded",
                         "SolutionResult.kIterationLimit", 1e-3)
    messages: list[str] = []
    result = plan_trajectory(load_scenario("hoist_over"), "CM", seed=0, progress=messages.append)
    assert not any("at a feasible point" in m for m in messages), messages
    assert any("again with N" in m for m in messages), messages
    _verified_near(result, reference)


def test_a_screened_fine_solve_failing_the_recheck_is_solved_again_from_its_start(planned):
    """A screened fine solve whose solution violates a dropped row (the dense re-check fails)
    is solved again from the same start with the rows near its solution kept too (not from
    that solution: on hoist_over 0.35-0.65 kg such a solve slid towards the path around the
    wall's end and never settled); the plan is verified and the same optimum. Forced on any
    machine: the screening keeps no force row unless violated, and the fine stage follows the
    80 ms cold stage directly, so the fine solve moves onto force rows it does not see."""
    reference = planned("hoist_over", "CM")
    narrow = StageTuning(screening={"force_fraction": 0.0, "limit_fraction": 1.0, "window": 1})
    messages: list[str] = []
    result = plan_trajectory(load_scenario("hoist_over"), "CM", PlannerOptions(coarse_levels=[8], tuning=narrow),
                             seed=0, progress=messages.append)
    stages = [s for s in result.solves if s["stage"].startswith("solve 1")]
    assert [s["stage"].split(" (")[0] for s in stages] == ["solve 1", "solve 1, re-screened"], result.solves
    first, again = stages
    assert again["N"] == first["N"] and _row_share(again["stage"]) > _row_share(first["stage"]), stages
    assert any(re.search(r"re-check failed on the screened problem \(.*force", m) for m in messages), messages
    _verified_near(result, reference)


@pytest.mark.slow
@pytest.mark.parametrize("scale, model", [(2.0, "SM"), (1.25, "NFM")])
def test_strong_crane_plans_reach_the_optimum(scale, model):
    """hoist_over with 2x / 1.25x wider force limits (the claims map's force_scale): the
    cases that exposed the cold stage's iteration limit and its retry. Whatever path IPOPT
    takes on this machine, the plan succeeds, passes the re-check and reaches the optimum
    found by the older, slower paths (T = 2.6054 s within 0.2 %)."""
    from drake_crane.study.axes import make_variants

    (variant,) = make_variants(load_scenario("hoist_over"), "hoist_over", [("force_scale", [scale])], 0.0)
    result = plan_trajectory(variant.scenario, model, seed=0, progress=None)
    assert result.success and result.recheck.passed, result.summary()
    assert result.T == pytest.approx(2.6054, rel=2e-3)
