"""The exact Hessian of the Lagrangian on the MUMPS path (``planning.path_hessian``).

* The compiled run of the CasADi flat map's instruction list gives CasADi's own numbers (the
  CasADi flat map itself is held to the compiled rows in ``test_formulas.py``).
* A clearance row's curvature in the segment's end points equals second differences of the
  exact distance (rope segment, rope point, payload) wherever the distance is smooth.
* On a fine stage of each scenario (knots dt apart, at a perturbed RRT* guess, random
  multipliers on every path row), the Hessian IPOPT receives equals second differences of
  the Lagrangian's values, interval by interval: a finite-difference check of the Hessian
  independent of our Jacobian (instead of IPOPT's ``derivative_test second-order``:
  IPOPT's test differentiates our finite-difference Jacobian again and
  needs one Hessian per constraint row).
* A fine stage solved with the exact Hessian from the coarse stage's solution and
  multipliers reaches the L-BFGS solve's T; so does a band plan's with the convexified one
  (each interval's block cut to its positive semi-definite part, which Moreau's
  decomposition characterizes as the nearest such matrix).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from drake_crane.friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from drake_crane.planning.compiled import CompiledPathEvaluator, _flat_outputs
from drake_crane.shapes import box, cylinder
from drake_crane.planning.evaluator import N_LOCAL, PathEvaluator, PathSpec
from drake_crane.planning.initial_guess import make_initial_guess
from drake_crane.planning.mesh import Mesh
from drake_crane.planning.path_hessian import N_PARAMS, PathHessian, _clearance_hessian, _program, _run, flat_map_sx
from drake_crane.planning.planner import DEFAULT_SCALES, guess_on_mesh, plan_trajectory
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.program_arrays import ProgramArrays, psd_part
from drake_crane.scenario import load_scenario, scenario_from_text
from test_reliability_cli import OPEN_FLOOR


def random_derivatives(rng: np.random.Generator, n: int) -> np.ndarray:
    """n payload-derivative vectors (15, axis-major orders 0..4) of plausible size: the payload
    below the trolley, accelerations well below g."""
    D = rng.normal(size=(n, 3, 5)) * np.array([0.3, 0.3, 1.0, 2.0, 30.0])
    D[:, :2, 0] += 0.5
    D[:, 2, 0] = -0.4 - np.abs(D[:, 2, 0])
    D[:, :, 2] *= 0.5
    return D.reshape(n, 15)


def test_the_compiled_instruction_list_gives_casadis_numbers():
    F, code = _program()
    rng = np.random.default_rng(4)
    n = 7
    X = np.vstack([random_derivatives(rng, n).T, rng.normal(size=(16, n)),
                   np.abs(rng.normal(size=(N_PARAMS, n))) + 0.1])
    Y = _run(*code, X)
    for j in range(n):
        outs = F(X[:15, j], X[15:25, j], X[25:31, j], X[31:, j])
        ref = np.concatenate([np.array(o).ravel(order="F") for o in outs])
        np.testing.assert_allclose(Y[:, j], ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(ref)))


@pytest.mark.parametrize("shape, prm", [(box, np.array([0.2, -0.1, -1.0, 0.5, 0.3, -0.4])),
                                        (cylinder, np.array([0.35, 0.1, 0.2, -1.0, -0.4]))], ids=["box", "cylinder"])
def test_clearance_curvature_equals_second_differences_of_the_distance(shape, prm):
    rng = np.random.default_rng(5)

    def distance(u, mode, lam):
        a, b = np.array([u[0], u[1], 0.0]), u[2:].copy()
        if mode == 0:
            return shape.nb_segment(a, b, prm)[0]
        p = (1 - lam) * a + lam * b
        return float(shape.point_distance(p, prm))

    def second_differences(u, mode, lam, h):
        E = np.eye(5) * h
        return np.array([[(distance(u + E[i] + E[j], mode, lam) - distance(u + E[i] - E[j], mode, lam)
                           - distance(u - E[i] + E[j], mode, lam) + distance(u - E[i] - E[j], mode, lam))
                          / (4 * h * h) for j in range(5)] for i in range(5)])

    checked = {0: 0, 1: 0, 2: 0}
    for trial in range(450):
        mode = trial % 3
        lam = 0.3 if mode == 1 else 1.0
        u = rng.uniform([-0.5, -0.6, -0.5, -0.6, -1.5], [1.2, 1.0, 1.2, 1.0, -0.1])
        if distance(u, mode, lam) < 1e-3:
            continue
        H, grad_a = np.empty((5, 5)), np.empty(2)
        _clearance_hessian(np.array([u[0], u[1], 0.0]), u[2:].copy(), prm, shape.nb_point, shape.nb_segment,
                           shape.nb_point_hessian, mode, lam, grad_a, H)
        fd, fd_half = second_differences(u, mode, lam, 1e-4), second_differences(u, mode, lam, 3e-5)
        scale = np.max(np.abs(fd)) + 1e-3
        if np.max(np.abs(fd - fd_half)) > 1e-3 * scale:
            continue  # a kink of the distance (closest feature or segment end changes) within the steps
        checked[mode] += 1
        np.testing.assert_allclose(H, fd, atol=2e-4 * scale, err_msg=f"mode {mode}, u = {u}")
    assert all(n >= 100 for n in checked.values()), checked  # most cases are smooth


def fine_stage(name: str, payload_mass=None) -> tuple[TrajectoryProblem, np.ndarray]:
    """A fine stage (knots dt apart) over 0.6 x the RRT* guess's duration, at the guess
    perturbed by 5 % (so that no row is at a symmetric point)."""
    scenario = load_scenario(name)
    laws = friction_laws(scenario, FrictionModel.CM)
    guess = make_initial_guess(scenario, laws, 0, v_eps=DEFAULT_V_EPS, progress=None)
    dt = scenario.planner.dt
    N = int(round(0.6 * guess.T / dt))
    problem = TrajectoryProblem(scenario, laws, Mesh(N, N * dt), v_eps=DEFAULT_V_EPS, scales=DEFAULT_SCALES,
                                spec=PathSpec(payload_mass=payload_mass))
    x = problem.decision_values(guess_on_mesh(guess, N))
    rng = np.random.default_rng(6)
    x[:N * N_LOCAL] *= 1.0 + 0.05 * rng.normal(size=N * N_LOCAL)
    return problem, x


@pytest.mark.parametrize("name,payload_mass", [("hoist_over", None), ("three_obstacles", None),
                                               ("hoist_over", (0.35, 0.65))])
def test_hessian_of_the_lagrangian_on_a_fine_stage(name, payload_mass):
    problem, x = fine_stage(name, payload_mass)
    arrays = ProgramArrays(problem)
    N, n = arrays.N, arrays.n
    rng = np.random.default_rng(7)
    m = len(arrays.nlp.g_lower)
    mult = rng.normal(size=m)
    obj_factor = 0.7
    # What IPOPT receives: the lower triangles in hess_rows / hess_cols.
    lower = sp.coo_matrix((arrays.hessian(x, obj_factor, mult), (arrays.nlp.hess_rows, arrays.nlp.hess_cols)),
                          shape=(n, n)).toarray()
    assert np.all(arrays.nlp.hess_rows >= arrays.nlp.hess_cols)
    H = lower + np.tril(lower, -1).T
    blocks = arrays.hessian_blocks(x, obj_factor, mult)
    for k in range(0, N, max(1, N // 7)):
        sl = slice(N_LOCAL * k, N_LOCAL * (k + 1))
        # (the blocks' upper triangles equal their lower ones to rounding)
        np.testing.assert_allclose(H[sl, sl], blocks[k], rtol=1e-12, atol=1e-12 * np.abs(blocks[k]).max())
    assert np.count_nonzero(H[:, N_LOCAL * N:]) == 0  # the last knot enters only linear rows

    # The Lagrangian per interval: obj_factor * its snap cost + its path rows' multipliers x rows.
    path_of = np.zeros(m, int) - 1
    path_of[arrays.m_eq:] = arrays.kk

    def lagrangian(xv: np.ndarray) -> np.ndarray:
        V = xv[:N * N_LOCAL].reshape(N, N_LOCAL)
        per = obj_factor * arrays.k_cost * np.sum(V[:, 12:15] ** 2, 1) * V[:, 15] ** -7.0
        rows = arrays.constraints(xv)
        return per + np.bincount(path_of[arrays.m_eq:], mult[arrays.m_eq:] * rows[arrays.m_eq:], minlength=N)

    # Second differences at h and h / 2 (scaled variables): their truncation error (~h^2, a
    # median of 4e-6 relative at h = 1e-4) is far below 1e-3; an interval where the two disagree
    # has a kink within reach (a clearance's closest feature changes) and is not compared.
    smooth, worst = 0, 0.0
    for trial in range(3):
        v = np.zeros(n)
        v[:N * N_LOCAL] = rng.normal(size=N * N_LOCAL)
        V = v[:N * N_LOCAL].reshape(N, N_LOCAL)
        quad = np.einsum("ki,kij,kj->k", V, blocks, V)
        L0 = lagrangian(x)
        fd_h, fd_half = ((lagrangian(x + h * v) - 2 * L0 + lagrangian(x - h * v)) / h ** 2 for h in (1e-4, 5e-5))
        scale = np.abs(fd_half) + 1e-3 * np.median(np.abs(fd_half))
        ok = np.abs(fd_h - fd_half) <= 1e-4 * scale
        smooth += int(ok.sum())
        err = np.abs(quad - fd_half) / scale
        worst = max(worst, float(err[ok].max()))
        assert np.all(err[ok] < 1e-3), (trial, np.nonzero(ok & (err >= 1e-3))[0], err[ok].max())
    assert smooth >= 0.85 * 3 * N, (smooth, 3 * N, worst)  # the check is not vacuous


@pytest.mark.parametrize("scenario,model,kwargs,hessian", [
    ("hoist_over", "NFM", {}, "exact"),
    ("open floor", "CM", {"friction_uncertainty": 0.3}, "exact, convexified"),  # a band plan
])
def test_fine_stages_use_the_exact_hessian_and_reach_the_quasi_newton_optimum(scenario, model, kwargs, hessian):
    from drake_crane.planning import PlannerOptions, StageTuning

    scenario = scenario_from_text(OPEN_FLOOR) if scenario == "open floor" else load_scenario(scenario)
    exact = plan_trajectory(scenario, model, PlannerOptions(**kwargs), progress=None)
    lbfgs = plan_trajectory(scenario, model, PlannerOptions(**kwargs, tuning=StageTuning(exact_hessian=False)),
                            progress=None)
    assert exact.success and lbfgs.success and exact.recheck.passed
    fine = [s for s in exact.solves if s["stage"].startswith(("solve", "full solve"))]
    assert fine and all(s["hessian"] == hessian for s in fine)
    assert all(s["hessian"] == "limited-memory" for s in exact.solves if s not in fine)
    assert all(s["hessian"] == "limited-memory" for s in lbfgs.solves)
    assert exact.T == pytest.approx(lbfgs.T, rel=1e-3)


def test_psd_part_is_the_projection_onto_the_psd_cone():
    """Moreau's decomposition characterizes the Frobenius-nearest positive semi-definite P of a
    symmetric H: P >= 0, H - P <= 0 and <P, H - P> = 0. Checked on random blocks (semi-definite
    ones stay as they are) and on the exact blocks of a range plan's fine stage, which are
    indefinite (so the convexified Hessian IPOPT receives differs from the exact one)."""
    rng = np.random.default_rng(11)
    A = rng.normal(size=(200, N_LOCAL, N_LOCAL))
    sym = A + np.swapaxes(A, 1, 2)
    sym[:50] = A[:50] @ np.swapaxes(A[:50], 1, 2)
    problem, x = fine_stage("hoist_over", (0.35, 0.65))
    mult = np.random.default_rng(7).normal(size=len(ProgramArrays(problem).nlp.g_lower))
    exact = ProgramArrays(problem).hessian_blocks(x, 0.7, mult)
    convex = ProgramArrays(problem, convex_hessian=True).hessian_blocks(x, 0.7, mult)
    assert np.mean(np.linalg.eigvalsh(exact)[:, 0] < -1e-9 * np.abs(exact).max((1, 2))) > 0.5
    for H, P in ((sym, psd_part(sym)), (exact, convex)):
        scale = np.abs(H).max((1, 2))[:, None]
        np.testing.assert_allclose(P, np.swapaxes(P, 1, 2), rtol=0, atol=1e-12 * scale.max())
        assert np.all(np.linalg.eigvalsh(P) >= -1e-12 * scale)
        assert np.all(np.linalg.eigvalsh(H - P) <= 1e-12 * scale)
        assert np.all(np.abs(np.einsum("nij,nij->n", P, H - P)) <= 1e-12 * scale[:, 0] ** 2)
    np.testing.assert_allclose(psd_part(sym[:50]), sym[:50], rtol=0, atol=1e-12 * np.abs(sym[:50]).max())


def test_the_warm_step_compiles_the_hessian_kernels_the_planner_calls():
    """After the install step's ``compile_ahead``, a real fine-stage Hessian (another scenario,
    model and row mask, through ``ProgramArrays``) adds no compiled signature: the first plan
    after an install loads these kernels from numba's cache instead of compiling them."""
    from drake_crane.planning import path_hessian, warm

    warm.compile_ahead()
    kernels = (path_hessian._run, path_hessian._weights, path_hessian._assemble)
    before = [list(k.signatures) for k in kernels]
    assert all(before)
    scenario = load_scenario("three_obstacles")
    mask = np.ones((8, PathEvaluator(scenario, friction_laws(scenario, FrictionModel.SM), DEFAULT_V_EPS).n_rows), bool)
    mask[:, ::3] = False
    problem = TrajectoryProblem(scenario, friction_laws(scenario, FrictionModel.SM), Mesh(8, 0.8),
                                v_eps=DEFAULT_V_EPS, scales=DEFAULT_SCALES, row_mask=mask)
    arrays = ProgramArrays(problem)
    x = np.linspace(0.2, 1.0, arrays.n)
    arrays.hessian(x, 1.0, np.ones(len(arrays.nlp.g_lower)))
    assert [list(k.signatures) for k in kernels] == before
