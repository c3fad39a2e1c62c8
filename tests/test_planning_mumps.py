"""IPOPT with MUMPS through IPOPT's C interface (``--solver ipopt-mumps``).

* The ctypes layer is right: an NLP with a known solution, including its multipliers
  (IPOPT's sign convention), options IPOPT refuses, and a callback's exception.
* The arrays it solves are the program's: cost, gradient, constraint rows and Jacobian
  equal Drake's own evaluation of the bindings (AutoDiff) at a perturbed guess.
* Multipliers moved onto the same mesh are unchanged; onto a mesh twice as fine, path
  multipliers halve.
* A real plan through it (the CLI, the default) and through Drake's IpoptSolver
  (``--solver ipopt``) is verified by the dense re-check, both at the same T.
* Without casadi the planner says so and plans with Drake's IpoptSolver.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_crane import files
from drake_crane.friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from drake_crane.planning import ipopt_c
from drake_crane.planning.initial_guess import make_initial_guess
from drake_crane.planning.ipopt import MUMPS_OPTIONS
from drake_crane.planning.mesh import Mesh
from drake_crane.planning.planner import DEFAULT_SCALES, guess_on_mesh
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.program_arrays import ProgramArrays, transfer_multipliers
from drake_crane.scenario import load_scenario


def test_the_library_of_the_installed_casadi_loads():
    # casadi is a dependency (pyproject.toml): its IPOPT must load, not be skipped.
    assert ipopt_c.available() == (True, "")
    assert "casadi" in ipopt_c.library_path()
    # The OpenBLAS that MUMPS calls runs one thread (more only spin on these small fronts).
    blas = ctypes.CDLL("libcasadi-tp-openblas.so.0", mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    assert blas.openblas_get_num_threads() == 1


def quadratic_nlp(objective=None) -> ipopt_c.NLP:
    """min (x0 - 1)^2 + (x1 - 2)^2  s.t.  x0 + x1 = 1, x1 <= 0.8: solution (0.2, 0.8); IPOPT's
    stationarity grad f + J^T lambda - z_L + z_U = 0 gives lambda = 1.6, z_U[1] = 0.8."""
    return ipopt_c.NLP(
        x_lower=np.array([-10.0, -np.inf]), x_upper=np.array([10.0, 0.8]),
        g_lower=np.array([1.0]), g_upper=np.array([1.0]),
        jac_rows=np.array([0, 0]), jac_cols=np.array([0, 1]),
        objective=objective or (lambda x: (x[0] - 1) ** 2 + (x[1] - 2) ** 2),
        gradient=lambda x: np.array([2 * (x[0] - 1), 2 * (x[1] - 2)]),
        constraints=lambda x: np.array([x[0] + x[1]]),
        jacobian=lambda x: np.array([1.0, 1.0]))


def test_c_interface_solves_a_known_nlp_with_its_multipliers():
    seen: list[int] = []
    sol = ipopt_c.solve(quadratic_nlp(), np.array([0.0, 0.0]), {"print_level": 0, "tol": 1e-10},
                        intermediate=lambda it, obj, viol: seen.append(it))
    assert sol.success and sol.solution_result == "SolutionResult.kSolutionFound"
    np.testing.assert_allclose(sol.x, [0.2, 0.8], atol=1e-7)
    np.testing.assert_allclose(sol.objective, 0.64 + 1.44, atol=1e-7)
    np.testing.assert_allclose(sol.mult_g, [1.6], atol=1e-6)
    np.testing.assert_allclose(sol.mult_x_upper, [0.0, 0.8], atol=1e-6)
    np.testing.assert_allclose(sol.mult_x_lower, [0.0, 0.0], atol=1e-6)
    assert seen and seen == sorted(seen) and sol.iterations == seen[-1]


def test_c_interface_passes_an_exact_hessian():
    """The same NLP with its Hessian of the Lagrangian (2 obj_factor I, the row is linear):
    Newton's method, the same solution and multipliers; without the callback, a clear error."""
    calls: list[tuple[float, float]] = []

    def hessian(x, obj_factor, lam):
        calls.append((obj_factor, float(lam[0])))
        return np.array([2.0 * obj_factor, 2.0 * obj_factor])  # lower triangle: (0, 0), (1, 1)

    nlp = dataclasses.replace(quadratic_nlp(), hess_rows=np.array([0, 1]), hess_cols=np.array([0, 1]),
                              hessian=hessian)
    sol = ipopt_c.solve(nlp, np.array([0.0, 0.0]), {"print_level": 0, "tol": 1e-10,
                                                    "hessian_approximation": "exact"})
    assert sol.success and calls
    np.testing.assert_allclose(sol.x, [0.2, 0.8], atol=1e-7)
    np.testing.assert_allclose(sol.mult_g, [1.6], atol=1e-6)
    with pytest.raises(ValueError, match="needs the NLP's hessian callback"):
        ipopt_c.solve(quadratic_nlp(), np.zeros(2), {"print_level": 0, "hessian_approximation": "exact"})


