"""End-to-end planning: solve the shared scenarios and check the verdicts independently.

Default run: hoist_over with CM (through the CLI, so the plan file is tested too), SM and
NFM, and three_obstacles with CM; the rope layout twice (rope-aware and payload-only).
The plans are also shown to be time-optimal (T within 1 % of the optima documented in
docs/PLANNING.md, below the guess's T) and the program's cost to be the paper's
T + lambda * integral |snap|^2. ``pytest -m slow`` adds the full matrix and determinism.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from drake_crane.cli import main as cli_main
from drake_crane.errors import PlanningFailed
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.shapes import point_distance, segment_distance
from drake_crane.files import Plan, load_plan
from drake_crane.planning import plan_trajectory, recheck
from drake_crane.planning.evaluator import PathSpec
from drake_crane.planning.initial_guess import make_initial_guess
from drake_crane.scenario import load_scenario, scenario_from_text
from plan_cache import remember
from plan_cache import solved_plan as _plan


@pytest.fixture(scope="module")
def cli_plan(tmp_path_factory) -> Plan:
    """hoist_over / CM planned through ``drake-crane plan`` and read back from the file."""
    path = tmp_path_factory.mktemp("plans") / "hoist_over_CM.npz"
    assert cli_main(["plan", "hoist_over", "--model", "CM", "-o", str(path), "--seed", "0", "--quiet"]) == 0
    plan = load_plan(path)
    remember("hoist_over", "CM", plan)
    return plan


def dense_payload_and_trolley(plan: Plan, scenario, per_interval: int = 20):
    """Independent dense evaluation (both one-sided limits at every knot) from the file data."""
    t = plan.t
    frac = np.linspace(0.0, 1.0, per_interval + 1)
    rows = []
    for k in range(len(plan.snap)):
        tau = (t[k + 1] - t[k]) * frac
        f = plan.flat[k].reshape(3, 4)
        s = plan.snap[k]
        d = np.zeros((len(tau), 3, 5))
        for i in range(5):
            for j in range(i, 5):
                coef = (f[:, j] if j < 4 else s)[None, :] * (tau[:, None] ** (j - i)) / math.factorial(j - i)
                d[:, :, i] += coef
        rows.append(d)
    d = np.concatenate(rows)
    fm = flat_map(scenario.crane, friction_laws(scenario, plan.model), d, smooth=False)
    return d, fm


def check_plan(plan: Plan, name: str) -> None:
    scenario = load_scenario(name)
    assert plan.success
    assert json.loads(str(plan.extras["recheck"]))["passed"] is True
    # The re-check, run again on the stored data, passes.
    assert recheck(scenario, plan.model, plan.t, plan.flat, plan.snap).passed
    # Rest to rest.
    start = np.zeros(12)
    goal = np.zeros(12)
    start[[0, 4, 8]] = scenario.start
    goal[[0, 4, 8]] = scenario.goal
    assert np.allclose(plan.flat[0], start, atol=1e-9) and np.allclose(plan.flat[-1], goal, atol=1e-7)
    assert np.allclose(plan.snap[-1], 0.0, atol=1e-9)
    # Knot spacing within 10 % of dt.
    assert np.all(np.abs(np.diff(plan.t) - scenario.planner.dt) <= 0.1 * scenario.planner.dt)
    # Payload and the whole rope clear every box on an independent, denser grid.
    d, fm = dense_payload_and_trolley(plan, scenario)
    payload = d[:, :, 0]
    trolley = np.stack([fm.state[:, 0], fm.state[:, 2], 0 * fm.state[:, 0]], axis=1)
    margin = scenario.planner.safety_margin
    for box in scenario.obstacles:
        assert point_distance(box, payload).min() >= margin - 1e-3
        dist, _ = segment_distance(box, trolley, payload)
        assert dist.min() >= margin - 1e-3
    # Trolley travel, rope length and z'' + g >= g / 4 (the flat map's condition) on the same grid.
    lim = scenario.limits
    for column, (lo, hi) in ((0, lim.trolley_x), (2, lim.trolley_y), (4, lim.rope_length)):
        tol = 1e-3 * max(abs(lo), abs(hi))
        assert np.all(fm.state[:, column] >= lo - tol) and np.all(fm.state[:, column] <= hi + tol), column
    g = scenario.crane.gravity
    assert np.all(d[:, 2, 2] + g >= g / 4 - 1e-3 * g)
    # Forces within limits (exact friction sign, both sides of every knot).
    lo, hi = scenario.limits.force_bounds()
    tol = 1e-3 * np.maximum(abs(lo), abs(hi))
    assert np.all(fm.forces <= hi + tol) and np.all(fm.forces >= lo - tol)
    for key in ("guess_t", "guess_flat", "v_eps", "iterations", "solver_status", "recheck", "versions", "seed"):
        assert key in plan.extras
    assert plan.extras["guess_flat"].shape == (len(plan.extras["guess_t"]), 12)


def test_cli_hoist_over_cm(cli_plan):
    check_plan(cli_plan, "hoist_over")
    assert cli_plan.model == "CM"
    # The plan file's states/forces come from the flat map (smooth friction, planning v_eps).
    scenario = load_scenario("hoist_over")
    snap = np.concatenate([cli_plan.snap, np.zeros((1, 3))])
    d = np.concatenate([cli_plan.flat.reshape(-1, 3, 4), snap[:, :, None]], axis=2)
    fm = flat_map(scenario.crane, friction_laws(scenario, "CM"), d, smooth=True,
                  v_eps=float(cli_plan.extras["v_eps"]))
    assert np.allclose(fm.forces, cli_plan.forces) and np.allclose(fm.state, cli_plan.states)


@pytest.mark.parametrize("model", ["SM", "NFM"])
def test_hoist_over_other_models(model):
    check_plan(_plan("hoist_over", model), "hoist_over")


def test_three_obstacles_cm():
    check_plan(_plan("three_obstacles", "CM"), "three_obstacles")


def _exact_force_excess(plan: Plan, name: str, model: str) -> float:
    """Largest force-limit excess [N] of ``plan`` evaluated with friction ``model`` (exact sign)."""
    scenario = load_scenario(name)
    rep = recheck(scenario, model, plan.t, plan.flat, plan.snap)
    return max(rep.worst(f).violation for f in ("force_x", "force_y", "force_hoist"))


def test_nfm_plan_needs_more_force_than_the_cm_crane_has(cli_plan):
    nfm = _plan("hoist_over", "NFM")
    assert _exact_force_excess(nfm, "hoist_over", "CM") > 0.3  # the paper's point
    assert _exact_force_excess(cli_plan, "hoist_over", "CM") <= 1e-3 * 8.0
    # And NFM is (wrongly) faster.
    assert nfm.duration < cli_plan.duration


ROPE_LAYOUT = """
name: hanging_beam
crane:
  gravity: 9.81
  mass_rail: 2.2
  mass_trolley: 1.155
  mass_payload: 0.5
  inertia_x: 1.0
  inertia_y: 0.6
  inertia_hoist: 0.4
  friction:
    x: {viscous_pos: 12.0, viscous_neg: 10.0, dry_pos: [4.828, 18.034, -173.073, 456.755, -354.355],
        dry_neg: [4.495, 2.616, -80.966, 309.336, -309.336]}
    y: {viscous_pos: 8.0, viscous_neg: 9.0, dry_pos: [2.575, 7.649, -35.323, 39.248, -2.0],
        dry_neg: [2.905, -3.07, 5.883, 15.656, -26.112]}
    hoist: {viscous: 6.0, dry: 1.0}
