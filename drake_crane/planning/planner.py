"""Orchestration: initial guess -> NLP solves (coarse to fine) -> dense re-check -> :class:`files.Plan`.

``success`` is true only if the solver converged **and** the dense re-check passed.

Stages (all solve the same NLP of :mod:`.problem`, on meshes of decreasing spacing; run by
:class:`~.stages.StageRunner`, tuned by :class:`~.options.PlannerOptions`):

1. coarse solves with knot spacing ``coarse_levels`` x dt (default 80, 40 and 20 ms): the
   quasi-Newton iterations that take the slow RRT* guess to the neighbourhood of the
   optimum are cheap there, and the finest level cuts the fine solve's iterations. The
   first (cold) stage starts from the guess with the options of
   :data:`~.ipopt.IPOPT_OPTIONS` and at most ``tuning.cold_max_iter`` iterations (a stop
   there at a feasible iterate still starts the next stages; a failed one, e.g. locally
   infeasible, on a mesh coarser than the level's spacing is solved once more at that
   spacing on the guess's duration); the later (warm) coarse stages only start the next
   stage, so they keep only the near-active path rows (``coarse_screen``, as the fine solve)
   and stop earlier (:data:`~.stages.COARSE_OPTIONS`);
2. the fine solve with N = round(T / dt) intervals (spacing within 10 % of ``planner.dt``),
   started from the previous solution resampled exactly (a piecewise quartic is also one on
   the finer mesh), with warm-start IPOPT options and, by default, only the path rows that
   are near active within a few intervals (``screen``); if the dense re-check then fails,
   the fine solve runs again from the same start with the rows near its solution kept too,
   and only if that fails as well, with every row from the last converged solution;
3. re-mesh: if the optimum's spacing T / N is more than ``remesh_tolerance`` from dt, the
   solution is resampled onto N = round(T / dt) intervals and solved again.

A plan longer than ``max_intervals`` x dt (a slow range plan) is a *long plan*: "dt" above
is T / ``max_intervals`` for it (:func:`~.mesh.knot_spacing`), coarse levels hardly coarser
than that are skipped. Range plans start with a cold stage over the guess's own duration at
160 ms (``tuning.range_levels``), first with its variables scaled by that start and stopped
at its first acceptable point (``tuning.range_cold_targets``), and if that does not converge
within ``tuning.range_cold_max_iter`` iterations, as a nominal plan's cold stage.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field

import numpy as np

from .. import files
from ..flatness import flat_map
from ..friction import FrictionModel, friction_laws
from ..scenario import Scenario, scenario_to_text
from . import ipopt_c, nearby
from .evaluator import PathSpec
from .guess_stage import find_guess
from .guess_path import GuessFailed
from .initial_guess import Guess
from .mass_range import check_payload_mass
from .mesh import Trajectory
from .options import DEFAULT_SCALES, DEFAULT_SOLVER, SOLVERS, PlannerOptions, StageTuning
from .precheck import check_feasibility, check_start_state
from .start_guess import guess_from_state, scenario_from_state
from .start_state import StartState
from .recheck import RecheckReport
from .stages import (COARSE_OPTIONS, WARM_START_OPTIONS, FineSolve, StageRunner, guess_on_mesh, resample,
                     usable_start)


def _solver_available(solver: str, say) -> str:
    """``solver`` if it can run here; for ``ipopt-mumps`` without its library, say why and
    fall back to Drake's ``IpoptSolver``."""
    if solver == "ipopt-mumps":
        ok, why = ipopt_c.available()
        if not ok:
            say(f"{why}; solving with Drake's IpoptSolver (SPRAL) instead")
            return "ipopt"
    return solver


