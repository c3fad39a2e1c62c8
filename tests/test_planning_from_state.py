"""Plans from a crane state (``plan_trajectory(..., initial_state=...)``, ``plan --from-state``):
the plan starts at the state (all 10 values, through the flat map), passes the dense re-check
and records the state; a state at rest is today's problem; a state from which no safe plan
exists exits 1 before any planning; a bad STATE.json exits 2 naming the file and the field."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.dynamics import rest_state
from drake_crane.files import load_plan
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning import plan_trajectory
from drake_crane.planning.evaluator import PathSpec
from drake_crane.planning.mesh import Mesh
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.program_arrays import ProgramArrays
from drake_crane.planning.start_state import STATE_FIELDS, StartState
from drake_crane.scenario import load_scenario

SCALES = np.array([0.3, 0.3, 1.0, 2.0, 30.0])


def plan_state(scenario, plan, t: float) -> np.ndarray:
    """The crane state (10,) a plan passes at its time ``t`` [s]."""
    laws = friction_laws(scenario, plan.model)
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]


def start_of(scenario, plan) -> np.ndarray:
    """The crane state at a plan's t = 0, through the flat map of its first piece."""
    return plan_state(scenario, plan, 0.0)


def test_a_plan_from_a_moving_swinging_state_starts_there(planned):
    """A point of a real plan (trolley moving, payload swinging, rope paying in): the plan from
    it starts at that state (1e-6, all 10 values), passes the re-check, records the state, and
    takes about what the rest of the original took (the rest of an optimum is near optimal)."""
    scenario = load_scenario("hoist_over")
    original = planned("hoist_over", "CM")
    state = plan_state(scenario, original, 1.0)
    assert abs(state[1]) > 0.05 and abs(state[5]) > 0.05 and abs(state[9]) > 0.01  # moving, swinging
    result = plan_trajectory(scenario, "CM", initial_state=state.tolist(), progress=None)
    assert result.success, result.summary()
    assert result.recheck.worst("start_state").ok
    np.testing.assert_allclose(start_of(scenario, result.plan), state, rtol=0, atol=1e-6)
    np.testing.assert_allclose(result.plan.extras["initial_state"], state)
    remaining = original.duration - 1.0
    assert abs(result.T - remaining) <= 0.03 * remaining, (result.T, remaining)


def test_a_state_at_rest_is_todays_problem():
    """From the rest state at the scenario's start the NLP is the rest-to-rest one: the same
    variable bounds, rows and row bounds (so the same plan)."""
    scenario = load_scenario("three_obstacles")
    laws = friction_laws(scenario, "CM")
    mesh = Mesh(20, 4.0)
    start = StartState.from_state(rest_state(np.asarray(scenario.start)), scenario.crane.gravity)
    today = ProgramArrays(TrajectoryProblem(scenario, laws, mesh, v_eps=1e-3, scales=SCALES, spec=PathSpec()))
    rest = ProgramArrays(TrajectoryProblem(scenario, laws, mesh, v_eps=1e-3, scales=SCALES, spec=PathSpec(),
                                           initial_state=start))
    np.testing.assert_allclose(rest.lower, today.lower, atol=1e-15)
    np.testing.assert_allclose(rest.upper, today.upper, atol=1e-15)
    np.testing.assert_array_equal(rest.nlp.g_lower, today.nlp.g_lower)
    x = np.random.default_rng(0).normal(0, 0.5, today.n)
    x[15::16] = 1.0
    np.testing.assert_allclose(rest.constraints(x), today.constraints(x))


@pytest.mark.parametrize("pins", ["state", "tension", "force"])
def test_the_start_rows_in_the_mumps_arrays_match_the_program(pins):
    """A moving start, with the tension (and the snap) pinned or not: the arrays' rows equal
    Drake's evaluation of the bindings (the start binding included), and their Jacobian
    entries and Hessian block are the start rows' own (checked by finite differences in
    test_planning_start_state.py), on interval 0's locals."""
    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, "CM")
    state = np.array([0.12, 0.15, 0.3, 0.02, 0.45, -0.26, 1.55, -0.1, -0.02, -0.05])
    start = StartState.from_state(state, scenario.crane.gravity)
    if pins != "state":
        moving = np.array([[0.1, 0.2, 0.3, -1.0, 5.0], [0.3, 0.0, -0.2, 0.5, -3.0], [-0.4, 0.1, 0.4, 0.2, 2.0]])
        start = start.pinned(moving, snap=pins == "force")
    problem = TrajectoryProblem(scenario, laws, Mesh(10, 2.0), v_eps=1e-3, scales=SCALES, spec=PathSpec(),
                                initial_state=start)
    count = {"state": 7, "tension": 9, "force": 12}[pins]
    assert problem.start_rows.count == count
    arrays = ProgramArrays(problem)
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.3, arrays.n)
    x[15::16] = 1.1
    arrays.check(x)  # raises unless the arrays equal the program's bindings
    first = arrays.m_eq + arrays.m_path  # the start rows come last
    assert len(arrays.nlp.g_lower) == first + count
    np.testing.assert_allclose(arrays.constraints(x)[first:], problem.start_rows.values(x[:16]))
    entries = arrays.nlp.jac_rows >= first
    J = np.zeros((count, arrays.n))
    J[arrays.nlp.jac_rows[entries] - first, arrays.nlp.jac_cols[entries]] = arrays.jacobian(x)[entries]
    np.testing.assert_allclose(J[:, :16], problem.start_rows.jacobian(x[:16]))
    assert not J[:, 16:].any()
    mult = np.zeros(len(arrays.nlp.g_lower))
    mult[first:] = rng.normal(0, 1, count)
    H = arrays.hessian_blocks(x, 0.0, mult)  # path-row multipliers zero: the start rows' alone
    np.testing.assert_allclose(H[0], problem.start_rows.hessian(x[:16], mult[first:]), atol=1e-12)
    assert not H[1:].any()