limits:
  trolley_x: [0.0, 0.5]
  trolley_y: [0.0, 0.6]
  rope_length: [0.15, 0.70]
  force_x: [-8.0, 8.0]
  force_y: [-5.0, 5.0]
  force_hoist: [-7.5, -2.0]
start: [0.05, 0.15, -0.55]
goal: [0.45, 0.15, -0.55]
obstacles:
  - name: beam          # hangs from above: the payload fits under it, the rope does not
    x: [0.20, 0.28]
    y: [0.00, 0.30]
    z: [-0.30, -0.05]
"""


@pytest.fixture(scope="module")
def beam():
    return scenario_from_text(ROPE_LAYOUT)


def test_rope_constraint_makes_the_plan_go_around_the_beam(beam):
    result = plan_trajectory(beam, "CM", seed=0, progress=None)
    assert result.success, result.summary()
    plan = result.plan
    d = plan.derivatives_at(np.linspace(0, plan.duration, 2000))
    x, y = d[:, 0, 0], d[:, 1, 0]
    near = (x > 0.19) & (x < 0.29)
    assert near.any() and y[near].min() >= 0.30 + beam.planner.safety_margin - 1e-3  # around, not under


def test_payload_only_formulation_would_pass_under_the_beam(beam):
    laws = friction_laws(beam, "CM")
    guess = make_initial_guess(beam, laws, seed=0, payload_only=True)
    result = plan_trajectory(beam, "CM", seed=0, progress=None, guess=guess,
                             spec=PathSpec(obstacle_mode="payload"))
    assert result.converged
    plan = result.plan
    d = plan.derivatives_at(np.linspace(0, plan.duration, 2000))
    assert d[:, 1, 0].max() < 0.30  # the payload goes straight under the beam ...
    assert not result.recheck.worst("clearance[beam]").ok  # ... and the rope runs through it
    assert not result.success


def test_failed_plan_raises_and_writes_nothing(tmp_path, beam):
    # Impossible force limits: the hoist cannot lift faster than ... the task still needs motion.
    text = ROPE_LAYOUT.replace("force_x: [-8.0, 8.0]", "force_x: [-4.0, 4.0]")
    path = tmp_path / "impossible.yaml"
    path.write_text(text)
    out = tmp_path / "plan.npz"
    from drake_crane.cli import _parser
    from drake_crane.commands.plan import run_plan
    args = _parser().parse_args(["plan", str(path), "-o", str(out), "--solver", "ipopt", "--quiet"])
    with pytest.raises(PlanningFailed):
        run_plan(args)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hoist_over", "three_obstacles"])
@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
def test_full_matrix(name, model):
    check_plan(_plan(name, model), name)


@pytest.mark.slow
def test_same_seed_bit_identical(beam):
    a = plan_trajectory(beam, "SM", seed=3, progress=None).plan
    b = plan_trajectory(beam, "SM", seed=3, progress=None).plan
    for key in ("t", "flat", "snap", "forces", "states"):
        assert np.array_equal(getattr(a, key), getattr(b, key))
    assert np.array_equal(a.extras["guess_flat"], b.extras["guess_flat"])


@pytest.mark.slow
def test_three_obstacles_nfm_needs_more_force():
    nfm = _plan("three_obstacles", "NFM")
    cm = _plan("three_obstacles", "CM")
    assert _exact_force_excess(nfm, "three_obstacles", "CM") > 0.3
    assert _exact_force_excess(cm, "three_obstacles", "CM") <= 1e-3 * 8.0


def test_models_share_the_seeded_rrt_star_guess(cli_plan):
    """README: CM, SM and NFM are planned from the same seeded RRT* guess: the same payload
    path (only the guess's duration is each model's smallest admissible one)."""
    plans = {"CM": cli_plan, "SM": _plan("hoist_over", "SM"), "NFM": _plan("hoist_over", "NFM")}
    assert plans["CM"].extras["guess_waypoints"].shape[0] >= 2
    for m in ("SM", "NFM"):
        np.testing.assert_array_equal(plans[m].extras["guess_waypoints"], plans["CM"].extras["guess_waypoints"])
    assert {int(p.extras["seed"]) for p in plans.values()} == {0}


# ----------------------------------------------------------------------------- time-optimality
def documented_optima() -> dict[tuple[str, str], float]:
    """The best local optima T [s] listed in docs/PLANNING.md ("Best local optima found")."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "PLANNING.md").read_text()
    paragraph = " ".join(text.split("Best local optima found", 1)[1].split("every row", 1)[0].split())
    optima = {}
    for part in paragraph.split(":", 1)[1].split(";"):
        name = re.search(r"\b([a-z][a-z_]{3,})\b", part)
        if name is None:
            continue
        name = name.group(1)
        for model, value in re.findall(r"\b(CM|SM|NFM) (\d+\.\d+)", part):
            optima[(name, model)] = float(value)
    return optima


