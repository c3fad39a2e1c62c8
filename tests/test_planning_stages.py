"""The coarse-to-fine stages of ``plan_trajectory`` and the guess's duration search (issue 13).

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

import json
import re

import numpy as np
import pytest

from drake_crane.friction import DEFAULT_V_EPS, friction_laws
from drake_crane.planning import plan_trajectory
from drake_crane.planning.initial_guess import Guess, guess_violations, make_initial_guess
from drake_crane.scenario import load_scenario


def _stages(plan) -> list[dict]:
    return json.loads(str(plan.extras["solves"]))


def _row_share(label: str) -> float | None:
    m = re.search(r"\((\d+)% of path rows\)", label)
    return None if m is None else int(m.group(1)) / 100.0


def test_warm_stages_run_on_screened_rows(planned):
    plan = planned("hoist_over", "CM")
    stages = _stages(plan)
    assert len(stages) >= 4, stages
    dt = load_scenario("hoist_over").planner.dt
    spacing = [s["T"] / s["N"] for s in stages]
    # The cold stage sees every row; every later stage only the near-active ones.
    assert _row_share(stages[0]["stage"]) is None, stages[0]
    for s in stages[1:]:
        share = _row_share(s["stage"])
        assert share is not None and 0.2 < share < 1.0, s
    # Meshes: the cold stage has half the guess's duration in 80 ms intervals; the warm ones
    # 40 and 20 ms at the previous stage's T (spacing moves with T), then dt.
    guess_T = float(plan.extras["guess_t"][-1])
    assert stages[0]["N"] == max(8, round(0.5 * guess_T / (8 * dt))), (stages[0], guess_T)
    for h, factor in zip(spacing[1:3], (4, 2)):
        assert abs(h - factor * dt) < 0.1 * factor * dt, (spacing, factor)
    assert abs(spacing[-1] - dt) <= 0.1 * dt, spacing
    assert all(s["converged"] for s in stages), stages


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


def test_cold_stage_stopped_at_its_limit_starts_the_warm_stages():
    """hoist_over with 2x wider force limits (the claims map's force_scale 2): the SM cold
    stage circles a feasible iterate (before: all 3000 iterations, then a cold solve on the
    fine mesh, ~95 s). It stops at ``COLD_MAX_ITER`` and the warm stages start from that
    iterate; the plan is the optimum the old path found (T = 2.6054 s) and passes the
    re-check."""
    from drake_crane.planning.planner import COLD_MAX_ITER
    from drake_crane.study.axes import make_variants

    (variant,) = make_variants(load_scenario("hoist_over"), "hoist_over", [("force_scale", [2.0])], 0.0)
    messages: list[str] = []
    result = plan_trajectory(variant.scenario, "SM", seed=0, progress=messages.append)
    stages = result.solves
    assert result.success, result.summary()
    assert stages[0]["iterations"] == COLD_MAX_ITER and "iteration" in stages[0]["status"].lower(), stages[0]
    assert any("stopped at its iteration limit at a feasible point" in m for m in messages), messages
    assert [s["stage"].split(" (")[0] for s in stages[1:3]] == ["coarse solve 2", "coarse solve 3"], stages
    assert result.iterations < COLD_MAX_ITER + 300, result.iterations
    assert result.T == pytest.approx(2.6054, rel=1e-3)


def test_cold_stage_ending_locally_infeasible_is_retried_on_the_guess_spacing():
    """hoist_over with 1.25x wider force limits, NFM: the guess (2.78 s) is already near the
    optimum, so the cold mesh, sized for a T that halves, spaces its 17 knots 163 ms apart and
    the stage ends locally infeasible. It is solved once more with 80 ms on the guess's own
    duration, and the warm stages follow; before, a cold solve on the fine mesh took over
    (22 s against 10 s here). The plan is the optimum that path found (T = 2.6054 s) and
    passes the re-check."""
    from drake_crane.study.axes import make_variants

    (variant,) = make_variants(load_scenario("hoist_over"), "hoist_over", [("force_scale", [1.25])], 0.0)
    messages: list[str] = []
    result = plan_trajectory(variant.scenario, "NFM", seed=0, progress=messages.append)
    stages = result.solves
    assert result.success, result.summary()
    assert stages[0]["status"] == "Local infeasibility" and stages[0]["N"] == 17, stages[0]
    assert any("again with N = 35" in m for m in messages), messages
    assert [s["stage"].split(" (")[0] for s in stages[1:4]] == ["coarse solve 1", "coarse solve 2",
                                                                "coarse solve 3"], stages
    assert stages[1]["N"] == 35 and stages[1]["converged"], stages[1]
    assert [s["stage"].split(" (")[0] for s in stages[4:]] == ["solve 1"], stages  # no cold fine solve
    assert result.T == pytest.approx(2.6054, rel=1e-3)