@dataclass
class PlanResult:
    """Everything a caller needs: the plan, its verdict and how it was obtained.

    Attributes:
        plan: The plan (also written by ``drake-crane plan``); ``plan.success`` equals
            ``success``.
        success: True only if the solver converged and the dense re-check passed.
        converged: The last solve converged (the re-check may still have failed).
        status: The last solve's status, in Drake's words (``Solve succeeded``, ...).
        recheck: The dense re-check's rows and verdict.
        iterations: Solver iterations over all stages.
        solve_time: Wall time of the solver calls [s].
        total_time: Wall time including the guess, the set-up and the re-check [s].
        guess: The initial guess the solves started from.
        solves: One record per stage (knots, T [s], iterations, status, Hessian, scales).
        logs: The solver's output of each solve.
    """

    plan: files.Plan
    success: bool
    converged: bool
    status: str
    recheck: RecheckReport
    iterations: int  # solver iterations, all solves
    solve_time: float  # wall time of the solver calls [s]
    total_time: float  # including guess, setup and re-check [s]
    guess: Guess
    solves: list[dict] = field(default_factory=list)
    logs: list[str] = field(default_factory=list)  # solver output of each solve

    @property
    def T(self) -> float:
        """The plan's duration [s]."""
        return self.plan.duration

    @property
    def knots(self) -> int:
        """The plan's number of knots."""
        return len(self.plan.t)

    def summary(self) -> str:
        """Three lines: T, knots, iterations and times; the re-check's summary; the verdict."""
        lines = [f"model {self.plan.model}: T = {self.T:.4f} s, knots {self.knots}, "
                 f"iterations {self.iterations}, solve time {self.solve_time:.2f} s "
                 f"(total {self.total_time:.2f} s), solver status: {self.status}",
                 self.recheck.summary(),
                 f"success: {self.success}"]
        return "\n".join(lines)


def knot_forces(scenario: Scenario, model, traj: Trajectory, v_eps: float):
    """Plant states and planned feedforward forces at the knots (snap of the interval that starts
    there; zero snap at the final knot)."""
    laws = friction_laws(scenario, model)
    snap = np.concatenate([traj.snap, np.zeros((1, 3))], axis=0)
    d = np.concatenate([traj.flat.reshape(-1, 3, 4), snap[:, :, None]], axis=2)
    fm = flat_map(scenario.crane, laws, d, smooth=True, v_eps=v_eps)
    return fm.state, fm.forces


def path_spec(options: PlannerOptions, scenario: Scenario, spec: PathSpec | None = None) -> PathSpec:
    """``spec`` (default :class:`PathSpec`) with the options' force headroom [N], dry-friction
    band P and payload-mass range [kg] applied, as :func:`plan_trajectory` plans with them;
    :class:`~drake_crane.errors.OptionError` for values out of range for ``scenario``."""
    spec = spec or PathSpec()
    options.check_for(scenario)
    if options.payload_mass is not None:
        spec = dataclasses.replace(spec, payload_mass=check_payload_mass(scenario, options.payload_mass))
    headroom, band = float(options.force_headroom), float(options.friction_uncertainty)
    if headroom > 0.0:
        spec = dataclasses.replace(spec, force_backoff=spec.force_backoff + headroom)
    if band > 0.0:
        spec = dataclasses.replace(spec, friction_uncertainty=band)
    return spec


