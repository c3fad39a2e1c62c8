"""The trajectory NLP (paper Sec. III) as a Drake ``MathematicalProgram``, solved with IPOPT.

Reformulation (same problem, stated in normalized time)
-------------------------------------------------------
The final time is T = c * T0 with a fixed reference T0 (the mesh duration) and a free
scale c. In normalized time tau = t / c the flat output y(tau) = r_p(c tau) has
derivatives y^(i) = c^i r_p^(i), and the chain of integrators keeps its form with the
normalized snap w = c^4 r_p^(4). With N intervals of fixed normalized length h0 = T0 / N and
w constant per interval, the exact discretization (RK4 is exact here; so is the Taylor
polynomial) is *linear*:

    y_{k+1,i} = sum_{j=i..3} h0^(j-i)/(j-i)! y_{k,j} + h0^(4-i)/(4-i)! w_k     (i = 0..3)

so the dynamics are sparse linear equalities evaluated in C++. Physical quantities are
r_p^(i) = y^(i) / c^i, the knot spacing is h = c h0 and the cost is

    T + lambda int |snap|^2 dt = c T0 + lambda h0 sum_k |w_k|^2 / c^7 .

As docs/PAPER_NOTES.md (Drake facts) says, c is duplicated per interval (c_k = c_{k+1} as linear equalities) so
that no single variable is a dense Jacobian column. Variables are scaled by derivative
order (scales from the guess) and c ~ 1.

Path constraints (one Python binding per interval over its 16 local variables, evaluated
by the compiled evaluator :mod:`.compiled`, which computes the rows of
:mod:`.evaluator`): actuator-force limits at 3 sub-samples
including both one-sided limits at each knot, with a conservative dry-friction sign (exact
sign feasibility), trolley x/y, rope length, z_p'' + g >= q_min and rope/payload clearance
at 2 sub-samples. Boundary conditions: rest at start and goal (all 12 flat states), zero snap
in the last interval. From a given crane state (``initial_state``) the start knot's positions
are bounds and its velocity, acceleration and jerk one binding of 7 rows over interval 0's
locals (:mod:`.start_state`: the rope tension and its rate at t = 0 stay free, unless the
start pins them, and then also the snap of interval 0, if asked, in up to 5 more rows). The
scenario's optional payload bounds (``limits.payload_x/y/z``) bound the payload position at
the inner knots (variable bounds; the dense re-check checks them between the knots).
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
import uuid

import numpy as np
from pydrake.autodiffutils import ExtractValue, InitializeAutoDiff
from scipy.sparse import coo_matrix
from pydrake.solvers import (IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions)

from ..friction import FrictionLaws
from ..scenario import Scenario
from .compiled import CompiledPathEvaluator
from .evaluator import FACTORIAL, N_LOCAL, PathEvaluator, PathSpec
from . import ipopt_c
from .ipopt import IPOPT_OPTIONS, MUMPS_OPTIONS, _constraint_violation, _NoIterationLimitWarning, _read_ipopt_log
from .live import IpoptLogTail, LiveProgress
from .mesh import Mesh, SolveOutput, Trajectory, _normalize
from .program_arrays import ProgramArrays
from .start_state import StartRows, StartState


def _values(x: np.ndarray) -> tuple[np.ndarray, bool]:
    """A binding's input as floats, and whether Drake asked for the gradient (AutoDiffXd)."""
    ad = x.dtype == object
    return (ExtractValue(x)[:, 0] if ad else np.asarray(x, dtype=float)), ad


def _output(rows: np.ndarray, J: np.ndarray | None, mask: np.ndarray) -> np.ndarray:
    """A binding's kept rows: floats, or AutoDiffXd with gradient ``J`` when it is given."""
    return rows[mask] if J is None else InitializeAutoDiff(rows[mask, None], J[mask]).reshape(-1)