DEFAULT_RUN_PLANS = [("hoist_over", "CM"), ("hoist_over", "SM"), ("hoist_over", "NFM"),
                     ("three_obstacles", "CM")]


def test_documented_optima_are_read():
    optima = documented_optima()
    assert set(optima) == {(n, m) for n in ("hoist_over", "three_obstacles") for m in ("CM", "SM", "NFM")}
    assert optima[("hoist_over", "CM")] == 3.14805 and optima[("three_obstacles", "NFM")] == 3.7360


@pytest.mark.parametrize("name, model", DEFAULT_RUN_PLANS)
def test_plan_is_time_optimal(name, model):
    """T of the plan is within 1 % of the best optimum found (docs/PLANNING.md) and below the
    initial guess's T; a feasible but slow plan fails here."""
    plan = _plan(name, model)
    best = documented_optima()[(name, model)]
    assert abs(plan.duration - best) <= 0.01 * best, (plan.duration, best)
    assert plan.duration < float(plan.extras["guess_t"][-1])


@pytest.mark.parametrize("name, model", [("hoist_over", "SM")])
def test_program_cost_is_time_plus_weighted_snap(name, model):
    """The MathematicalProgram's cost evaluated at the returned plan equals
    T + lambda * sum_k h_k |snap_k|^2 computed from the plan's own arrays (the paper's cost),
    on a mesh whose reference duration differs from T (so the time scale c != 1 is tested)."""
    from drake_crane.planning.planner import DEFAULT_SCALES
    from drake_crane.planning.problem import Mesh, Trajectory, TrajectoryProblem

    scenario = load_scenario(name)
    plan = _plan(name, model)
    N = len(plan.snap)
    problem = TrajectoryProblem(scenario, friction_laws(scenario, model), Mesh(N, 1.3 * plan.duration),
                                v_eps=float(plan.extras["v_eps"]), scales=DEFAULT_SCALES)
    x = problem.decision_values(Trajectory(t=plan.t, flat=plan.flat, snap=plan.snap))
    prog = problem.prog
    cost = float(np.sum(prog.EvalBindings(prog.GetAllCosts(), x)))
    expected = plan.duration + scenario.planner.snap_weight * float(
        np.sum(np.diff(plan.t) * np.sum(plan.snap ** 2, axis=1)))
    assert cost == pytest.approx(expected, rel=1e-9)
    assert expected - plan.duration > 1e-3 * plan.duration  # the snap term is not negligible