def write_state(path, state) -> None:
    path.write_text(json.dumps(dict(zip(STATE_FIELDS, [float(v) for v in state]))))


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("where, expected", [
    ((0.14, 0.2, 0.4, 0.0), "inside obstacle wall_a"),  # payload inside the wall
    ((0.105, 0.2, 0.4, 0.0), "within the safety margin of obstacle wall_a"),
    ((0.45, 0.5, 0.4, 2.0), "cannot stop before the end of its travel limits.trolley_x"),
])
def test_a_state_with_no_safe_plan_exits_1_before_planning(tmp_path, capsys, no_planning, where, expected):
    x_t, y_t, L, v = where
    state = [x_t, v, y_t, 0.0, L, 0.0, math.pi / 2, 0.0, 0.0, 0.0]
    write_state(tmp_path / "state.json", state)
    rc, out, err = run_cli(["plan", "three_obstacles", "--from-state", tmp_path / "state.json", "-o",
                            tmp_path / "p.npz", "--quiet"], capsys)
    assert rc == 1, err
    assert "no safe plan from the start state" in err and expected in err, err
    assert not (tmp_path / "p.npz").exists()


def test_a_fast_state_heading_into_an_obstacle_exits_1_naming_it(tmp_path, capsys, no_planning):
    """The payload at the wall's height 4 cm before its margin, moving at it at 1 m/s: the
    stopping bound finds that no force stops or lifts it in time (exit 1, naming the wall,
    before any planning). Moving away at the same speed, or at it slowly, there is no such
    certificate."""
    from drake_crane.planning.precheck import start_state_violations

    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, "CM")

    def state(v):
        return np.array([0.15, v, 0.3, 0.0, 0.6, 0.0, math.pi / 2, 0.0, 0.0, 0.0])

    write_state(tmp_path / "state.json", state(1.0))
    rc, _, err = run_cli(["plan", "hoist_over", "--from-state", tmp_path / "state.json", "-o", tmp_path / "p.npz",
                          "--quiet"], capsys)
    assert rc == 1 and "no safe plan from the start state" in err, err
    assert "runs into obstacle wall" in err and "whatever the forces do" in err, err
    assert not (tmp_path / "p.npz").exists()
    for v in (-1.0, 0.3):  # away from the wall; towards it, but within its braking distance
        assert start_state_violations(scenario, laws, state(v)) == []


def test_a_rope_that_does_not_hang_exits_1(tmp_path, capsys, no_planning):
    write_state(tmp_path / "state.json", [0.05, 0, 0.05, 0, 0.4, 0, math.pi / 2, 0, 1.6, 0])
    rc, _, err = run_cli(["plan", "three_obstacles", "--from-state", tmp_path / "state.json", "-o",
                          tmp_path / "p.npz", "--quiet"], capsys)
    assert rc == 1 and "does not hang below the trolley" in err, err


GOOD = dict(zip(STATE_FIELDS, [0.1, 0.05, 0.1, 0.0, 0.45, 0.0, math.pi / 2, 0.1, 0.0, 0.0]))


@pytest.mark.parametrize("content, field, problem", [
    (json.dumps({k: v for k, v in GOOD.items() if k != "alpha_dot"}), "alpha_dot", "missing"),
    (json.dumps({**GOOD, "gamma": 0.0}), "gamma", "unknown field"),
    (json.dumps(GOOD).replace('"L": 0.45', '"L": NaN'), "L", "must be a finite number"),
    (json.dumps({**GOOD, "x_t": "0.1"}), "x_t", "must be a finite number"),
    ("[0.1, 0.2]", None, "must be a JSON object"),
    ("{x_t: 1", None, "not JSON"),
])
def test_a_bad_state_file_exits_2_naming_the_file_and_field(tmp_path, capsys, no_planning, content, field,
                                                            problem):
    path = tmp_path / "state.json"
    path.write_text(content)
    rc, out, err = run_cli(["plan", "three_obstacles", "--from-state", path, "-o", tmp_path / "p.npz", "--quiet"],
                           capsys)
    assert rc == 2, err
    assert err.startswith("drake-crane plan: error: ") and err.count("\n") == 1, err
    assert str(path) in err and problem in err, err
    if field:
        assert f"field '{field}'" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.json"]


@pytest.mark.slow
def test_plan_from_state_through_the_cli(tmp_path, capsys, planned):
    """``plan --from-state`` with a row of a real plan writes a plan that starts there."""
    scenario = load_scenario("three_obstacles")
    state = plan_state(scenario, planned("three_obstacles", "CM"), 2.0)
    write_state(tmp_path / "state.json", state)
    rc, out, err = run_cli(["plan", "three_obstacles", "--from-state", tmp_path / "state.json", "-o",
                            tmp_path / "p.npz", "--quiet"], capsys)
    assert rc == 0, err
    plan = load_plan(tmp_path / "p.npz")
    np.testing.assert_allclose(start_of(scenario, plan), state, atol=1e-6)
    np.testing.assert_allclose(plan.extras["initial_state"], state)