class TrajectoryProblem:
    """The NLP on one mesh; build once, solve from a guess."""

    def __init__(self, scenario: Scenario, laws: FrictionLaws, mesh: Mesh, *, v_eps: float,
                 scales: np.ndarray, spec: PathSpec | None = None,
                 row_mask: np.ndarray | None = None, initial_state: StartState | None = None,
                 force_margin: np.ndarray | None = None, clearance_margin: np.ndarray | None = None):
        """``row_mask`` (N, R) bool keeps only some path rows per interval (screening of rows
        that are far from active; ``None`` keeps all). ``initial_state``: start from that crane
        state instead of rest at the scenario's start (:mod:`.start_state`). ``force_margin``
        (N,) [N]: each interval's force limits tightened by this much more (a replan's headroom
        for the PI, growing from 0 at its start; ``None``: none). ``clearance_margin``
        (N, obstacles) [m]: the clearance each interval's rows require from each obstacle
        instead of ``planner.safety_margin`` plus the spec's ``clearance_extra`` (a replan
        from within the margin, rising to it; ``None``: the margin plus the extra)."""
        self.scenario = scenario
        self.mesh = mesh
        self.scales = np.asarray(scales, dtype=float)  # per derivative order 0..4
        self.evaluator = PathEvaluator(scenario, laws, v_eps, spec or PathSpec())  # numpy reference
        self.compiled = CompiledPathEvaluator(self.evaluator)
        R = self.evaluator.n_rows
        self.row_mask = np.ones((mesh.N, R), bool) if row_mask is None else np.asarray(row_mask, bool)
        assert self.row_mask.shape == (mesh.N, R)
        self.stats = {"path_calls": 0, "path_time": 0.0}
        # A state at rest is today's start (all 12 flat values fixed, the tension m_p g), at its
        # own position; any other state fixes its 10 values and leaves the tension free.
        self.start_position = np.asarray(scenario.start if initial_state is None else initial_state.position, float)
        self.initial_state = None if initial_state is None or initial_state.at_rest else initial_state
        self.start_rows: StartRows | None = None
        self.start_binding = None
        # Each interval's path-row bounds (N, R): the evaluator's, the force rows tightened by
        # ``force_margin``, the clearance rows' from ``clearance_margin``.
        self.row_lower = np.tile(self.evaluator.lower, (mesh.N, 1))
        self.row_upper = np.tile(self.evaluator.upper, (mesh.N, 1))
        if force_margin is not None:
            margin = np.asarray(force_margin, float).reshape(mesh.N, 1)
            output = self.evaluator.row_output
            self.row_upper[:, output < 3] -= margin
            self.row_lower[:, (output >= 3) & (output < 6)] += margin
        if clearance_margin is not None:
            self.row_lower[:, self.evaluator.clearance_rows] = (
                np.asarray(clearance_margin, float).reshape(mesh.N, -1)[:, self.evaluator.clearance_obstacle])
        self._build()

    # -- construction --------------------------------------------------------------------
    def _build(self) -> None:
        """The program, in this order (the order of its variables and rows): variables,
        dynamics, boundary conditions and bounds, cost, path rows, start-state rows."""
        self.prog = MathematicalProgram()
        self._variables()
        self._dynamics()
        self._boundary()
        self._cost()
        self._path_constraints()

    def _variables(self) -> None:
        N, prog = self.mesh.N, self.prog
        # Interleaved per interval: [y_k (12), w_k (3), c_k], then y_N.
        # Created in this order, so that the program's variable order is the interleaved one.
        self.vy, self.vw, self.vc = [], [], []
        for k in range(N):
            self.vy.append(prog.NewContinuousVariables(12, f"y{k}"))
            self.vw.append(prog.NewContinuousVariables(3, f"w{k}"))
            self.vc.append(prog.NewContinuousVariables(1, f"c{k}")[0])
        self.vy.append(prog.NewContinuousVariables(12, f"y{N}"))
        order = []
        for k in range(N):
            order += list(self.vy[k]) + list(self.vw[k]) + [self.vc[k]]
        order += list(self.vy[N])
        self.all_vars = np.array(order)
        assert all(a.EqualTo(b) for a, b in zip(self.all_vars, prog.decision_variables()))
        s = self.scales
        sy = np.tile(s[:4], 3)
        self.col_scale = np.concatenate([sy, np.full(3, s[4]), [1.0]])  # scale of each of the 12 flat entries (axis-major)
        self.sy, self.sw = sy, s[4]

    def _dynamics(self) -> None:
        N, h0, prog, sy = self.mesh.N, self.mesh.h0, self.prog, self.sy
        # Dynamics: y_{k+1} = Phi y_k + Gamma w_k, in scaled variables; c_k = c_{k+1}.
        Phi = np.zeros((4, 4))
        Gam = np.zeros(4)
        for i in range(4):
            for j in range(i, 4):
                Phi[i, j] = h0 ** (j - i) / FACTORIAL[j - i]
            Gam[i] = h0 ** (4 - i) / FACTORIAL[4 - i]
        # Variable index of y_k's entry e: 16 k + e (e < 12); w_k's axis a: 16 k + 12 + a;
        # c_k: 16 k + 15 (the interleaved order above). Row 12 k + 4 a + i: knot k, axis a,
        # order i; then row 12 N + k: c_k - c_{k+1}.
        rr, cc, vv = [], [], []
        for a in range(3):
            for i in range(4):
                row = 12 * np.arange(N) + 4 * a + i
                rr.append(row)
                cc.append(16 * np.arange(1, N + 1) + 4 * a + i)
                vv.append(np.full(N, sy[4 * a + i]))
                for j in range(i, 4):
                    rr.append(row)
                    cc.append(16 * np.arange(N) + 4 * a + j)
                    vv.append(np.full(N, -Phi[i, j] * sy[4 * a + j]))
                rr.append(row)
                cc.append(16 * np.arange(N) + 12 + a)
                vv.append(np.full(N, -Gam[i] * self.sw))
        rows = 12 * N + (N - 1)
        for sign, shift in ((1.0, 0), (-1.0, 1)):
            rr.append(12 * N + np.arange(N - 1))
            cc.append(16 * (np.arange(N - 1) + shift) + 15)
            vv.append(np.full(N - 1, sign))
        A = coo_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))),
                       shape=(rows, len(self.all_vars))).tocsr()
        A.sort_indices()
        prog.AddLinearEqualityConstraint(A, np.zeros(rows), self.all_vars)

    def _boundary(self) -> None:
        N, prog, sy = self.mesh.N, self.prog, self.sy
        # Boundary conditions: rest (or the given state) at the start, rest at the goal, zero
        # final snap.
        start = np.zeros(12)
        goal = np.zeros(12)
        start[[0, 4, 8]] = self.start_position
        goal[[0, 4, 8]] = self.scenario.goal
        if self.initial_state is None:
            prog.AddBoundingBoxConstraint(start / sy, start / sy, self.vy[0])
        else:
            p = self.start_position / sy[[0, 4, 8]]
            prog.AddBoundingBoxConstraint(p, p, self.vy[0][[0, 4, 8]])
        prog.AddBoundingBoxConstraint(goal / sy, goal / sy, self.vy[N])
        prog.AddBoundingBoxConstraint(np.zeros(3), np.zeros(3), self.vw[N - 1])
        # The payload bounds (limits.payload_x/y/z, optional) on the inner knots' positions.
        lower, upper = self.scenario.limits.payload_bounds()
        for a in np.flatnonzero(np.isfinite(lower) | np.isfinite(upper)):
            positions = np.array([self.vy[k][4 * a] for k in range(1, N)])
            prog.AddBoundingBoxConstraint(np.full(N - 1, lower[a] / sy[4 * a]), np.full(N - 1, upper[a] / sy[4 * a]),
                                          positions)
        prog.AddBoundingBoxConstraint(0.2, 5.0, np.array(self.vc))

    def _cost(self) -> None:
        N, h0, prog = self.mesh.N, self.mesh.h0, self.prog
        # Cost: c T0 (c_0 only) + per interval lambda h0 |w|^2 / c^7.
        lam = self.scenario.planner.snap_weight
        prog.AddLinearCost(np.array([self.mesh.T0]), 0.0, [self.vc[0]])
        if lam > 0:
            k_cost = lam * h0 * self.sw ** 2
            for k in range(N):
                w, c = self.vw[k], self.vc[k]
                prog.AddCost(k_cost * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * c ** -7)

    def _path_constraints(self) -> None:
        N, prog = self.mesh.N, self.prog
        # Path constraints: one binding per interval over its own 16 variables, so that the
        # AutoDiff conversions stay small (16 inputs; its rows with 16 derivatives each), each
        # evaluated by the compiled evaluator (tens of microseconds per interval). Measured
        # against the former leader/follower chunks of 40 intervals with the numpy evaluator:
        # see docs/PLANNING.md.
        self.path_bindings = []
        for k in range(N):
            own = list(self.vy[k]) + list(self.vw[k]) + [self.vc[k]]
            mask = self.row_mask[k]
            b = prog.AddConstraint(self._binding(mask), self.row_lower[k, mask], self.row_upper[k, mask],
                                   np.array(own))
            b.evaluator().set_description(f"path[{k}]")
            self.path_bindings.append(b)
        if self.initial_state is not None:
            self.start_rows = StartRows(self.initial_state, self.col_scale)
            own = list(self.vy[0]) + list(self.vw[0]) + [self.vc[0]]
            zero = np.zeros(self.start_rows.count)
            self.start_binding = prog.AddConstraint(self._start_binding(), zero, zero, np.array(own))
            self.start_binding.evaluator().set_description("start_state")

    def _compute(self, v: np.ndarray, m: int, jacobian: bool):
        """Rows (m, R) and Jacobians (m, R, 16) w.r.t. the scaled locals of m intervals."""
        return self.compiled.evaluate_locals(v.reshape(m, N_LOCAL), self.col_scale, self.mesh.h0, jacobian)

    def _binding(self, mask: np.ndarray):
        stats = self.stats

        def f(x):
            t0 = time.perf_counter()
            v, ad = _values(x)
            rows, J = self._compute(v, 1, ad)
            out = _output(rows[0], J[0] if ad else None, mask)
            stats["path_calls"] += 1
            stats["path_time"] += time.perf_counter() - t0
            return out

        return f

    def _start_binding(self):
        rows = self.start_rows

        def f(x):
            v, ad = _values(x)
            values = rows.values(v)
            return _output(values, rows.jacobian(v) if ad else None, np.ones(rows.count, bool))

        return f

    # -- guess and solution --------------------------------------------------------------
    def decision_values(self, traj: Trajectory) -> np.ndarray:
        """Scaled decision vector (in ``all_vars`` order) from a trajectory on this mesh.

        ``traj`` must have N + 1 knots; its own duration defines c.
        """
        Y, W, c = _normalize(traj, self.mesh)
        out = []
        for k in range(self.mesh.N):
            out += list(Y[k].reshape(12) / self.sy) + list(W[k] / self.sw) + [c]
        out += list(Y[-1].reshape(12) / self.sy)
        return np.array(out)

    def trajectory_from(self, values: np.ndarray) -> Trajectory:
        """Physical trajectory from a scaled decision vector."""
        N, h0 = self.mesh.N, self.mesh.h0
        cols = 16
        head = values[:N * cols].reshape(N, cols)
        Y = np.concatenate([head[:, :12], values[N * cols:][None, :]], axis=0) * self.sy
        W = head[:, 12:15] * self.sw
        c = float(np.mean(head[:, 15]))
        powers = c ** -np.arange(4.0)
        flat = (Y.reshape(N + 1, 3, 4) * powers).reshape(N + 1, 12)
        snap = W / c ** 4
        t = c * h0 * np.arange(N + 1)
        return Trajectory(t=t, flat=flat, snap=snap)

    def solve(self, guess: Trajectory, *, solver: str = "ipopt", options: dict | None = None,
              progress=None, label: str = "solve", multipliers: tuple | None = None,
              convex_hessian: bool = False, check_arrays: bool = True) -> SolveOutput:
        """Solve from ``guess`` (N + 1 knots). Returns the trajectory and solver status.

        ``solver``: ``"ipopt"`` (Drake's ``IpoptSolver``, SPRAL), ``"ipopt-mumps"`` (IPOPT's C
        interface with MUMPS, :mod:`.ipopt_c`; it also takes ``multipliers`` = (mult_g,
        mult_x_lower, mult_x_upper) as the dual start, in :mod:`.program_arrays`' row order, and
        returns its own in ``details["multipliers"]``; with ``convex_hessian`` its exact Hessian,
        if asked for, is made positive semi-definite per interval) or ``"snopt"``.
        ``progress`` (IPOPT only) receives a live line about once a second while the solve
        runs (:mod:`.live`), named by ``label``. ``check_arrays=False`` skips the MUMPS path's
        check of its arrays against Drake's evaluation of the bindings (a replan's time budget;
        the tests check them)."""
        x0 = self.decision_values(guess)
        own_log = None  # the IPOPT log file this call creates (and always removes)
        mumps = solver == "ipopt-mumps"
        # From the options on, the log file is removed however the call ends: a Ctrl-C can
        # arrive while a Drake binding converts an option, inside a constraint callback or
        # between the solve and the read of the log.
        try:
            opts = SolverOptions()
            if solver == "snopt":
                slv = SnoptSolver()
                sid = SnoptSolver.id()
                for k, v in {"Major iterations limit": int((options or {}).get("max_iter", 3000)),
                             "Iterations limit": 200000, "Major optimality tolerance": 1e-6,
                             "Major feasibility tolerance": 1e-7}.items():
                    opts.SetOption(sid, k, v)
            else:
                slv = IpoptSolver()
                sid = IpoptSolver.id()
                merged = dict(MUMPS_OPTIONS if mumps else IPOPT_OPTIONS)
                merged.update({k: v for k, v in (options or {}).items() if not (mumps and k.startswith("spral_"))})
                if "output_file" not in merged:
                    # Named before any file exists (IPOPT creates it), so that the finally below
                    # removes it however the call ends.
                    own_log = merged["output_file"] = os.path.join(
                        tempfile.gettempdir(), f"drake_crane_ipopt_{uuid.uuid4().hex}.log")
                merged.setdefault("file_print_level", 5)
                if not mumps:
                    for k, v in merged.items():
                        opts.SetOption(sid, k, v)
                    if progress is not None:
                        self.prog.AddVisualizationCallback(IpoptLogTail(merged["output_file"], progress, label),
                                                           [self.vc[0]])
            self.stats.update(path_calls=0, path_time=0.0)
            if mumps:
                return self._solve_mumps(x0, merged, progress, label, multipliers, convex_hessian, check_arrays)
            if not slv.available() or not slv.enabled():
                raise RuntimeError(f"solver {solver} is not available in this Drake build")
            t0 = time.perf_counter()
            drake_log, quiet = logging.getLogger("drake"), _NoIterationLimitWarning()
            drake_log.addFilter(quiet)
            try:
                result = slv.Solve(self.prog, x0, opts)
            finally:
                drake_log.removeFilter(quiet)
            wall = time.perf_counter() - t0
            values = result.GetSolution(self.all_vars)
            traj = self.trajectory_from(values)
            if solver == "snopt":
                info = int(result.get_solver_details().info)
                status = f"SNOPT info {info}"
                iterations = -1  # Drake's SNOPT wrapper reports no iteration count
                log_text = ""
            else:
                det = result.get_solver_details()
                status = str(det.ConvertStatusToString())
                iterations, log_text = _read_ipopt_log(merged["output_file"])
        finally:
            if own_log is not None and os.path.exists(own_log):
                os.unlink(own_log)
        return SolveOutput(trajectory=traj, converged=bool(result.is_success()), status=status,
                           iterations=iterations, solve_time=wall,
                           cost=float(result.get_optimal_cost()),
                           details={"path_calls": self.stats["path_calls"],
                                    "path_time": self.stats["path_time"],
                                    "n_vars": self.prog.num_vars(),
                                    "solution_result": str(result.get_solution_result()),
                                    "constraint_violation": _constraint_violation(log_text),
                                    "log": log_text})

    def _solve_mumps(self, x0: np.ndarray, options: dict, progress, label: str,
                     multipliers: tuple | None, convex_hessian: bool = False,
                     check_arrays: bool = True) -> SolveOutput:
        """One solve through IPOPT's C interface with MUMPS (:mod:`.ipopt_c`), on the arrays
        read from this program (:mod:`.program_arrays`, checked against the bindings at x0
        with ``check_arrays``); ``details["arrays_time"]`` is the CPU time of reading (and
        checking) them [s]."""
        c0 = time.process_time()
        arrays = ProgramArrays(self, convex_hessian=convex_hessian)
        if check_arrays:
            arrays.check(x0)
        arrays_time = time.process_time() - c0
        live = None if progress is None else LiveProgress(progress, label)
        t0 = time.perf_counter()
        sol = ipopt_c.solve(arrays.nlp, x0, options, multipliers=multipliers,
                            intermediate=None if live is None else live.report)
        wall = time.perf_counter() - t0
        iterations, log_text = _read_ipopt_log(options["output_file"])
        return SolveOutput(trajectory=self.trajectory_from(sol.x), converged=sol.success,
                           status=sol.message, iterations=sol.iterations if iterations < 0 else iterations,
                           solve_time=wall, cost=sol.objective,
                           details={"path_calls": 0, "path_time": 0.0, "n_vars": arrays.n,
                                    "solution_result": sol.solution_result,
                                    "constraint_violation": _constraint_violation(log_text),
                                    "log": log_text, "arrays_time": arrays_time,
                                    "multipliers": (sol.mult_g, sol.mult_x_lower, sol.mult_x_upper)})