def plan_trajectory(scenario: Scenario, model: "str | FrictionModel" = "CM",
                    options: PlannerOptions | None = None, *, seed: int = 0, progress=print,
                    guess: Guess | None = None, spec: PathSpec | None = None, **overrides) -> PlanResult:
    """Plan a time-optimal, collision-free trajectory to rest at the goal (``drake-crane plan``),
    from rest at the scenario's start or from a crane state (``options.initial_state``).

    Minimizes ``T + lambda * integral(|snap|^2 dt)`` over the payload's flat trajectory from the
    scenario's start (or the crane state ``initial_state``, moving and swinging: it fixes the
    payload's position and velocity and the rope's direction and rate, while the rope tension
    and its rate at t = 0 are the planner's within the force limits, ``planning/start_state.py``; the
    re-check checks the start against it and the plan records it in
    ``extras["initial_state"]``) to its goal, within the travel, rope and actuator-force limits and clear of
    every obstacle by the safety margin, through the guess stage, the coarse-to-fine solves and
    the dense re-check (docs/PLANNING.md).

    Args:
        scenario: The crane, its limits, the start, goal and obstacles.
        model: The friction model to plan with: ``"CM"`` (complete), ``"SM"`` (simplified) or
            ``"NFM"`` (no dry friction).
        options: How to plan (default: ``PlannerOptions()``): solver, force headroom [N],
            friction band, payload-mass range [kg], the crane state to start from (10 values
            [m, m/s, rad, rad/s]; None: rest at the start), ... (:class:`~.options.PlannerOptions`).
        seed: Seed of the RRT* initial guess.
        progress: Called with one-line status messages, and about once a second with IPOPT's
            iteration, objective and constraint violation while a stage solves (None: silent).
        guess: An initial guess to start from instead of the guess stage's.
        spec: The path constraints' form (default: ``PathSpec()``: the whole rope segment
            against every box).
        **overrides: Fields of ``options`` to replace, as a shorthand:
            ``plan_trajectory(s, "CM", friction_uncertainty=0.3)`` plans with
            ``PlannerOptions(friction_uncertainty=0.3)``.

    Returns:
        The plan with its verdict: ``success`` is true only if the solver converged and the
        dense re-check passed; ``T`` [s], ``recheck`` (the worst rows), ``solves`` (each
        stage), ``iterations``, ``solve_time`` and ``total_time`` [s]. A solve that did not
        converge or failed the re-check is returned with ``success`` false, not raised.

    Raises:
        TypeError: ``options`` is not a ``PlannerOptions``, or an override names no field.
        OptionError: (a :class:`~drake_crane.errors.UserInputError`) an option out of range,
            for example a force headroom beyond half the narrowest force range or a payload-mass
            range without the scenario's ``mass_payload``.
        PlanningFailed: Before any solve: no collision-free hanging-rope payload path exists at
            the safety margin (naming what closes the way), or the limits cannot hold the
            payload at the start or the goal, or a friction band or payload-mass range leaves no
            force to break away (naming the axis, the position and the forces), or no safe plan
            exists from ``initial_state`` (``planning.precheck.check_start_state``: the rope not
            below the trolley, limits exceeded, an obstacle within the margin, too fast to
            stop).
        GuessFailed: A payload path exists but the guess stage found no usable guess.
    """
    if options is not None and not isinstance(options, PlannerOptions):
        raise TypeError(f"options must be a PlannerOptions, got {type(options).__name__} "
                        "(the seed is a keyword: seed=...)")
    options = (options or PlannerOptions()).replace(**overrides)
    say = progress or (lambda *_: None)
    solver = _solver_available(options.solver, say)
    model = FrictionModel.parse(model)
    laws = friction_laws(scenario, model)
    spec = path_spec(options, scenario, spec)
    t_start = time.perf_counter()
    # Infeasible on the way (the friction band eats the force range) or at the fixed start and
    # goal knots (e.g. no force room for the dry friction): fail now, not after minutes.
    check_feasibility(scenario, laws, spec, options.v_eps)
    start = None
    if options.initial_state is not None:
        # A start from which no safe plan exists (an obstacle within the margin, limits already
        # exceeded, too fast to stop): PlanningFailed now.
        check_start_state(scenario, laws, np.asarray(options.initial_state))
        start = StartState.from_state(options.initial_state, scenario.crane.gravity)
    if guess is None:
        # No hanging-rope path at the margin: PlanningFailed now; else RRT* and, only if it
        # fails, the retries (docs/PLANNING.md, "The guess stage"). From a crane state: from
        # its payload position, blended into the state.
        task = scenario if start is None else scenario_from_state(scenario, start)
        guess = find_guess(task, laws, seed, v_eps=options.v_eps, progress=say, masses=spec.payload_mass)
        if start is not None:
            guess = guess_from_state(guess, start)
    stages, out, report = _solve_near(scenario, model, laws, spec, options, solver, progress, guess)
    return _result(stages, out, report, guess, seed, t_start)


