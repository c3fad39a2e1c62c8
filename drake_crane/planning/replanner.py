"""Replanning the rest of a move from a measured crane state, within a time budget.

:class:`Replanner` holds the plan being tracked. ``replan(state, t)`` plans the rest of the
move from the crane ``state`` measured at time ``t`` to rest at the goal: one solve of the NLP
(:mod:`.problem`) with the start rows of :mod:`.start_state`, on a mesh fitted to the
remaining duration (``ReplanOptions.spacing``), started from the current plan's remaining
part (resampled, its start blended into the measured state) with the warm-start IPOPT
options of the planner's fine stages, and with the duals of the previous replan where there
is one. The result is dense re-checked (against the measured state at its start). A replan
that fails, runs out of its budget (IPOPT's ``max_cpu_time`` and ``max_iter``) or fails the
re-check keeps the current plan, never a half-solved one, and is counted.

Time: a new plan's time axis starts at 0 at the replan instant ``t``; the replanner keeps
track of where its current plan starts (``Replanner.plan_start``), so ``t`` is always the
caller's clock (the simulation's time, the time of the measurement).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field

import numpy as np

from .. import files
from ..flatness import flat_map
from ..friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from ..scenario import Scenario
from .evaluator import PathEvaluator, PathSpec
from .ipopt import MUMPS_OPTIONS
from .planner import (DUAL_START_OPTIONS, EXACT_HESSIAN_OPTIONS, WARM_START_OPTIONS, knot_forces,
                      path_spec)
from .mesh import Mesh, SolveOutput, Trajectory, screen_rows
from .precheck import start_state_violations
from .problem import TrajectoryProblem
from .recheck import RecheckReport, recheck
from .start_state import StartState
from .replan_guess import blended_start, shift_multipliers

# Scales of the decision variables by derivative order (as the planner's, measured on optima).
SCALES = np.array([0.3, 0.3, 1.0, 2.0, 30.0])


@dataclass
class ReplanOptions:
    """How a replan is solved and what it may cost.

    Attributes:
        spacing: knot spacing of a replan's mesh [s] (the remaining duration over
            round(remaining / spacing) intervals, at least ``min_intervals``).
        min_intervals: fewest knot intervals of a replan.
        min_duration: shortest reference duration of a replan [s] (near or after the plan's
            end the rest of the move is stretched to it: a disturbed crane may need longer).
        end_tolerance: within ``min_duration`` of the plan's end, a state that differs from
            the plan's by at most this much (each of the 10 values, SI) keeps the plan.
        blend: duration [s] over which the guess's start is blended from the measured state
            into the current plan (at most half the remaining duration).
        max_iter: IPOPT's iteration limit per replan.
        max_cpu_time: IPOPT's CPU-time limit per replan [s].
        budget: the whole replan's CPU-time budget [s] (setup, solve and re-check); a replan
            over it keeps the current plan and counts as a miss.
        exact_hessian: IPOPT's Newton method on the exact Hessian (else L-BFGS).
        screen: keep only the path rows near active along the guess (as the fine stages).
        dual_start: start the duals from the previous replan's (shifted in time).
    """

    spacing: float = 0.04
    min_intervals: int = 8
    min_duration: float = 0.25
    end_tolerance: float = 1e-3
    blend: float = 0.4
    max_iter: int = 40
    max_cpu_time: float = 0.2
    budget: float = 0.25
    exact_hessian: bool = True
    screen: bool = True
    dual_start: bool = True
    ipopt_options: dict = field(default_factory=dict)


@dataclass
class ReplanResult:
    """What one replan did.

    Attributes:
        plan: the plan to track from now on: the new plan (time 0 = the replan instant) if
            ``replanned``, else the current plan (unchanged, its own time axis).
        replanned: whether a new, verified plan replaced the current one.
        reason: ``"replanned"`` or why the current plan was kept.
        cpu_time: CPU time of the whole replan [s] (this process).
        times: CPU time per part [s]: ``setup`` (pre-check, guess, mesh, the
            MathematicalProgram), ``arrays`` (IPOPT's arrays read from the program), ``solve``
            (IPOPT with its callbacks), ``recheck`` (the dense re-check).
        iterations: IPOPT iterations (0 if not solved).
        t: the replan instant [s] (caller's clock).
    """

    plan: files.Plan
    replanned: bool
    reason: str
    cpu_time: float
    times: dict
    iterations: int
    t: float


class Replanner:
    """Replans the rest of a move from measured crane states (see the module docstring).

    Args:
        scenario: the scenario the plan was made for.
        plan: the plan being tracked; its time 0 is ``plan_start`` on the caller's clock.
        options: :class:`ReplanOptions` (default: its defaults).
        plan_start: the caller's time [s] at the plan's t = 0.
        spec: the path rows' :class:`~.evaluator.PathSpec` (default: the one the plan's extras
            record: friction band, payload-mass range, force headroom).

    The replanner is also the plain callable ``replanner(state, t) -> Plan | None`` (a new
    plan, time 0 at ``t``, or None when the current plan is kept).
    """

    def __init__(self, scenario: Scenario, plan: files.Plan, options: ReplanOptions | None = None, *,
                 plan_start: float = 0.0, spec: PathSpec | None = None):
        self.scenario = scenario
        self.options = options or ReplanOptions()
        self.plan = plan
        self.plan_start = float(plan_start)
        self.model = FrictionModel.parse(plan.model)
        self.laws = friction_laws(scenario, self.model)
        self.v_eps = float(plan.extras.get("v_eps", DEFAULT_V_EPS))
        self.spec = spec or plan_spec(plan, scenario)
        self.evaluator = PathEvaluator(scenario, self.laws, self.v_eps, self.spec)  # for the screening
        self.results: list[ReplanResult] = []
        self._last: tuple | None = None  # (multipliers, row mask, mesh, start time) of the last replan

    # -- counters ------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Replans asked for."""
        return len(self.results)

    @property
    def kept(self) -> int:
        """Replans that kept the current plan (failed, missed the budget or the re-check)."""
        return sum(not r.replanned for r in self.results)

    @property
    def misses(self) -> int:
        """Replans over their CPU budget."""
        return sum(r.reason.startswith("over budget") for r in self.results)

    def __call__(self, state: np.ndarray, t: float) -> files.Plan | None:
        """``replan(state, t).plan`` if it replanned, else None."""
        result = self.replan(state, t)
        return result.plan if result.replanned else None

    # -- one replan ----------------------------------------------------------------------
    def replan(self, state: np.ndarray, t: float) -> ReplanResult:
        """Plan the rest of the move from ``state`` measured at time ``t``.

        Args:
            state: crane state (10,) ``[x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta,
                beta']`` [m, m/s, rad, rad/s] (docs/FORMAT.md).
            t: the measurement's time [s] on the caller's clock (the current plan started at
                ``plan_start``).

        Returns:
            A :class:`ReplanResult`. On success the replanner's current plan becomes the new
            plan, whose time axis starts at 0 at ``t`` (``plan_start`` becomes ``t``).

        Raises:
            ValueError: ``state`` is not 10 finite values.
        """
        cpu0 = time.process_time()
        state = np.asarray(state, float).reshape(-1)
        if state.shape != (10,) or not np.all(np.isfinite(state)):
            raise ValueError(f"a crane state is 10 finite values, got {state!r}")
        times = {"setup": 0.0, "arrays": 0.0, "solve": 0.0, "recheck": 0.0}
        result = self._attempt(state, float(t), times, cpu0)
        result.cpu_time = time.process_time() - cpu0
        if result.replanned and result.cpu_time > self.options.budget:
            result = dataclasses.replace(result, plan=self.plan, replanned=False,
                                         reason=f"over budget ({result.cpu_time * 1000:.0f} ms CPU > "
                                                f"{self.options.budget * 1000:.0f} ms)")
        if result.replanned:
            self.plan, self.plan_start = result.plan, float(t)
        self.results.append(result)
        return result

    def _attempt(self, state: np.ndarray, t: float, times: dict, cpu0: float) -> ReplanResult:
        opt, scenario = self.options, self.scenario

        def kept(reason: str, iterations: int = 0) -> ReplanResult:
            return ReplanResult(plan=self.plan, replanned=False, reason=reason, cpu_time=0.0, times=times,
                                iterations=iterations, t=t)

        problems = start_state_violations(scenario, self.laws, state)
        if problems:
            return kept("no safe plan from this state: " + "; ".join(problems))
        start = StartState.from_state(state, scenario.crane.gravity)
        local = t - self.plan_start
        remaining = max(0.0, self.plan.duration - local)
        if remaining < opt.min_duration:
            planned = knot_state(self.scenario, self.laws, self.plan, local)
            if np.max(np.abs(planned - state)) <= opt.end_tolerance:
                return kept("on the plan near its end")
        T0 = max(remaining, opt.min_duration)
        N = max(opt.min_intervals, int(round(T0 / opt.spacing)))
        mesh = Mesh(N, T0)
        guess = blended_start(self.plan, local, T0, N, start, min(opt.blend, 0.5 * T0))
        mask = screen_rows(self.evaluator, guess, mesh) if opt.screen else None
        problem = TrajectoryProblem(scenario, self.laws, mesh, v_eps=self.v_eps, scales=SCALES, spec=self.spec,
                                    row_mask=mask, initial_state=start)
        multipliers = None
        if opt.dual_start and self._last is not None:
            multipliers = shift_multipliers(*self._last, problem.row_mask, mesh, t)
        options = {**MUMPS_OPTIONS, **WARM_START_OPTIONS, "max_iter": int(opt.max_iter),
                   "max_cpu_time": float(opt.max_cpu_time)}
        if multipliers is not None:
            options.update(DUAL_START_OPTIONS)
            if opt.exact_hessian:
                options.update(EXACT_HESSIAN_OPTIONS)
        options.update(opt.ipopt_options)
        times["setup"] = time.process_time() - cpu0
        c1 = time.process_time()
        out = problem.solve(guess, solver="ipopt-mumps", options=options, multipliers=multipliers,
                            check_arrays=False)
        times["arrays"] = out.details["arrays_time"]
        times["solve"] = time.process_time() - c1 - times["arrays"]
        if not out.converged:
            return kept(f"not solved: {out.status}", out.iterations)
        c2 = time.process_time()
        report = self.check(out.trajectory, state, N)
        times["recheck"] = time.process_time() - c2
        if not report.passed:
            return kept("re-check failed: " + ", ".join(c.name for c in report.failures), out.iterations)
        self._last = (out.details["multipliers"], problem.row_mask, mesh, t, out.trajectory.T)
        plan = self._plan(out, report, state, N)
        return ReplanResult(plan=plan, replanned=True, reason="replanned", cpu_time=0.0, times=times,
                            iterations=out.iterations, t=t)

    def check(self, traj: Trajectory, state: np.ndarray, N: int) -> RecheckReport:
        """The dense re-check of a replan (``N`` knot intervals) from ``state``."""
        return recheck(self.scenario, self.model.value, traj.t, traj.flat, traj.snap,
                       q_min_fraction=self.spec.q_min_fraction, friction_uncertainty=self.spec.friction_uncertainty,
                       payload_mass=self.spec.payload_mass, max_intervals=N, initial_state=state)

    def _plan(self, out: SolveOutput, report: RecheckReport, state: np.ndarray, N: int) -> files.Plan:
        traj = out.trajectory
        states, forces = knot_forces(self.scenario, self.model, traj, self.v_eps)
        extras = {key: self.plan.extras[key] for key in CARRIED_EXTRAS if key in self.plan.extras}
        extras.update({"initial_state": np.asarray(state, float), "max_intervals": np.array(int(N)),
                       "v_eps": np.array(self.v_eps), "iterations": np.array(int(out.iterations)),
                       "solver_status": np.array(out.status), "solver": np.array("ipopt-mumps"),
                       "recheck": np.array(report.to_json())})
        return files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces,
                          model=self.model.value, scenario=self.plan.scenario, solve_time=out.solve_time,
                          success=True, extras=extras)


def knot_state(scenario: Scenario, laws, plan: files.Plan, t: float) -> np.ndarray:
    """The crane state (10,) ``plan`` passes at its time ``t`` [s] (flat map of its pieces)."""
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]


def plan_spec(plan: files.Plan, scenario: Scenario) -> PathSpec:
    """The path rows' spec a plan was made with, from its extras (friction band, payload-mass
    range, force headroom)."""
    return path_spec(force_headroom=float(plan.extras.get("force_headroom", 0.0)),
                     friction_uncertainty=plan.friction_uncertainty, payload_mass=plan.payload_mass,
                     scenario=scenario)


# The plan's extras a replan keeps (what it was planned for).
CARRIED_EXTRAS = ("friction_uncertainty", "payload_mass", "force_headroom", "seed", "versions")
