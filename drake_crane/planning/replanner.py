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
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import files
from ..friction import DEFAULT_V_EPS, FrictionModel, friction_laws, scaled_dry_friction
from ..scenario import Scenario
from .compiled import CompiledPathEvaluator
from .evaluator import N_LOCAL, PathEvaluator, PathSpec
from .path_hessian import PathHessian
from .ipopt import MUMPS_OPTIONS
from .options import DEFAULT_SCALES
from .planner import knot_forces
from .stages import DUAL_START_OPTIONS, EXACT_HESSIAN_OPTIONS, WARM_START_OPTIONS
from .mesh import Mesh, SolveOutput, Trajectory, screen_rows
from .precheck import start_clearances, start_state_violations, stopping_reach
from .force_bias import clipped_bias, shifted_limits
from .problem import TrajectoryProblem
from .recheck import RecheckReport, recheck
from .start_state import StartState
from .start_guess import blended_start, on_the_dynamics, shift_multipliers
from .replan_options import ReplanOptions
from .replan_plans import knot_state, plan_spec, replan_spec, retargeted

# Scales of the decision variables by derivative order (the planner's).
SCALES = DEFAULT_SCALES


@dataclass
class ReplanResult:
    """What one replan did.

    Attributes:
        plan: the plan to track from now on: the new plan (time 0 = the replan instant) if
            ``replanned``, else the current plan (unchanged, its own time axis).
        replanned: whether a new, verified plan replaced the current one.
        status: ``"replanned"``; ``"settled"`` (the crane is near the plan within
            ``end_window`` of its end: nothing to replan); ``"miss"`` (solved, but over the
            CPU budget); ``"failed"`` (no safe plan from the state, not solved within the
            budget's iterations and CPU time, or the re-check failed).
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
    status: str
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
        options: :class:`~.replan_options.ReplanOptions` (default: its defaults).
        plan_start: the caller's time [s] at the plan's t = 0.
        spec: the path rows' :class:`~.evaluator.PathSpec` (default: the one the plan's extras
            record: friction band, payload-mass range, force headroom).
        prepare: solve the plan's twin on a replan's mesh now (:meth:`prepare`, before the
            move; its CPU time is ``prepare_time`` [s]).

    The replanner is also the plain callable ``replanner(state, t) -> Plan | None`` (a new
    plan, time 0 at ``t``, or None when the current plan is kept).
    """

    def __init__(self, scenario: Scenario, plan: files.Plan, options: ReplanOptions | None = None, *,
                 plan_start: float = 0.0, spec: PathSpec | None = None, prepare: bool = True):
        self.scenario = scenario
        self.options = options or ReplanOptions()
        self.plan = plan
        self.plan_start = float(plan_start)
        self.model = FrictionModel.parse(plan.model)
        self.laws = friction_laws(scenario, self.model)
        self.v_eps = float(plan.extras.get("v_eps", DEFAULT_V_EPS))
        self.spec = replan_spec(spec or plan_spec(plan, scenario), self.options)
        self.evaluator = PathEvaluator(scenario, self.laws, self.v_eps, self.spec)  # for the screening
        self.results: list[ReplanResult] = []
        # The last solve's (multipliers, row mask, mesh, start time, duration) for the duals.
        self._last: tuple | None = None
        self._iterations = 0
        # Where the guess comes from: (plan, its start on the caller's clock, whether it is a
        # solution on a replan's mesh).
        self._source: tuple[files.Plan, float, bool] = (plan, self.plan_start, False)
        # The scenario's own friction and the dry-friction scales planned with (learn_friction).
        self._nominal_friction = scenario.crane.friction
        self.friction_scale = np.ones(3)
        self._friction_changed = False  # no replan succeeded since the scales changed
        self.force_bias = np.zeros(3)  # the PI's force [N] the replans leave room for (force_bias)
        self._bias_changed = False  # no replan succeeded since the bias changed
        self.prepare_status = "not prepared"
        self.prepare_time = self.prepare() if prepare else 0.0
        # While the goal moved and no plan to it is in effect: the plan then, and the options to
        # restore once there is one (:meth:`set_goal`).
        self._old_goal_plan: files.Plan | None = None
        self._goal_options: ReplanOptions | None = None

    # -- counters ------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Replans asked for."""
        return len(self.results)

    @property
    def kept(self) -> int:
        """Replans that kept the current plan (for any reason, a settled crane included)."""
        return sum(not r.replanned for r in self.results)

    @property
    def misses(self) -> int:
        """Replans over their CPU budget (``status == "miss"``)."""
        return sum(r.status == "miss" for r in self.results)

    @property
    def failures(self) -> int:
        """The count of failed replans (``status == "failed"``; not solved, re-check failed or no
        safe plan from the state)."""
        return sum(r.status == "failed" for r in self.results)

    def __call__(self, state: np.ndarray, t: float) -> files.Plan | None:
        """``replan(state, t).plan`` if it replanned, else None."""
        result = self.replan(state, t)
        return result.plan if result.replanned else None

    # -- one replan ----------------------------------------------------------------------
    def prepare(self) -> float:
        """Solve the tracked plan once on a replan's mesh from its own start (its twin): a cold
        solve from the plan, then one more from that solve with its duals (the replans' own
        method, which also loads their compiled Hessian), so that the first replan starts from
        a solution of its own discretization and its duals instead of the fine plan's knots.
        Called by the constructor unless ``prepare=False``. Returns the CPU time it took [s]. A
        twin that IPOPT does not solve is dropped (the first replan then starts from the plan
        itself); one that fails the dense re-check is kept as the guess (``prepare_status``
        says so): it is never tracked, and every replan made from it is re-checked."""
        cpu0 = time.process_time()
        initial = self.plan.extras.get("initial_state")
        state = (np.asarray(initial, float) if initial is not None
                 else knot_state(self.scenario, self.laws, self.plan, 0.0))
        for _ in range(2 if self.options.twin else 0):
            times = dict.fromkeys(("setup", "arrays", "solve", "recheck"), 0.0)
            solved = self._solve(state, self.plan_start, times, time.process_time(), budget=np.inf,
                                 max_iter=PREPARE_MAX_ITER, guess_only=True)
            if isinstance(solved, str):
                self.prepare_status = f"twin not made: {solved}"
                break
            out, report, N = solved
            self._source = (self._plan(out, report, state, N), self.plan_start, True)
            checked = "passes" if report.passed else "fails"
            self.prepare_status = f"twin T = {out.trajectory.T:.4f} s, N = {N}, {checked} the re-check"
        # The exact Hessian's compiled program is built once per process: here, not in the
        # first replan.
        hessian = PathHessian(CompiledPathEvaluator(self.evaluator))
        hessian.hessian(np.ones((1, N_LOCAL)), np.ones(N_LOCAL), 0.01, np.zeros((1, self.evaluator.n_rows)))
        return time.process_time() - cpu0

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
        t = float(t)
        self._goal_reached()
        self._iterations = 0  # this call's IPOPT iterations (none when it keeps a settled plan)
        times = dict.fromkeys(("setup", "arrays", "solve", "recheck"), 0.0)
        max_iter = max(self.options.max_iter, self.options.friction_max_iter) if self._friction_changed else None
        if self._bias_changed:
            max_iter = max(max_iter or self.options.max_iter, self.options.bias_max_iter)
        solved = self._settled(state, t) or self._solve(state, t, times, cpu0, self.options.budget, max_iter)
        cpu = time.process_time() - cpu0
        if isinstance(solved, str):
            status = "settled" if solved == SETTLED else "failed"
            result = ReplanResult(self.plan, False, status, solved, cpu, times, self._iterations, t)
        elif cpu > self.options.budget:
            result = ReplanResult(self.plan, False, "miss", f"over budget ({cpu * 1000:.0f} ms CPU > "
                                  f"{self.options.budget * 1000:.0f} ms)", cpu, times, self._iterations, t)
        else:
            out, report, N = solved
            new = self._plan(out, report, state, N)
            self.plan, self.plan_start, self._source = new, t, (new, t, True)
            self._friction_changed = self._bias_changed = False
            result = ReplanResult(new, True, "replanned", "replanned", cpu, times, out.iterations, t)
        self.results.append(result)
        return result

    def _settled(self, state: np.ndarray, t: float) -> str | None:
        """SETTLED if ``t`` is within ``end_window`` of the plan's end (or after it) and the
        crane is within ``end_tolerance`` of the plan there, else None."""
        local = t - self.plan_start
        if self.plan.duration - local >= self.options.end_window or self._goal_options is not None:
            return None
        planned = knot_state(self.scenario, self.laws, self.plan, local)
        return SETTLED if np.max(np.abs(planned - state)) <= self.options.end_tolerance else None

    def _solve(self, state: np.ndarray, t: float, times: dict, cpu0: float, budget: float,
               max_iter: int | None = None, guess_only: bool = False):
        """(solve output, re-check report, N) of the rest of the move from ``state`` at ``t``,
        or why not (a string). ``guess_only``: a solution that fails the re-check is still
        returned (it is only ever a guess for later replans, each re-checked on its own)."""
        opt, scenario = self.options, self.limited_scenario()
        self._iterations = 0
        problems = start_state_violations(scenario, self.laws, state, within_margin=opt.margin_ramp > 0.0)
        if problems:
            return "no safe plan from this state: " + "; ".join(problems)
        start = self._continued(StartState.from_state(state, scenario.crane.gravity), t)
        source, source_start, coarse = self._source
        local = t - source_start
        remaining = source.duration - local
        if coarse and remaining >= opt.min_duration:
            # A solution on a replan's mesh: continue its knots (spacing h), so that its rest is
            # feasible on the new mesh up to the time the knots drifted.
            h = source.duration / len(source.snap)
            N = max(opt.min_intervals, int(round(remaining / h)))
            T0 = N * h
        else:
            T0 = max(remaining, opt.min_duration)
            N = max(opt.min_intervals, int(round(T0 / self._spacing(t))))
        mesh = Mesh(N, T0)
        guess = blended_start(source, local, T0, N, start, min(opt.blend, 0.5 * T0))
        if opt.guess_on_dynamics:
            guess = on_the_dynamics(guess, SCALES, keep_first_snap=start.snap is not None)
        evaluator = self.evaluator if scenario is self.scenario else PathEvaluator(scenario, self.laws, self.v_eps,
                                                                                     self.spec)
        mask = screen_rows(evaluator, guess, mesh) if opt.screen else None
        rows, checked = self._clearance_margin(state, mesh) or (None, None)
        problem = TrajectoryProblem(scenario, self.laws, mesh, v_eps=self.v_eps, scales=SCALES, spec=self.spec,
                                    row_mask=mask, initial_state=start, force_margin=self._margin(mesh),
                                    clearance_margin=rows)
        multipliers = None
        if opt.dual_start and self._last is not None:
            multipliers = shift_multipliers(*self._last, problem.row_mask, mesh, t,
                                            0 if problem.start_rows is None else problem.start_rows.count)
        times["setup"] = time.process_time() - cpu0
        # IPOPT gets what is left of the budget, less a re-check's worth.
        cpu_left = budget - times["setup"] - RECHECK_RESERVE
        if cpu_left <= 0.0:
            return f"over budget before the solve ({times['setup'] * 1000:.0f} ms of setup)"
        options = {**MUMPS_OPTIONS, **WARM_START_OPTIONS}
        if multipliers is not None:
            options.update(DUAL_START_OPTIONS)
            if opt.exact_hessian:
                options.update(EXACT_HESSIAN_OPTIONS)
        options.update({**REPLAN_OPTIONS, "max_iter": int(max_iter or opt.max_iter),
                        "max_cpu_time": float(min(cpu_left, 1e6)), **opt.ipopt_options})
        c1 = time.process_time()
        out = problem.solve(guess, solver="ipopt-mumps", options=options, multipliers=multipliers,
                            check_arrays=False, convex_hessian=opt.convex_hessian and multipliers is not None)
        times["arrays"] = out.details["arrays_time"]
        times["solve"] = time.process_time() - c1 - times["arrays"]
        self._iterations = out.iterations
        if not out.converged:
            return f"not solved: {out.status}"
        c2 = time.process_time()
        report = self.check(out.trajectory, state, N, checked)
        times["recheck"] = time.process_time() - c2
        if not (report.passed or guess_only):
            return "re-check failed: " + "; ".join(c.line().strip() for c in report.failures)
        self._last = (out.details["multipliers"], problem.row_mask, mesh, t, out.trajectory.T)
        return out, report, N

    def _continued(self, start: StartState, t: float) -> StartState:
        """``start`` with what ``ReplanOptions.continuity`` pins taken from the plan in effect at
        ``t`` (the instant the new plan takes over)."""
        mode = self.options.continuity
        if mode == "state":
            return start
        return start.pinned(self.plan.derivatives_at(np.array(t - self.plan_start)), snap=mode == "force")

    def _margin(self, mesh: Mesh) -> np.ndarray | None:
        """Each interval's force headroom [N] (``ReplanOptions.headroom``, ramped in), or None."""
        opt = self.options
        if opt.headroom <= 0.0:
            return None
        mid = (np.arange(mesh.N) + 0.5) * mesh.h0
        return opt.headroom * np.clip(mid / max(opt.headroom_ramp, 1e-9), 0.0, 1.0)

    def _clearance_margin(self, state: np.ndarray, mesh: Mesh) -> tuple[np.ndarray, np.ndarray] | None:
        """The clearance [m] each interval of a replan from ``state`` requires from each
        obstacle (N, obstacles), in its rows and in its re-check, or None (the defaults: the
        start is farther than the rows' margin from every obstacle). The rows' (the safety
        margin plus ``clearance_extra``) ramp from the start's clearance less ``margin_slack``
        (at least half of it) over ``margin_ramp``; the re-check's are those, at most the
        safety margin."""
        opt, margin = self.options, self.scenario.planner.safety_margin
        full = margin + self.spec.clearance_extra
        if opt.margin_ramp <= 0.0 or not self.scenario.obstacles:
            return None
        # The start's clearance, or the one the crane comes to whatever the forces do (the
        # pre-check's stopping bound), if that is less.
        c0 = np.minimum(start_clearances(self.scenario, state), stopping_reach(self.scenario, self.laws, state, full))
        if np.all(c0 >= full):
            return None
        first = np.minimum(full, np.maximum(c0 - opt.margin_slack, 0.5 * c0))
        ramp = np.clip(np.arange(mesh.N) * mesh.h0 / opt.margin_ramp, 0.0, 1.0)[:, None]
        rows = first[None, :] + (full - first)[None, :] * ramp
        return rows, np.minimum(rows, margin)

    def _spacing(self, t: float) -> float:
        """The knot spacing of a replan at ``t`` [s]: ``spacing``, or the nearest one that divides
        the replan period (given, or the time since the last replan)."""
        opt = self.options
        period = opt.period
        if period is None and self.results:
            period = t - self.results[-1].t
        if not period or period <= 0.0:
            return opt.spacing
        return period / max(1, math.ceil(period / opt.spacing - 1e-9))

    def check(self, traj: Trajectory, state: np.ndarray, N: int,
              clearance_margin: np.ndarray | None = None) -> RecheckReport:
        """The dense re-check of a replan (``N`` knot intervals) from ``state`` (with the force
        limits a replan plans with, :meth:`limited_scenario`, and the clearance it requires per
        interval and obstacle [m], ``clearance_margin``; None: the safety margin)."""
        return recheck(self.limited_scenario(), self.model.value, traj.t, traj.flat, traj.snap,
                       q_min_fraction=self.spec.q_min_fraction, friction_uncertainty=self.spec.friction_uncertainty,
                       payload_mass=self.spec.payload_mass, max_intervals=N, initial_state=state,
                       clearance_margin=clearance_margin)

    def _plan(self, out: SolveOutput, report: RecheckReport, state: np.ndarray, N: int) -> files.Plan:
        traj = out.trajectory
        states, forces = knot_forces(self.scenario, self.model, traj, self.v_eps)
        extras = {key: self.plan.extras[key] for key in CARRIED_EXTRAS if key in self.plan.extras}
        extras.update({"initial_state": np.asarray(state, float), "max_intervals": np.array(int(N)),
                       "v_eps": np.array(self.v_eps), "iterations": np.array(int(out.iterations)),
                       "solver_status": np.array(out.status), "solver": np.array("ipopt-mumps"),
                       "recheck": np.array(report.to_json())})
        if self.options.learn_friction:  # the dry-friction scales it was planned with
            extras["friction_scale"] = self.friction_scale.copy()
        if self.options.force_bias:  # the PI's force it left room for
            extras["force_bias"] = self.force_bias.copy()
        return files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces,
                          model=self.model.value, scenario=self.plan.scenario, solve_time=out.solve_time,
                          success=True, extras=extras)


    # -- the operator moves the goal ------------------------------------------------------
    def set_goal(self, goal, t: float) -> None:
        """Plan to rest at ``goal`` (payload x, y, z) [m] from the next replan on: the operator
        moved the goal at time ``t`` [s] (caller's clock). The goal is checked as the scenario's
        (:class:`~drake_crane.errors.ScenarioError` naming ``goal``); the re-check then checks
        the new goal; the next replans' guess is the current one bent smoothly onto the new goal
        (``retargeted``), and they run even near the plan's end, with up to ``GOAL_MAX_ITER``
        iterations (their guess is far from the new optimum), until one succeeds."""
        from ..scenario_checks import check_rest_position

        goal = [float(v) for v in np.asarray(goal, float).reshape(3)]
        check_rest_position(self.scenario, goal, "goal", "the new goal")
        self.scenario = dataclasses.replace(self.scenario, goal=goal)
        source, start, _ = self._source
        self._source = (retargeted(source, float(t) - start, goal), start, False)
        self._last = None  # the duals of a move to the old goal
        self._old_goal_plan = self.plan
        self._goal_options = self._goal_options or self.options
        self.options = dataclasses.replace(self._goal_options, max_iter=max(self._goal_options.max_iter, GOAL_MAX_ITER))

    # -- the friction the crane shows ---------------------------------------------------------
    @property
    def learns_friction(self) -> bool:
        """Whether the closed loop should estimate the friction for this replanner
        (``ReplanOptions.learn_friction``)."""
        return bool(self.options.learn_friction)

    def set_friction_scale(self, scales, t: float) -> None:
        """Plan and re-check from the next replan on with the scenario's dry friction scaled by
        ``scales`` = (s_x, s_y, s_l) (``drake_crane.friction.scaled_dry_friction``; the
        viscous parts and everything else kept): the estimate at time ``t`` [s] of the friction
        the crane shows. Ignored unless ``ReplanOptions.learn_friction``."""
        scales = np.asarray(scales, float).reshape(3)
        change = float(np.max(np.abs(scales - self.friction_scale)))
        if not self.options.learn_friction or change <= self.options.friction_step:
            return
        nominal = dataclasses.replace(self.scenario, crane=dataclasses.replace(self.scenario.crane,
                                                                                friction=self._nominal_friction))
        self.scenario = scaled_dry_friction(nominal, scales)
        self.laws = friction_laws(self.scenario, self.model)
        self.evaluator = PathEvaluator(self.scenario, self.laws, self.v_eps, self.spec)
        self.friction_scale = scales.copy()
        self._friction_changed = True

    # -- the force the PI adds --------------------------------------------------------------
    @property
    def uses_force_bias(self) -> bool:
        """Whether the closed loop should hand this replanner the PI's integrator force
        (``ReplanOptions.force_bias``)."""
        return bool(self.options.force_bias)

    def set_force_bias(self, bias, t: float) -> None:
        """Plan and re-check from the next replan on with each axis's force limits shifted by
        -``bias`` = (b_x, b_y, b_l) [N]: the force the PI adds to the feedforward at time ``t``
        [s], for which a replan leaves room (F_plan + bias within the limits). Clipped to keep
        ``bias_keep`` of the room between the holding force at the goal and each limit
        (:func:`~.force_bias.clipped_bias`). Ignored unless ``ReplanOptions.force_bias``."""
        if not self.options.force_bias:
            return
        lower, upper = self.scenario.limits.force_bounds()
        new = clipped_bias(bias, lower, upper, self.plan.forces[-1], self.options.bias_keep)
        if np.max(np.abs(new - self.force_bias)) > self.options.bias_step:
            self.force_bias = new
            self._bias_changed = True

    def limited_scenario(self) -> Scenario:
        """The scenario a replan plans and re-checks with: the replanner's, its force limits
        shifted by the force bias if there is one (:meth:`set_force_bias`)."""
        if not np.any(self.force_bias):
            return self.scenario
        return shifted_limits(self.scenario, self.force_bias)

    def _goal_reached(self) -> None:
        """After :meth:`set_goal`: once a plan to the new goal is in effect, the options again."""
        if self._goal_options is not None and self.plan is not self._old_goal_plan:
            self.options, self._goal_options, self._old_goal_plan = self._goal_options, None, None