def _solve_near(scenario: Scenario, model, laws, spec, options: PlannerOptions, solver: str, progress,
                guess: Guess) -> tuple[StageRunner, object, RecheckReport]:
    """The stages with clearance rows for the obstacles near the guess (:mod:`.nearby`); if
    the dense re-check fails on one left out, again with those near that solution too."""
    say = progress or (lambda *_: None)
    reach = options.tuning.obstacle_reach
    gt = np.linspace(0.0, guess.T, max(2, int(round(guess.T / scenario.planner.dt)) + 1))
    kept = nearby.near_indices(scenario, laws, gt, guess.derivatives(gt), reach, options.v_eps)
    while True:
        stages = StageRunner(scenario, model, laws, spec, options, solver, progress,
                             nearby.rows_scenario(scenario, kept))
        fine = stages.fine_stage(guess, stages.coarse_stages(guess))
        out, report = fine.out, stages.check(fine.out.trajectory)
        if out.converged and not report.passed and out.details.get("screened"):
            out, report = stages.rescreened(fine, report)
        if report.passed or not nearby.failed_left_out(scenario, kept, report):
            return stages, out, report
        more = nearby.near_solution(scenario, laws, out.trajectory, reach, options.v_eps)
        if more <= kept:
            return stages, out, report
        say(f"re-check failed on an obstacle the rows left out; planning again with the "
            f"{len(kept | more)} obstacles near the guess or that solution")
        kept |= more


def _result(stages: StageRunner, out, report: RecheckReport, guess: Guess, seed: int,
            t_start: float) -> PlanResult:
    """The plan of the last solve ``out`` (re-checked: ``report``) and how it was obtained."""
    scenario, options, spec, solves = stages.scenario, stages.options, stages.spec, stages.solves
    traj = out.trajectory
    success = bool(out.converged and report.passed)
    states, forces = knot_forces(scenario, stages.model, traj, options.v_eps)
    iterations = int(sum(max(0, s["iterations"]) for s in solves))
    solve_time = float(sum(s["solve_time"] for s in solves))
    gt = np.linspace(0.0, guess.T, max(2, int(round(guess.T / stages.spacing(guess.T))) + 1))
    gd = guess.derivatives(gt)
    extras = {
        "guess_t": gt,
        "guess_flat": gd[..., :4].reshape(len(gt), 12),
        "guess_waypoints": guess.waypoints,
        "v_eps": np.array(float(options.v_eps)),
        "iterations": np.array(iterations),
        "solver_status": np.array(out.status),
        "solver": np.array(stages.solver),
        "recheck": np.array(report.to_json()),
        "versions": np.array(json.dumps(files.versions(), sort_keys=True)),
        "seed": np.array(int(seed)),
        "force_headroom": np.array(float(options.force_headroom)),
        "friction_uncertainty": np.array(float(spec.friction_uncertainty)),
        "solves": np.array(json.dumps(solves, sort_keys=True)),
        "max_intervals": np.array(int(options.max_intervals)),
    }
    if spec.payload_mass is not None:
        extras["payload_mass"] = np.array(spec.payload_mass, float)
    if options.initial_state is not None:
        extras["initial_state"] = np.array(options.initial_state, float)
    plan = files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces,
                      model=stages.model.value, scenario=scenario_to_text(scenario), solve_time=solve_time,
                      success=success, extras=extras)
    return PlanResult(plan=plan, success=success, converged=out.converged, status=out.status,
                      recheck=report, iterations=iterations, solve_time=solve_time,
                      total_time=time.perf_counter() - t_start, guess=guess, solves=solves,
                      logs=stages.logs)


__all__ = ["COARSE_OPTIONS", "DEFAULT_SCALES", "DEFAULT_SOLVER", "SOLVERS", "WARM_START_OPTIONS", "FineSolve",
           "GuessFailed", "PlanResult", "PlannerOptions", "StageTuning", "guess_on_mesh", "path_spec",
           "plan_trajectory", "resample", "usable_start"]
