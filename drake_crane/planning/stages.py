"""The solves of one plan, stage by stage: :class:`StageRunner`.

All stages solve the same NLP of :mod:`.problem`, on meshes of decreasing spacing (the order
and the reasons are in :mod:`.planner`'s docstring and docs/PLANNING.md):

* :meth:`StageRunner.cold_stage`: the first coarse solve from the guess, with its retries;
* :meth:`StageRunner.coarse_stages`: it and the warm coarse levels, each from the previous
  solution resampled exactly;
* :meth:`StageRunner.fine_stage`: the fine solve on knots dt apart, re-meshed while its
  spacing is off (a long plan's keeps every path row);
* :meth:`StageRunner.rescreened`: after a failed dense re-check of a screened fine solve,
  the re-screened solve and, if needed, the solve with every path row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import files
from ..friction import FrictionModel
from ..scenario import Scenario
from .evaluator import PathEvaluator, PathSpec
from .initial_guess import Guess
from .mesh import Mesh, SolveOutput, Trajectory, knot_spacing, screen_rows, start_scales
from .options import PlannerOptions
from .problem import TrajectoryProblem
from .program_arrays import transfer_multipliers
from .recheck import RecheckReport, recheck
from .start_state import StartState

# IPOPT options for a solve that starts from a (resampled) solution: a small initial barrier
# parameter and small pushes keep the start near its active constraints; bound multipliers
# from mu / slack, as the start is near-complementary at that mu; one L-BFGS pair, as the
# warm stages converge as fast with one and each pair costs two back-solves per iteration.
WARM_START_OPTIONS: dict[str, object] = {
    "mu_init": 1e-5,
    "bound_push": 1e-6,
    "bound_frac": 1e-6,
    "slack_bound_push": 1e-6,
    "slack_bound_frac": 1e-6,
    "bound_mult_init_method": "mu-based",
    "limited_memory_max_history": 1,
}

# The fine stages of a nominal plan when dual-started (StageTuning.exact_hessian): Newton's
# method on the exact Hessian with the adaptive barrier update (docs/PLANNING.md,
# "Solving").
EXACT_HESSIAN_OPTIONS: dict[str, object] = {"hessian_approximation": "exact", "mu_strategy": "adaptive"}
# Band and range plans: each interval's block of the exact Hessian cut to its positive
# semi-definite part (program_arrays.psd_part), with LOQO's barrier rule: their Lagrangian is
# far from convex where the band's or the second mass's force rows are active (docs/PLANNING.md,
# "Solving": why convexified on band and range plans).
CONVEX_HESSIAN_OPTIONS: dict[str, object] = {**EXACT_HESSIAN_OPTIONS, "mu_oracle": "loqo"}
# A warm stage from the previous stage's multipliers (StageTuning.dual_start, MUMPS path):
# IPOPT takes the given duals and pushes the start only 1e-6 into the interior.
DUAL_START_OPTIONS: dict[str, object] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_bound_frac": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_slack_bound_frac": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}

# The warm coarse stages only start the next stage: "acceptable" already at complementarity
# 1e-3 and a relative objective change of 1e-4 over 2 iterations, without the polishing at
# the last barrier parameter (a looser tolerance stopped them before they were feasible).
COARSE_OPTIONS: dict[str, object] = {
    "acceptable_compl_inf_tol": 1e-3,
    "acceptable_obj_change_tol": 1e-4,
    "acceptable_iter": 2,
}


def usable_start(out: SolveOutput) -> bool:
    """A stage stopped by its iteration limit at a feasible iterate (constraint violation at
    most 1e-6): good enough to start the next stage from (the final re-check still judges
    the plan)."""
    violation = out.details.get("constraint_violation")
    return (out.details.get("solution_result") == "SolutionResult.kIterationLimit"
            and violation is not None and violation <= 1e-6)


def _on_mesh(derivatives, T: float, N: int) -> Trajectory:
    """Knots on N equal intervals of [0, T] from ``derivatives(t) -> (..., 3, 5)``; the snap of
    each interval is its midpoint value, and the last one is zero."""
    t = np.linspace(0.0, T, N + 1)
    d = derivatives(t)
    snap = derivatives(0.5 * (t[1:] + t[:-1]))[..., 4]
    snap[-1] = 0.0
    return Trajectory(t=t, flat=d[..., :4].reshape(N + 1, 12), snap=snap)


def guess_on_mesh(guess: Guess, N: int) -> Trajectory:
    """The guess sampled at N + 1 equally spaced knots over its own duration."""
    return _on_mesh(guess.derivatives, guess.T, N)


def resample(traj: Trajectory, N: int) -> Trajectory:
    """A trajectory moved onto N equal intervals: exact quartic values at the new knots."""
    plan = files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=np.zeros((len(traj.t), 10)),
                   forces=np.zeros((len(traj.t), 3)), model="CM", scenario="", solve_time=0.0,
                   success=False)
    return _on_mesh(plan.derivatives_at, traj.T, N)


@dataclass
class FineSolve:
    """The last fine solve of :meth:`StageRunner.fine_stage`: its output and what it was run on."""

    out: SolveOutput
    N: int
    h: float  # knot spacing [s]
    start: Trajectory
    opts: dict
    label: str
    after: SolveOutput | None  # the solve whose multipliers started it


class StageRunner:
    """Runs the stages of one plan and records each solve (``solves``: one summary dict each,
    ``logs``: the solver's output of each)."""

    def __init__(self, scenario: Scenario, model: FrictionModel, laws, spec: PathSpec,
                 options: PlannerOptions, solver: str, progress=None, rows_scenario: Scenario | None = None):
        """``rows_scenario``: the scenario whose obstacles the clearance rows cover (default
        ``scenario``; the dense re-check always covers all of ``scenario``'s)."""
        self.scenario, self.model, self.laws, self.spec = scenario, model, laws, spec
        self.options, self.tuning, self.solver = options, options.tuning, solver
        self.progress = progress or None
        self.say = progress or (lambda *_: None)
        self.rows_scenario = rows_scenario or scenario
        self.evaluator = PathEvaluator(self.rows_scenario, laws, options.v_eps, spec)
        # A plan from a crane state (None: from rest at the scenario's start).
        self.start = (None if options.initial_state is None
                      else StartState.from_state(options.initial_state, scenario.crane.gravity))
        self.scales = np.asarray(options.scales, float)
        self.dt = scenario.planner.dt
        self.mesh_ratio, self.levels = options.stages
        # IPOPT options of a solve from a previous solution, long plans included.
        self.warm_options = {**WARM_START_OPTIONS, **options.ipopt_options}
        self.solves: list[dict] = []
        self.logs: list[str] = []

    @property
    def ranged(self) -> bool:
        """A payload-mass range plan."""
        return self.spec.payload_mass is not None

    def spacing(self, T: float) -> float:
        """The knot spacing of a plan of duration T [s]: dt, or T / max_intervals if longer."""
        return knot_spacing(self.dt, T, self.options.max_intervals)

    def solve(self, N: int, h: float, start: Trajectory, opts: dict | None, label: str, *,
              screened: bool = False, after: SolveOutput | None = None, fine: bool = False,
              scaled_start: bool = False, keep: np.ndarray | None = None) -> SolveOutput:
        """One solve on N intervals h apart from ``start``. ``after``: the solve whose solution
        ``start`` resamples (its multipliers start the duals on the MUMPS path). ``fine``: a fine
        stage (the exact Hessian when dual-started). ``scaled_start``: variables scaled by
        ``start``. ``keep``: rows kept besides the screened ones (same mesh)."""
        tuning = self.tuning
        mesh = Mesh(N, N * h)
        mask = screen_rows(self.evaluator, start, mesh, **tuning.screening) if screened else None
        if mask is not None and keep is not None:
            mask |= keep
        own = (start_scales(start, mesh, self.scales, np.asarray(tuning.range_cold_targets, float))
               if scaled_start else self.scales)
        problem = TrajectoryProblem(self.rows_scenario, self.laws, mesh, v_eps=self.options.v_eps, scales=own,
                                    spec=self.spec, row_mask=mask, initial_state=self.start)
        multipliers, hessian, convex = None, {}, False
        if tuning.dual_start and after is not None and "multipliers" in after.details:
            multipliers = transfer_multipliers(after.details["row_mask"], after.details["multipliers"],
                                               problem.row_mask)
            if fine and tuning.exact_hessian:
                convex = bool(self.spec.friction_uncertainty) or self.ranged
                hessian = CONVEX_HESSIAN_OPTIONS if convex else EXACT_HESSIAN_OPTIONS
            opts = {**(opts or {}), **DUAL_START_OPTIONS, **hessian}
        res = problem.solve(start, solver=self.solver, options=opts, progress=self.progress, label=label,
                            multipliers=multipliers, convex_hessian=convex)
        res.details["screened"] = screened
        res.details["row_mask"] = problem.row_mask
        if mask is not None:
            label += f" ({mask.mean():.0%} of path rows)"
        self._record(res, N, label, opts, convex, own)
        return res

    def _record(self, res: SolveOutput, N: int, label: str, opts: dict | None, convex: bool, scales) -> None:
        """One solve's summary into ``solves``, its log into ``logs``, a line to ``progress``."""
        self.logs.append(res.details.get("log", ""))
        T = res.trajectory.T
        hessian = "exact, convexified" if convex else (opts or {}).get("hessian_approximation", "limited-memory")
        self.solves.append({"stage": label, "N": N, "T": T, "iterations": res.iterations, "hessian": hessian,
                            "solve_time": res.solve_time, "status": res.status, "converged": res.converged,
                            "path_time": res.details.get("path_time"), "scales": [float(v) for v in scales]})
        self.say(f"{label}: N = {N}, T = {T:.4f} s (spacing {T / N * 1000:.2f} ms), "
                 f"{res.iterations} iterations, {res.solve_time:.2f} s, {res.status}")

    def cold_spacing(self, factor: int, duration: float) -> float:
        """A cold stage's knot spacing over ``duration`` [s]: ``factor`` x dt, or ``duration /
        max_intervals`` if longer (no stage has more than max_intervals intervals, whatever dt)."""
        return knot_spacing(factor * self.dt, duration, self.options.max_intervals)

    def cold_stage(self, guess: Guess, factor: int, label: str) -> SolveOutput:
        """The first coarse solve, from the guess, at ``factor`` x dt over mesh_ratio x its
        duration; a range plan's first scaled by the guess; retried once if it fails."""
        hc = self.cold_spacing(factor, self.mesh_ratio * guess.T)
        Nc = max(8, int(round(self.mesh_ratio * guess.T / hc)))
        start = guess_on_mesh(guess, Nc)
        opts = {"max_iter": self.tuning.cold_max_iter, **self.options.ipopt_options}
        if self.ranged:
            # Scaled by the guess and stopped at the first acceptable point, within
            # range_cold_max_iter; if that fails, the cold stage as a nominal plan's.
            scaled = {**COARSE_OPTIONS, "max_iter": self.tuning.range_cold_max_iter, **self.options.ipopt_options}
            coarse = self.solve(Nc, hc, start, scaled, label, scaled_start=True)
            if not coarse.converged:
                self.say(f"{label}: {coarse.status} scaled by the guess; again with the default scales")
                coarse = self.solve(Nc, hc, start, opts, label)
        else:
            coarse = self.solve(Nc, hc, start, opts, label)
        if coarse.converged or usable_start(coarse):
            return coarse
        again = self._cold_retry(guess, factor, Nc)
        if again is None:
            return coarse
        n, h_again, where = again
        self.say(f"{label}: {coarse.status}; again with N = {n} ({where})")
        return self.solve(n, h_again, guess_on_mesh(guess, n), opts, label)

    def _cold_retry(self, guess: Guess, factor: int, Nc: int) -> tuple[int, float, str] | None:
        """(N, spacing, why) of the retry of a failed cold stage on ``Nc`` intervals, or None."""
        hc = self.cold_spacing(factor, self.mesh_ratio * guess.T)
        retry = min(self.options.max_intervals, max(8, int(round(guess.T / hc))))
        if retry > Nc:
            # The cold mesh assumed that T halves; when it does not (strong actuators: the guess
            # is already near the optimum), its spacing is up to 2x hc and the stage can fail.
            return retry, hc, f"spacing {hc * 1000:.0f} ms on the guess"
        ratio, first = self.tuning.nominal_mesh_ratio, self.tuning.nominal_levels[0]
        if self.ranged and (self.mesh_ratio, factor) != (ratio, first):
            # A range plan's cold stage over the guess's own duration failed: once more as a
            # nominal plan's.
            hn = self.cold_spacing(first, ratio * guess.T)
            return (max(8, int(round(ratio * guess.T / hn))), hn,
                    f"spacing {hn * 1000:.0f} ms over {ratio:g} x the guess's duration")
        return None

    def coarse_stages(self, guess: Guess) -> SolveOutput | None:
        """The cold stage and the warm coarse levels; the last usable solve (None if the cold
        stage gave no start)."""
        previous: SolveOutput | None = None
        for level, factor in enumerate(self.levels):
            hc = factor * self.dt
            label = f"coarse solve {level + 1} (h = {hc * 1000:.0f} ms)"
            if previous is None:
                coarse = self.cold_stage(guess, factor, label)
            else:
                if hc < self.tuning.level_over_fine * self.spacing(previous.trajectory.T):
                    continue  # a long plan: this level is hardly coarser than its own knots
                # Warm: only feeds the next stage, so it may stop earlier, on the near-active rows.
                Nc = max(8, int(round(previous.trajectory.T / hc)))
                opts = {**COARSE_OPTIONS, **self.warm_options, **self.options.coarse_options}
                coarse = self.solve(Nc, hc, resample(previous.trajectory, Nc), opts, label,
                                    screened=self.options.coarse_screen, after=previous)
            if not coarse.converged:
                if not (previous is None and usable_start(coarse)):
                    break
                self.say(f"coarse solve {level + 1} stopped at its iteration limit at a feasible point; "
                         "the next stages start from there")
            previous = coarse
        return previous

    def fine_stage(self, guess: Guess, previous: SolveOutput | None) -> FineSolve:
        """The fine solve on knots dt apart (T / max_intervals for a long plan) from the last
        coarse solution (from the guess if there is none), re-meshed while the optimum's
        spacing is more than remesh_tolerance from it."""
        options = self.options
        if previous is not None:
            T0 = previous.trajectory.T
            h = self.spacing(T0)
            N = max(4, int(round(T0 / h)))
            current, opts = resample(previous.trajectory, N), self.warm_options
            if h > self.dt:
                self.say(f"long plan (T ~ {T0:.1f} s > {options.max_intervals} x dt): "
                         f"knots {h * 1000:.1f} ms apart")
        else:
            h = self.spacing(self.mesh_ratio * guess.T)
            N = max(4, int(round(self.mesh_ratio * guess.T / h)))
            current, opts = guess_on_mesh(guess, N), options.ipopt_options
        warm, after = previous is not None, previous
        for attempt in range(options.max_remesh + 1):
            label = f"solve {attempt + 1}"
            # A long plan's fine solve keeps every path row: its knots (T / max_intervals apart)
            # are hardly finer than the last coarse level's, so its start is no closer to the
            # optimum than that level's, and a screened solve can slide far as T changes: a wall
            # crossing moves into intervals whose clearance rows were dropped (docs/PLANNING.md,
            # "Long plans").
            screened = options.screen and warm and h <= self.dt
            out = self.solve(N, h, current, opts, label, screened=screened, after=after, fine=True)
            fine = FineSolve(out=out, N=N, h=h, start=current, opts=opts, label=label, after=after)
            T = out.trajectory.T
            actual, h = T / N, self.spacing(T)
            if not out.converged or abs(actual - h) <= options.remesh_tolerance * h or attempt == options.max_remesh:
                break
            N = max(4, int(round(T / h)))
            current, after, opts, warm = resample(out.trajectory, N), out, self.warm_options, True
            self.say(f"re-mesh: knot spacing {actual * 1000:.2f} ms is more than "
                     f"{options.remesh_tolerance:.0%} from {h * 1000:.1f} ms; N -> {N}")
        return fine

    def check(self, candidate: Trajectory) -> RecheckReport:
        """The dense re-check of a solution."""
        spec = self.spec
        return recheck(self.scenario, self.model.value, candidate.t, candidate.flat, candidate.snap,
                       q_min_fraction=spec.q_min_fraction, friction_uncertainty=spec.friction_uncertainty,
                       payload_mass=spec.payload_mass, max_intervals=self.options.max_intervals,
                       initial_state=self.options.initial_state)

    def rescreened(self, fine: FineSolve, report: RecheckReport) -> tuple[SolveOutput, RecheckReport]:
        """After a screened fine solve failed the dense re-check (a dropped row is violated):
        the solve again from the same start keeping also the rows near its solution, and if
        that fails too, from the last converged solution with every path row."""
        out = fine.out
        keep = screen_rows(self.evaluator, out.trajectory, Mesh(fine.N, fine.N * fine.h), **self.tuning.screening)
        self.say(f"re-check failed on the screened problem ({', '.join(c.name for c in report.failures)}); "
                 f"{fine.label} again with the rows near its solution too")
        last = out
        out = self.solve(fine.N, fine.h, fine.start, fine.opts, f"{fine.label}, re-screened", screened=True,
                         after=fine.after, fine=True, keep=keep)
        report = self.check(out.trajectory)
        if out.converged and report.passed:
            return out, report
        last = out if out.converged else last
        self.say("re-check failed again; solving again with every path row")
        out = self.solve(len(last.trajectory.snap), self.spacing(last.trajectory.T), last.trajectory,
                         self.warm_options, "full solve", after=last, fine=True)
        return out, self.check(out.trajectory)
