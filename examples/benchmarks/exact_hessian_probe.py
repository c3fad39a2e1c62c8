"""The exact-Hessian probe: the planner's ``MathematicalProgram`` solved through cyipopt (IPOPT with
MUMPS) with an exact-enough Hessian of the Lagrangian and primal + dual starting points,
next to Drake's ``IpoptSolver``. A measurement tool, not part of the package: it needs
``pip install cyipopt-wheels`` (not a dependency; see docs/BENCHMARKS.md, "Exact Hessians").

    python examples/benchmarks/exact_hessian_probe.py stage [--scenario S] [--hessian exact|lbfgs]
    python examples/benchmarks/exact_hessian_probe.py plan  [--scenario S] [--hessian exact|lbfgs]
    python examples/benchmarks/exact_hessian_probe.py check [--scenario S]
    python examples/benchmarks/exact_hessian_probe.py dual  [--scenario S]
    python examples/benchmarks/exact_hessian_probe.py transfer [--scenario S]

``stage``: the cold 80 ms stage (CM, RRT* guess, seed 0) through Drake and through the
adapter: iterations, CPU [s], T. ``plan``: the whole plan with every stage through the
adapter. ``check``: the adapter's Hessian of the Lagrangian (random multipliers) against
central differences of its gradient. ``dual``: the fine stage re-solved from its own
optimum, with and without the multipliers. ``transfer``: the fine stage from the 20 ms
stage's solution, with and without that stage's multipliers carried onto the fine mesh.

The adapter reads the program's bindings: bounding boxes -> variable bounds, linear
equalities -> sparse rows, linear costs -> a constant gradient; the snap cost and the path
bindings (one per interval over its 16 locals) are evaluated for all intervals at once by
the compiled evaluator. The Hessian is block-diagonal (16 x 16 per interval): the snap
cost's exactly, the path rows' by forward differences (step 1e-6 in the scaled locals) of
the compiled Jacobian transposed times the multipliers.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp

from drake_crane.friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from drake_crane.planning import planner
from drake_crane.planning.evaluator import N_LOCAL, PathEvaluator
from drake_crane.planning.initial_guess import make_initial_guess
from drake_crane.planning.ipopt import IPOPT_OPTIONS
from drake_crane.planning.live import LiveProgress
from drake_crane.planning.mesh import Mesh, SolveOutput, Trajectory, screen_rows
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.program_arrays import ProgramArrays, transfer_multipliers
from drake_crane.scenario import load_scenario

# Options of the Drake path that name SPRAL or the quasi-Newton method.
DRAKE_ONLY = ("spral_scaling", "spral_nemin", "hessian_approximation", "limited_memory_max_history",
              "limited_memory_max_skipping")


class Adapter(ProgramArrays):
    """cyipopt's problem object for a :class:`TrajectoryProblem`: the package's arrays of its
    program (:class:`~drake_crane.planning.program_arrays.ProgramArrays`) plus the
    block-diagonal Hessian."""

    def __init__(self, problem: TrajectoryProblem):
        super().__init__(problem)
        self.lb, self.ub = self.lower, self.upper
        self.cl, self.cu = self.nlp.g_lower, self.nlp.g_upper
        self.jrow, self.jcol = self.nlp.jac_rows, self.nlp.jac_cols
        self.il, self.jl = np.tril_indices(N_LOCAL)
        blocks = N_LOCAL * np.arange(self.N)[:, None]
        self.hrow, self.hcol = (blocks + self.il).ravel(), (blocks + self.jl).ravel()
        self.iterations, self.hessian_time = 0, 0.0
        self.say: LiveProgress | None = None  # live lines from IPOPT's intermediate callback

    def jacobianstructure(self):
        return self.jrow, self.jcol

    def hessianstructure(self):
        return self.hrow, self.hcol

    def hessian(self, x, lagrange, obj_factor):
        t0 = time.process_time()
        p, N = self.problem, self.N
        V = self._locals(x)
        lam = np.zeros((N, p.row_mask.shape[1]))
        lam[self.kk, self.rr] = lagrange[self.m_eq:]
        H = self.snap_hessian(V, obj_factor)
        _, J0 = p.compiled.evaluate_locals(V, p.col_scale, p.mesh.h0, True)
        g0 = np.einsum("kr,krm->km", lam, J0)
        step = 1e-6
        Hp = np.zeros_like(H)
        for m in range(N_LOCAL):
            Vm = V.copy()
            Vm[:, m] += step
            _, Jm = p.compiled.evaluate_locals(Vm, p.col_scale, p.mesh.h0, True)
            Hp[:, :, m] = (np.einsum("kr,krm->km", lam, Jm) - g0) / step
        H += 0.5 * (Hp + np.transpose(Hp, (0, 2, 1)))
        self.hessian_time += time.process_time() - t0
        return H[:, self.il, self.jl].ravel()

    def intermediate(self, alg_mod, iter_count, obj_value, inf_pr, *rest):
        self.iterations = iter_count
        if self.say is not None:
            self.say.report(iter_count, obj_value, inf_pr)
        return True

    def gradient_of_lagrangian(self, x, lagrange):
        """Objective gradient + J^T lambda (for the Hessian check)."""
        self._memo = None
        J = sp.coo_matrix((self.jacobian(x), (self.jrow, self.jcol)), shape=(len(self.cl), self.n))
        return self.gradient(x) + J.T @ lagrange


def ipopt_problem(adapter: Adapter, options: dict, hessian: str):
    import cyipopt

    nlp = cyipopt.Problem(n=adapter.n, m=len(adapter.cl), problem_obj=adapter, lb=adapter.lb,
                          ub=adapter.ub, cl=adapter.cl, cu=adapter.cu)
    merged = {k: v for k, v in {**IPOPT_OPTIONS, **options}.items() if k not in DRAKE_ONLY}
    merged["linear_solver"] = "mumps"
    if hessian == "lbfgs":
        merged.update({k: options.get(k, IPOPT_OPTIONS[k]) for k in DRAKE_ONLY[2:]})
    for k, v in merged.items():
        try:
            nlp.add_option(k, v)
        except TypeError:  # IPOPT's number options given as Python ints
            nlp.add_option(k, float(v))
    return nlp


STAGES: list = []  # (problem, start, adapter, x, info) of every stage adapter_solve ran


def adapter_solve(hessian: str):
    """A drop-in for ``TrajectoryProblem.solve`` that solves through the adapter."""

    def solve(self, guess, *, solver="ipopt", options=None, progress=None, label="solve"):
        adapter = Adapter(self)
        adapter.say = None if progress is None else LiveProgress(progress, label)
        nlp = ipopt_problem(adapter, options or {}, hessian)
        t0 = time.perf_counter()
        x, info = nlp.solve(self.decision_values(guess))
        STAGES.append((self, guess, adapter, x, info))
        msg = info["status_msg"]
        return SolveOutput(trajectory=self.trajectory_from(x), converged=info["status"] in (0, 1),
                           status=msg.decode() if isinstance(msg, bytes) else str(msg),
                           iterations=adapter.iterations, solve_time=time.perf_counter() - t0,
                           cost=float(info["obj_val"]),
                           details={"hessian_time": adapter.hessian_time, "constraint_violation": None,
                                    "solution_result": None, "log": ""})

    return solve


def cold_stage(name: str):
    scenario = load_scenario(name)
    laws = friction_laws(scenario, FrictionModel.CM)
    guess = make_initial_guess(scenario, laws, 0, v_eps=DEFAULT_V_EPS, progress=None)
    h = 8 * scenario.planner.dt  # the planner's first (cold) level, on its mesh_ratio 0.5
    N = max(8, int(round(0.5 * guess.T / h)))
    problem = TrajectoryProblem(scenario, laws, Mesh(N, N * h), v_eps=DEFAULT_V_EPS, scales=planner.DEFAULT_SCALES)
    return problem, planner.guess_on_mesh(guess, N)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("stage", "plan", "check", "dual", "transfer"))
    ap.add_argument("--scenario", default="hoist_over")
    ap.add_argument("--hessian", choices=("exact", "lbfgs"), default="exact")
    args = ap.parse_args()
    if args.mode == "stage":
        problem, start = cold_stage(args.scenario)
        problem.solve(start, options={"max_iter": 1})  # compiled code loaded, imports done
        for side in ("drake", "adapter"):
            problem, start = cold_stage(args.scenario)
            c0 = time.process_time()
            if side == "drake":
                out = problem.solve(start, options={"max_iter": planner.StageTuning().cold_max_iter})
            else:
                out = adapter_solve(args.hessian)(problem, start, options={"max_iter": planner.StageTuning().cold_max_iter})
            print(f"{side}: {out.iterations} iterations, {time.process_time() - c0:.2f} s CPU, "
                  f"T = {out.trajectory.T:.6f} s, {out.status}; Hessian {out.details.get('hessian_time', 0):.2f} s")
    elif args.mode == "plan":
        TrajectoryProblem.solve = adapter_solve(args.hessian)
        c0 = time.process_time()
        r = planner.plan_trajectory(load_scenario(args.scenario), "CM", seed=0, progress=print)
        print(f"plan: {r.iterations} iterations, {time.process_time() - c0:.2f} s CPU, T = {r.T:.6f} s, "
              f"success {r.success}")
    elif args.mode == "transfer":
        TrajectoryProblem.solve = adapter_solve("lbfgs")
        planner.plan_trajectory(load_scenario(args.scenario), "CM", seed=0, progress=None, max_remesh=0)
        (p3, _, a3, x3, i3), (pf, start, af, _, _) = STAGES[2], STAGES[3]
        for with_duals in (False, True):
            adapter = Adapter(pf)
            options = dict(planner.WARM_START_OPTIONS)
            if with_duals:
                options.update({"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                                "warm_start_mult_bound_push": 1e-6, "warm_start_slack_bound_push": 1e-6})
            nlp = ipopt_problem(adapter, options, "lbfgs")
            c0 = time.process_time()
            if with_duals:
                lam, zl, zu = transfer_multipliers(a3.problem.row_mask, (i3["mult_g"], i3["mult_x_L"], i3["mult_x_U"]),
                                                   adapter.problem.row_mask)
                x, info = nlp.solve(pf.decision_values(start), lagrange=lam, zl=zl, zu=zu)
            else:
                x, info = nlp.solve(pf.decision_values(start))
            print(f"fine stage from the 20 ms stage, {'x + multipliers' if with_duals else 'x only'}: "
                  f"{adapter.iterations} iterations, {time.process_time() - c0:.2f} s CPU, "
                  f"T = {pf.trajectory_from(x).T:.6f} s, status {info['status']}", flush=True)
    elif args.mode == "check":
        problem, start = cold_stage(args.scenario)
        adapter = Adapter(problem)
        x = problem.decision_values(start)
        rng = np.random.default_rng(1)
        lam = np.concatenate([rng.normal(size=adapter.m_eq), rng.uniform(0, 1, len(adapter.kk))])
        H = sp.coo_matrix((adapter.hessian(x, lam, 1.0), (adapter.hrow, adapter.hcol)), shape=(adapter.n,) * 2).toarray()
        H += np.tril(H, -1).T
        for eps in (1e-4, 1e-5):
            errs = []
            for _ in range(5):
                v = rng.normal(size=adapter.n)
                fd = (adapter.gradient_of_lagrangian(x + eps * v, lam)
                      - adapter.gradient_of_lagrangian(x - eps * v, lam)) / (2 * eps)
                errs.append(np.linalg.norm(H @ v - fd) / np.linalg.norm(fd))
            print(f"step {eps:g}: |H v - FD| / |FD| = " + ", ".join(f"{e:.1e}" for e in errs))
    else:
        scenario = load_scenario(args.scenario)
        laws = friction_laws(scenario, FrictionModel.CM)
        r = planner.plan_trajectory(scenario, "CM", seed=0, progress=None)
        traj = Trajectory(t=r.plan.t, flat=r.plan.flat, snap=r.plan.snap)
        N = len(traj.snap)
        mesh = Mesh(N, N * scenario.planner.dt)
        mask = screen_rows(PathEvaluator(scenario, laws, DEFAULT_V_EPS), traj, mesh)
        problem = TrajectoryProblem(scenario, laws, mesh, v_eps=DEFAULT_V_EPS, scales=planner.DEFAULT_SCALES,
                                    row_mask=mask)
        adapter = Adapter(problem)
        nlp = ipopt_problem(adapter, planner.WARM_START_OPTIONS, "lbfgs")
        c0 = time.process_time()
        x, info = nlp.solve(problem.decision_values(traj))
        print(f"own optimum, x only: {adapter.iterations} iterations, {time.process_time() - c0:.2f} s CPU")
        for mu in (1e-5, 1e-7, 1e-9):
            warm = {**planner.WARM_START_OPTIONS, "warm_start_init_point": "yes", "mu_init": mu,
                    **{f"warm_start_{k}": 1e-9 for k in ("bound_push", "bound_frac", "slack_bound_push",
                                                         "slack_bound_frac", "mult_bound_push")}}
            nlp = ipopt_problem(adapter, warm, "lbfgs")
            c0 = time.process_time()
            x2, _ = nlp.solve(x, lagrange=info["mult_g"], zl=info["mult_x_L"], zu=info["mult_x_U"])
            print(f"own optimum, x + multipliers, mu_init {mu:g}: {adapter.iterations} iterations, "
                  f"{time.process_time() - c0:.2f} s CPU, T = {problem.trajectory_from(x2).T:.6f} s")


if __name__ == "__main__":
    main()