SETTLED = "on the plan near its end"
PREPARE_MAX_ITER = 500  # the twin's iteration limit (before the move, no budget)
GOAL_MAX_ITER = 500  # the iteration limit of the replans to a goal that moved, until one succeeds
# CPU time [s] kept back from IPOPT's share of the budget for the dense re-check.
RECHECK_RESERVE = 0.015
# IPOPT options of a replan on top of the fine stages' warm-start ones (and their exact
# Hessian): stop at the first acceptable point, i.e. feasible to 1e-7 with the objective
# settled to 1e-3 over one iteration, complementarity below 1e-2 and a loose overall
# optimality error (10): a replan is one step of a loop that replans again a period later,
# and its dense re-check, not its optimality, decides whether it is used; and the monotone
# barrier update from the warm start's small mu (the adaptive one of the fine stages, from
# duals moved along in time, let mu rise again and wander; docs/BENCHMARKS.md, "Replanning
# (2026-12-24)").
REPLAN_OPTIONS: dict[str, object] = {"acceptable_tol": 10.0, "acceptable_compl_inf_tol": 1e-2,
                                     "acceptable_obj_change_tol": 1e-3, "acceptable_iter": 1,
                                     "mu_strategy": "monotone"}


# The plan's extras a replan keeps (what it was planned for).
CARRIED_EXTRAS = ("friction_uncertainty", "payload_mass", "force_headroom", "seed", "versions")
