"""A :class:`~.problem.TrajectoryProblem`'s ``MathematicalProgram`` read into IPOPT's array
form (:class:`~.ipopt_c.NLP`), for the MUMPS path.

What is read from the program's bindings: the bounding boxes (variable bounds), the
linear equalities (the exact dynamics and the c_k = c_{k+1} rows: sparse rows), the linear
cost (c_0 T0: a constant gradient). The snap cost lambda h0 |w_k|^2 / c_k^7 (one expression
binding per interval) and the path constraints (one binding per interval over its 16
locals) are evaluated for all intervals in one call of the same compiled evaluator the
bindings call, instead of 2N Python callbacks. The first evaluation is checked against
Drake's own evaluation of every binding (:meth:`ProgramArrays.check`).

With ``convex_hessian`` the Hessian blocks are made positive semi-definite one interval at a
time (:func:`psd_part`; band and range plans' fine stages, see docs/PLANNING.md, "Solving":
why convexified on band and range plans).

Variable order: the program's (interleaved per interval ``[y_k, w_k, c_k]``, then y_N).
Constraint rows: the linear equalities, then the kept path rows, interval-major (the
bindings' order), then the start rows of a plan from a crane state (:mod:`.start_state`:
7 rows, or with a pinned tension up to 12, over interval 0's locals, their Hessian added to
interval 0's block).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .evaluator import N_LOCAL
from .ipopt_c import NLP
from .path_hessian import PathHessian


def psd_part(H: np.ndarray) -> np.ndarray:
    """(..., n, n) symmetric blocks with their negative eigenvalues set to zero: each block's
    nearest positive semi-definite matrix in the Frobenius norm (Higham, 1988)."""
    ev, Q = np.linalg.eigh(H)
    return (Q * np.maximum(ev, 0.0)[..., None, :]) @ np.swapaxes(Q, -1, -2)


class ProgramArrays:
    """IPOPT's arrays of a :class:`~.problem.TrajectoryProblem`'s program; with
    ``convex_hessian`` its Hessian blocks are their positive semi-definite parts."""

    def __init__(self, problem, convex_hessian: bool = False):
        prog, self.problem = problem.prog, problem
        self.convex_hessian = convex_hessian
        N = self.N = problem.mesh.N
        n = self.n = prog.num_vars()
        lam = problem.scenario.planner.snap_weight
        expected_costs = N if lam > 0 else 0
        self.start = problem.start_rows  # None: rest at the start (bounds only)
        n_start = 0 if self.start is None else self.start.count
        if (len(prog.generic_costs()) != expected_costs or len(prog.generic_constraints()) != N + (n_start > 0)
                or prog.quadratic_costs() or prog.linear_constraints() or prog.lorentz_cone_constraints()
                or prog.rotated_lorentz_cone_constraints() or prog.linear_complementarity_constraints()):
            raise RuntimeError("the program has bindings the MUMPS path does not read")
        self.lower, self.upper = np.full(n, -np.inf), np.full(n, np.inf)
        for b in prog.bounding_box_constraints():
            idx = np.array(prog.FindDecisionVariableIndices(b.variables()))
            self.lower[idx] = np.maximum(self.lower[idx], b.evaluator().lower_bound())
            self.upper[idx] = np.minimum(self.upper[idx], b.evaluator().upper_bound())
        blocks, lo, hi = [], [], []
        for b in prog.linear_equality_constraints():
            idx = np.array(prog.FindDecisionVariableIndices(b.variables()))
            A = b.evaluator().get_sparse_A().tocoo()
            blocks.append(sp.csr_matrix((A.data, (A.row, idx[A.col])), shape=(A.shape[0], n)))
            lo.append(b.evaluator().lower_bound())
            hi.append(b.evaluator().upper_bound())
        self.A = sp.vstack(blocks).tocsr()
        self.m_eq = self.A.shape[0]
        self.grad_linear, self.f0 = np.zeros(n), 0.0
        for b in prog.linear_costs():
            self.grad_linear[np.array(prog.FindDecisionVariableIndices(b.variables()))] += b.evaluator().a()
            self.f0 += b.evaluator().b()
        self.k_cost = lam * problem.mesh.h0 * problem.sw ** 2 if lam > 0 else 0.0
        self.kk, self.rr = np.nonzero(problem.row_mask)  # kept path rows, interval-major
        self.m_path = len(self.kk)
        g_lower = np.concatenate(lo + [problem.row_lower[self.kk, self.rr], np.zeros(n_start)])
        g_upper = np.concatenate(hi + [problem.row_upper[self.kk, self.rr], np.zeros(n_start)])
        A = self.A.tocoo()
        path_rows = self.m_eq + np.arange(self.m_path)
        start_rows = self.m_eq + self.m_path + np.arange(n_start)
        jac_rows = np.concatenate([A.row, np.repeat(path_rows, N_LOCAL), np.repeat(start_rows, N_LOCAL)])
        jac_cols = np.concatenate([A.col, (N_LOCAL * self.kk[:, None] + np.arange(N_LOCAL)).ravel(),
                                   np.tile(np.arange(N_LOCAL), n_start)])
        self._A_data = A.data
        self._memo: tuple | None = None
        # The Hessian of the Lagrangian: one 16 x 16 block per interval (the linear rows have
        # none), its lower triangle.
        self._il, self._jl = np.tril_indices(N_LOCAL)
        blocks = N_LOCAL * np.arange(N)[:, None]
        self._path_hessian: PathHessian | None = None
        self.nlp = NLP(x_lower=self.lower, x_upper=self.upper, g_lower=g_lower, g_upper=g_upper,
                       jac_rows=jac_rows, jac_cols=jac_cols, objective=self.objective,
                       gradient=self.gradient, constraints=self.constraints, jacobian=self.jacobian,
                       hess_rows=(blocks + self._il).ravel(), hess_cols=(blocks + self._jl).ravel(),
                       hessian=self.hessian)

    # -- evaluation ----------------------------------------------------------------------
    def _locals(self, x: np.ndarray) -> np.ndarray:
        return x[:N_LOCAL * self.N].reshape(self.N, N_LOCAL)

    def _rows(self, x: np.ndarray, jacobian: bool):
        """Path rows (N, R) and, with ``jacobian``, their Jacobians (N, R, 16); the last call
        is kept, so that IPOPT's g and Jacobian requests at one x evaluate once."""
        key = x.tobytes()
        if self._memo is not None and self._memo[0] == key and (self._memo[1] or not jacobian):
            return self._memo[2]
        p = self.problem
        out = p.compiled.evaluate_locals(self._locals(x), p.col_scale, p.mesh.h0, jacobian)
        self._memo = (key, jacobian, out)
        return out

    def objective(self, x: np.ndarray) -> float:
        V = self._locals(x)
        snap = np.sum(np.sum(V[:, 12:15] ** 2, 1) * V[:, 15] ** -7.0) if self.k_cost else 0.0
        return float(self.f0 + self.grad_linear @ x + self.k_cost * snap)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        g = self.grad_linear.copy()
        if self.k_cost:
            V = self._locals(x)
            w, c = V[:, 12:15], V[:, 15]
            G = np.zeros((self.N, N_LOCAL))
            G[:, 12:15] = 2 * self.k_cost * w * (c ** -7.0)[:, None]
            G[:, 15] = -7 * self.k_cost * np.sum(w * w, 1) * c ** -8.0
            g[:N_LOCAL * self.N] += G.ravel()
        return g

    def constraints(self, x: np.ndarray) -> np.ndarray:
        # Values only: IPOPT evaluates g at every line-search trial point but the Jacobian only
        # at accepted ones (hoist_over NFM: 397 g, 174 Jacobian calls), and a Jacobian costs
        # some 30 value evaluations (central differences in 15 directions).
        rows, _ = self._rows(x, False)
        start = [] if self.start is None else [self.start.values(x[:N_LOCAL])]
        return np.concatenate([self.A @ x, rows[self.kk, self.rr]] + start)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        _, J = self._rows(x, True)
        start = [] if self.start is None else [self.start.jacobian(x[:N_LOCAL]).ravel()]
        return np.concatenate([self._A_data, J[self.kk, self.rr].ravel()] + start)

    def hessian_blocks(self, x: np.ndarray, obj_factor: float, mult_g: np.ndarray) -> np.ndarray:
        """(N, 16, 16): the Hessian of obj_factor * cost + mult_g . g per interval, exact (the
        snap cost's by hand, the path rows' by :class:`~.path_hessian.PathHessian`); with
        ``convex_hessian`` each block's positive semi-definite part (:func:`psd_part`)."""
        p = self.problem
        if self._path_hessian is None:
            self._path_hessian = PathHessian(p.compiled)
        V = self._locals(x)
        lam = np.zeros(p.row_mask.shape)
        lam[self.kk, self.rr] = mult_g[self.m_eq:self.m_eq + self.m_path]
        H = self._path_hessian.hessian(V, p.col_scale, p.mesh.h0, lam) + self.snap_hessian(V, obj_factor)
        if self.start is not None:
            H[0] += self.start.hessian(V[0], mult_g[self.m_eq + self.m_path:])
        return psd_part(H) if self.convex_hessian else H

    def snap_hessian(self, V: np.ndarray, obj_factor: float = 1.0) -> np.ndarray:
        """(N, 16, 16): obj_factor x the Hessian of the snap cost k |w_k|^2 / c_k^7 per interval
        (locals ``V``); zero without a snap weight."""
        H = np.zeros((self.N, N_LOCAL, N_LOCAL))
        k = self.k_cost * obj_factor
        if k:
            w, c = V[:, 12:15], V[:, 15]
            for a in range(3):
                H[:, 12 + a, 12 + a] = 2 * k * c ** -7.0
                H[:, 15, 12 + a] = H[:, 12 + a, 15] = -14 * k * w[:, a] * c ** -8.0
            H[:, 15, 15] = 56 * k * np.sum(w * w, 1) * c ** -9.0
        return H

    def hessian(self, x: np.ndarray, obj_factor: float, mult_g: np.ndarray) -> np.ndarray:
        """IPOPT's Hessian values (lower triangles of the blocks, in ``nlp.hess_rows`` order)."""
        return self.hessian_blocks(x, obj_factor, mult_g)[:, self._il, self._jl].ravel()

    # -- the same program as Drake evaluates it ------------------------------------------
    def check(self, x: np.ndarray, rtol: float = 1e-9) -> None:
        """Raise ``RuntimeError`` unless cost, gradient-free constraint values and bounds agree
        with Drake's evaluation of the program's own bindings at ``x``."""
        prog = self.problem.prog
        cost = float(np.sum(prog.EvalBindings(prog.GetAllCosts(), x)))
        ours = self.objective(x)
        if not np.isclose(ours, cost, rtol=rtol, atol=1e-12):
            raise RuntimeError(f"the MUMPS path's cost {ours!r} differs from the program's {cost!r}")
        start = [] if self.start is None else [prog.EvalBinding(self.problem.start_binding, x)]
        rows = np.concatenate([prog.EvalBindings(prog.linear_equality_constraints(), x),
                               prog.EvalBindings(self.problem.path_bindings, x)] + start)
        g = self.constraints(x)
        scale = 1.0 + np.abs(rows)
        if rows.shape != g.shape or np.max(np.abs(g - rows) / scale) > 1e-8:
            raise RuntimeError("the MUMPS path's constraint rows differ from the program's bindings")