def test_c_interface_refuses_bad_options_and_raises_callback_errors():
    with pytest.raises(ValueError, match="no_such_option"):
        ipopt_c.solve(quadratic_nlp(), np.zeros(2), {"print_level": 0, "no_such_option": 1.0})

    def broken(x):
        raise ZeroDivisionError("in the objective")

    with pytest.raises(ZeroDivisionError, match="in the objective"):
        ipopt_c.solve(quadratic_nlp(broken), np.zeros(2), {"print_level": 0})


@pytest.fixture(scope="module")
def cold_problem():
    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, FrictionModel.CM)
    guess = make_initial_guess(scenario, laws, 0, v_eps=DEFAULT_V_EPS, progress=None)
    N = 32  # the planner's cold 80 ms stage of this scenario
    problem = TrajectoryProblem(scenario, laws, Mesh(N, N * 0.08), v_eps=DEFAULT_V_EPS, scales=DEFAULT_SCALES)
    return problem, guess_on_mesh(guess, N)


def test_arrays_are_the_programs_bindings(cold_problem):
    problem, start = cold_problem
    prog = problem.prog
    arrays = ProgramArrays(problem)
    rng = np.random.default_rng(3)
    x = problem.decision_values(start) * (1 + 0.01 * rng.standard_normal(prog.num_vars()))
    arrays.check(x)  # values: cost and every row against prog.EvalBindings
    # Gradient and Jacobian against Drake's AutoDiff evaluation of the same bindings.
    cost_grad = np.zeros(prog.num_vars())
    for b in prog.GetAllCosts():
        idx = np.array(prog.FindDecisionVariableIndices(b.variables()))
        np.add.at(cost_grad, idx, ExtractGradient(b.evaluator().Eval(InitializeAutoDiff(x[idx])))[0])
    np.testing.assert_allclose(arrays.gradient(x), cost_grad, rtol=1e-9, atol=1e-12)
    J = np.zeros((len(arrays.nlp.g_lower), prog.num_vars()))
    np.add.at(J, (arrays.nlp.jac_rows, arrays.nlp.jac_cols), arrays.jacobian(x))
    # Each binding as Drake's IpoptSolver calls it: AutoDiff over its own variables.
    rows_g, rows_J = [], []
    for b in list(prog.linear_equality_constraints()) + problem.path_bindings:
        idx = np.array(prog.FindDecisionVariableIndices(b.variables()))
        out = b.evaluator().Eval(InitializeAutoDiff(x[idx]))
        block = np.zeros((len(out), prog.num_vars()))
        block[:, idx] = ExtractGradient(out)
        rows_g.append(ExtractValue(out).ravel())
        rows_J.append(block)
    g_drake, J_drake = np.concatenate(rows_g), np.vstack(rows_J)
    np.testing.assert_allclose(arrays.constraints(x), g_drake, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(J, J_drake, rtol=1e-8, atol=1e-8 * np.abs(J_drake).max())
    # Bounds: the rest boundary conditions, the zero final snap and c in [0.2, 5].
    c_index = 16 * np.arange(problem.mesh.N) + 15  # c_k in the interleaved order
    assert np.all(arrays.lower[c_index] == 0.2) and np.all(arrays.upper[c_index] == 5.0)
    assert np.count_nonzero(arrays.lower == arrays.upper) == 12 + 12 + 3


def test_ctrl_c_while_ipopt_runs_ends_the_solve(cold_problem):
    """A Ctrl-C while IPOPT runs (sent by another thread after iteration 2, so that Python
    takes it at the entry of the next ctypes callback, outside any ``try`` of ours) ends the
    solve with KeyboardInterrupt, instead of being printed by ctypes and ignored; the handler
    is restored after it."""
    problem, start = cold_problem
    arrays = ProgramArrays(problem)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    running, sent = threading.Event(), threading.Event()
    seen: list[int] = []

    def ctrl_c():
        if running.is_set():
            signal.raise_signal(signal.SIGINT)
            sent.set()

    def on_iteration(iteration, objective, violation):
        seen.append(iteration)
        if iteration == 2:
            threading.Timer(0.02, ctrl_c).start()
        elif iteration == 10:
            # An iteration takes a few ms: if a loaded machine wakes the timer late, the solve
            # waits here for its Ctrl-C (at most 60 s) instead of running on to its end;
            # normally the Ctrl-C came iterations earlier, while IPOPT was in C.
            sent.wait(60)

    running.set()
    try:
        with pytest.raises(KeyboardInterrupt):
            ipopt_c.solve(arrays.nlp, problem.decision_values(start), dict(MUMPS_OPTIONS, print_level=0),
                          intermediate=on_iteration)
    finally:
        running.clear()
    assert 2 <= seen[-1] < 30  # stopped soon after (the stage takes about 39 iterations)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_multipliers_move_onto_a_mesh():
    rng = np.random.default_rng(0)
    N, R = 10, 7
    mask = rng.random((N, R)) < 0.6
    mult = (rng.standard_normal(13 * N - 1 + mask.sum()), rng.random(16 * N + 12), rng.random(16 * N + 12))
    same = transfer_multipliers(mask, mult, mask)
    for a, b in zip(same, mult):
        np.testing.assert_array_equal(a, b)
    fine = np.ones((2 * N, R), bool)
    g, zl, zu = transfer_multipliers(mask, mult, fine)
    path_old = np.zeros((N, R))
    path_old[mask] = mult[0][13 * N - 1:]
    np.testing.assert_allclose(g[13 * 2 * N - 1:].reshape(2 * N, R), np.repeat(path_old, 2, axis=0) / 2)
    np.testing.assert_array_equal(g[:24 * N].reshape(2 * N, 12), np.repeat(mult[0][:12 * N].reshape(N, 12), 2, axis=0))
    assert zl.shape == zu.shape == (16 * 2 * N + 12,)
    np.testing.assert_array_equal(zl[-12:], mult[1][-12:])


@pytest.mark.parametrize("solver", ["ipopt-mumps", "ipopt"])
def test_plan_through_either_ipopt_is_verified_at_the_same_T(tmp_path, solver):
    out = tmp_path / "plan.npz"
    exe = shutil.which("drake-crane") or str(Path(sys.executable).parent / "drake-crane")
    run = subprocess.run([exe, "plan", "hoist_over", "--model", "CM", "--solver", solver, "-o", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "coarse solve 1" in run.stdout and "re-check" in run.stdout and "PASSED" in run.stdout
    assert "This program contains Ipopt" not in run.stdout  # IPOPT's banner is suppressed
    plan = files.load_plan(out)
    assert str(plan.extras["solver"]) == solver
    # T = 3.1492 s (docs/PLANNING.md, both paths): the same optimum to 0.1 %.
    assert plan.duration == pytest.approx(3.1492, rel=1e-3)


def test_without_casadi_the_planner_says_so_and_uses_drakes_ipopt():
    code = ("import sys; sys.modules['casadi'] = None\n"
            "from drake_crane.planning import ipopt_c, planner\n"
            "said = []\n"
            "print(planner._solver_available('ipopt-mumps', said.append))\n"
            "print(said[0])\n"
            "print(ipopt_c.available())\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, message, available = run.stdout.splitlines()[:3]
    assert first == "ipopt"
    assert "casadi package" in message and "not installed" in message and "Drake's IpoptSolver" in message
    assert available.startswith("(False")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hoist_over", "three_obstacles"])
@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
def test_shared_cases_on_both_paths(name, model):
    """The six shared cases through MUMPS (the default) and Drake's IpoptSolver: both plans
    verified by the dense re-check, T the same to 0.1 % (measured: 0.02 % at most)."""
    from drake_crane.planning.planner import plan_trajectory

    scenario = load_scenario(name)
    plans = {s: plan_trajectory(scenario, model, seed=0, progress=None, solver=s) for s in ("ipopt-mumps", "ipopt")}
    for solver, r in plans.items():
        assert r.success and r.recheck.passed, (solver, r.status)
        assert str(r.plan.extras["solver"]) == solver
    assert plans["ipopt-mumps"].T == pytest.approx(plans["ipopt"].T, rel=1e-3)