def transfer_multipliers(old_mask: np.ndarray, multipliers: tuple, new_mask: np.ndarray,
                         k_old: np.ndarray | None = None, ratio: float | None = None,
                         start_rows: int | None = None) -> tuple:
    """A solved stage's multipliers (mult_g, mult_x_lower, mult_x_upper) moved onto the next
    stage's mesh, for a dual warm start: each new interval takes those of the old interval
    at the same normalized time. The dynamics and c_k = c_{k+1} rows' (costates) and the bound
    multipliers carry over as they are; path-row multipliers, like the rows' weight in the
    Lagrangian per unit time, scale with the spacing ratio N_old / N_new; the start rows of a
    plan from a crane state (after the path rows) carry over as they are (``start_rows``: the
    new problem's count of them, zeros if the old problem had another count). ``old_mask`` and
    ``new_mask`` (N, R) are the two problems' kept path rows. ``k_old`` (N_new,) names the old
    interval each new one takes them from and ``ratio`` the spacing ratio h_new / h_old (a
    replan over the rest of a move: :mod:`.replanner`); by default the two meshes span the
    same normalized time."""
    mult_g, z_lower, z_upper = multipliers
    No, Nn = old_mask.shape[0], new_mask.shape[0]
    if k_old is None:
        k_old, ratio = np.minimum((np.arange(Nn) * No) // Nn, No - 1), No / Nn
    m_eq_old = 12 * No + No - 1
    m_path_old = int(old_mask.sum())
    path = np.zeros(old_mask.shape)
    path[old_mask] = mult_g[m_eq_old:m_eq_old + m_path_old]
    start = mult_g[m_eq_old + m_path_old:]
    if start_rows is not None and len(start) != start_rows:
        start = np.zeros(start_rows)
    dynamics = mult_g[:12 * No].reshape(No, 12)[k_old].ravel()
    c_rows = mult_g[12 * No:m_eq_old][np.minimum(k_old[:-1], No - 2)]
    mult = np.concatenate([dynamics, c_rows, (path[k_old] * ratio)[new_mask], start])
    bounds = []
    for z in (z_lower, z_upper):
        per_interval = z[:N_LOCAL * No].reshape(No, N_LOCAL)
        moved = np.concatenate([per_interval[k_old].ravel(), z[N_LOCAL * No:]])  # y_N's 12 last
        moved[N_LOCAL * (Nn - 1) + 12:N_LOCAL * (Nn - 1) + 15] = per_interval[No - 1, 12:15]  # zero final snap
        bounds.append(moved)
    return mult, bounds[0], bounds[1]
