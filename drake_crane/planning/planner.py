"""Orchestration: initial guess -> NLP solves (coarse to fine) -> dense re-check -> :class:`files.Plan`.

``success`` is true only if the solver converged **and** the dense re-check passed.

Stages (all solve the same NLP of :mod:`.problem`, on meshes of decreasing spacing):

1. coarse solves with knot spacing ``coarse_levels`` x dt (default 80, 40 and 20 ms): the
   quasi-Newton iterations that take the slow RRT* guess to the neighbourhood of the
   optimum are cheap there (19-250 intervals instead of 260-500). The 20 ms level halved
   the fine solve's iterations (hoist_over SM: 99 -> 33 fine iterations, solve 19.6 s ->
   12.8 s; T 0.01 % higher). The first (cold) stage starts from the guess with the options
   of :data:`~.ipopt.IPOPT_OPTIONS` and at most :data:`COLD_MAX_ITER` iterations (a stop
   there at a feasible iterate still starts the next stages; a failed one, e.g. locally
   infeasible, on a mesh coarser than the level's spacing is solved once more at that
   spacing on the guess's duration); the later (warm) coarse
   stages only start the next stage, so they keep only the near-active path rows
   (``coarse_screen``, as the fine solve) and stop earlier (:data:`COARSE_OPTIONS`);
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
160 ms (:data:`RANGE_STAGES`), first with its variables scaled by that start and stopped at
its first acceptable point (:data:`RANGE_COLD_TARGETS`), and if that does not converge
within :data:`RANGE_COLD_MAX_ITER` iterations, as a nominal plan's cold stage.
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
from ..scenario import Scenario, scenario_to_text
from . import ipopt_c
from .evaluator import PathEvaluator, PathSpec
from .guess_stage import find_guess
from .initial_guess import Guess, GuessFailed
from .mass_range import check_payload_mass
from .precheck import MAX_FRICTION_UNCERTAINTY, check_feasibility
from .mesh import MAX_INTERVALS, Mesh, SolveOutput, Trajectory, knot_spacing, screen_rows, start_scales
from .problem import TrajectoryProblem
from .program_arrays import transfer_multipliers
from .recheck import RecheckReport, recheck

# Scales of the decision variables by derivative order (position, velocity, acceleration,
# jerk, snap), in m, m/s, ..., measured on the shared scenarios' optima.
DEFAULT_SCALES = np.array([0.3, 0.3, 1.0, 2.0, 30.0])


# IPOPT options for a solve that starts from a (resampled) solution: a small initial barrier
# parameter and small pushes keep the start near its active constraints. Bound multipliers
# from mu / slack ("mu-based") instead of 1: the start is near-complementary at that mu
# (fine stage, same starts: hoist_over CM 39 -> 35 iterations, three_obstacles CM 42 -> 38).
# One L-BFGS pair instead of 3: each pair costs two back-solves per iteration and the warm
# stages converge as fast or faster with one (fine three_obstacles CM: 47 -> 42 iterations,
# back-solves 2.4 s -> 1.3 s; 20 ms stage 69 -> 64). Not for the cold first stage: there
# one pair crawled (hoist_over NFM: 3000 iterations without converging).
WARM_START_OPTIONS: dict[str, object] = {
    "mu_init": 1e-5,
    "bound_push": 1e-6,
    "bound_frac": 1e-6,
    "slack_bound_push": 1e-6,
    "slack_bound_frac": 1e-6,
    "bound_mult_init_method": "mu-based",
    "limited_memory_max_history": 1,
}


# Whether the warm stages of the MUMPS path start from the previous stage's multipliers too
# (:func:`~.program_arrays.transfer_multipliers`; six shared cases 95.6 s CPU without, 87.1 s
# with), with these IPOPT options: IPOPT takes the given duals and pushes the start only 1e-6
# into the interior. Drake's IpoptSolver takes no dual start.
DUAL_START = True
# Whether the fine stages ("solve 1", after a re-mesh "solve 2", and the "full solve") of a
# nominal plan (no friction band, no payload-mass range) on the MUMPS path use IPOPT's
# exact-Hessian Newton method (:mod:`.path_hessian`) instead of L-BFGS, when they start from
# the previous stage's multipliers. Fine-stage iterations on the six shared cases
# (hoist_over, three_obstacles x CM, SM, NFM), L-BFGS -> exact with the adaptive barrier
# update: 34 -> 19, 26 -> 15, 54 -> 9, 44 -> 27, 33 -> 24, 76 -> 30 (with the monotone one of
# the other stages: 20, 20, 14, 31, 48, 31: from the resampled start, infeasible by up to
# 1.4e-2 N, Newton's regularized steps crawled). Not for the coarse stages: there the exact
# Hessian was no better (hoist_over SM 40 ms: 29 -> 48 iterations; three_obstacles CM 20 ms:
# 23 -> 41). See docs/PLANNING.md, "The exact Hessian on the fine stages".
EXACT_HESSIAN = True
EXACT_HESSIAN_OPTIONS: dict[str, object] = {"hessian_approximation": "exact", "mu_strategy": "adaptive"}
# The fine stages of band and range plans take a convex model instead: each interval's block
# of the exact Hessian cut to its positive semi-definite part (program_arrays.psd_part), with
# LOQO's rule for the barrier parameter. The plain exact Hessian was mixed there (hoist_over
# 0.4-0.6 kg with P = 0.2: 95 -> 226 fine iterations; three_obstacles 0.4-0.6 kg with
# P = 0.2: 66 -> 23): where the band's or the second mass's force rows are active the
# Lagrangian is far from convex, and IPOPT's regularization of the whole KKT matrix made
# its steps crawl. Fine iterations, L-BFGS -> this, on the six band and range cases: see
# docs/PLANNING.md, "A convex model of the Hessian on band and range plans".
CONVEX_HESSIAN_OPTIONS: dict[str, object] = {**EXACT_HESSIAN_OPTIONS, "mu_oracle": "loqo"}
DUAL_START_OPTIONS: dict[str, object] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_bound_frac": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_slack_bound_frac": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}


# Extra IPOPT options for the warm coarse stages, whose solutions only start the next stage:
# "acceptable" already at complementarity 1e-3 and a relative objective change of 1e-4 over
# 2 iterations (instead of 1e-6 over 5), i.e. without the polishing at the last barrier
# parameter. The six benchmark cases with these, the screening and the warm-start options
# above: 1,124 iterations instead of 1,241, every T within 0.03 % of 1e75314's. A looser
# acceptable_tol (0.1 or 1) stopped the 20 ms stage before it was feasible and the fine
# stage paid for it (three_obstacles CM: 40 -> 56-60 fine iterations).
COARSE_OPTIONS: dict[str, object] = {
    "acceptable_compl_inf_tol": 1e-3,
    "acceptable_obj_change_tol": 1e-4,
    "acceptable_iter": 2,
}

# Keyword arguments of :func:`~.mesh.screen_rows` for the screened stages (empty: its
# defaults). A test narrows the screening to force the fallback after a failed re-check.
SCREENING: dict[str, float] = {}

# (mesh_ratio, coarse_levels) of the stages: the cold stage's mesh covers mesh_ratio x the
# guess's duration (the guess is slow: T about halves), the levels are multiples of dt.
NOMINAL_STAGES: tuple[float, tuple[int, ...]] = (0.5, (8, 4, 2))
# A payload-mass range: its guess is timed by the range's slowest hoist speeds, so T shrinks
# less (hoist_over 0.35-0.65 kg: 25.9 -> 17.2 s). On the half-duration mesh the cold stage
# slid off towards a path around the wall's end and stopped infeasible after 400 iterations
# (and so did its retry); a 160 ms level on the guess's own duration converged in 222.
RANGE_STAGES: tuple[float, tuple[int, ...]] = (1.0, (16, 8, 4, 2))
# A payload-mass range's cold stage: its start, the slow guess over its own duration, has far
# smaller derivatives in the mesh's normalized time than the nominal optima that
# DEFAULT_SCALES was measured on (largest scaled snap: hoist_over 0.35-0.65 kg 0.09,
# three_obstacles 0.08, against 3.7 and 3.0 on the nominal CM cold starts), and the L-BFGS
# iterations crawled (400 at the limit). The range's cold stage scales velocity, acceleration,
# jerk and snap so that the guess's largest value of each is these, a nominal CM cold start's
# (mean of the two shared scenarios: 1.43 / 1.07, 1.79 / 1.29, 4.52 / 4.17, 3.67 / 2.97;
# :func:`~.mesh.start_scales`), and it stops at its first acceptable point (COARSE_OPTIONS):
# cold iterations 400 -> 90 (hoist_over 0.35-0.65 kg), 400 -> 114 (three_obstacles), 182 -> 63
# and 236 -> 164 (0.4-0.6 kg with P = 0.2). Scaled without that stop, hoist_over 0.35-0.65 kg's
# barrier parameter fell from 10^-4.5 to 10^-9 in one iteration and the stage ended locally
# infeasible (the plan then took 323 s). See docs/PLANNING.md, "The range plans' cold stage".
RANGE_COLD_TARGETS = np.array([1.25, 1.5, 4.3, 3.3])
# The iteration limit of that scaled attempt. It converged in 63-209 iterations (CM, seed 0 on
# both scenarios and ranges; seed 1 on hoist_over and three_obstacles 0.35-0.65 kg: 173, 209),
# but on hoist_over 0.35-0.65 kg with seed 2 it wandered infeasible (violation 1-12 after 230
# iterations). A scaled attempt that does not converge is dropped and the cold stage runs as
# before (default scales, COLD_MAX_ITER and its retries; that seed: 218 iterations).
RANGE_COLD_MAX_ITER = 250
# A long plan's knots are more than dt apart (:func:`~.mesh.knot_spacing`): the warm coarse
# levels less than this factor coarser than its knots are skipped.
LEVEL_OVER_FINE = 1.25

# Iteration limit of the cold first stage (a caller's ``max_iter`` option overrides it). From
# the RRT* guess it took 39-134 iterations on the six shared cases. On hoist_over with 1.5x and
# 2x wider force limits (the claims map's force_scale) the CM and SM cold stages circled a
# feasible iterate for all 3000 iterations (20-26 s), and the fallback, a cold solve on the
# fine mesh, took 250-1180 more: 48-115 s per plan. Stopped at 400 and continued with the warm
# stages from that feasible iterate (:func:`_usable_start`), the same plans take 7-9 s with the
# same T (within 0.03 %).
COLD_MAX_ITER = 400


def _usable_start(out: SolveOutput) -> bool:
    """A stage stopped by its iteration limit at a feasible iterate (constraint violation at
    most 1e-6): good enough to start the next stage from (the final re-check still judges
    the plan)."""
    violation = out.details.get("constraint_violation")
    return (out.details.get("solution_result") == "SolutionResult.kIterationLimit"
            and violation is not None and violation <= 1e-6)


SOLVERS = ("ipopt-mumps", "ipopt", "snopt")
# IPOPT through its C interface with MUMPS, dual warm starts and the exact Hessian in the
# fine stages (:mod:`.ipopt_c`): 3.3-4.4x less CPU than main before issue 24 (Drake's
# IpoptSolver) on each of the six shared cases in the last side-by-side run (docs/PLANNING.md,
# "The exact Hessian on the fine stages"). Without its library the planner says so and uses "ipopt".
DEFAULT_SOLVER = "ipopt-mumps"


def _solver_available(solver: str, say) -> str:
    """``solver`` if it can run here; for ``ipopt-mumps`` without its library, say why and
    fall back to Drake's ``IpoptSolver``."""
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if solver == "ipopt-mumps":
        ok, why = ipopt_c.available()
        if not ok:
            say(f"{why}; solving with Drake's IpoptSolver (SPRAL) instead")
            return "ipopt"
    return solver


@dataclass
class PlanResult:
    """Everything a caller needs: the plan, its verdict and how it was obtained."""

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
        return self.plan.duration

    @property
    def knots(self) -> int:
        return len(self.plan.t)

    def summary(self) -> str:
        lines = [f"model {self.plan.model}: T = {self.T:.4f} s, knots {self.knots}, "
                 f"iterations {self.iterations}, solve time {self.solve_time:.2f} s "
                 f"(total {self.total_time:.2f} s), solver status: {self.status}",
                 self.recheck.summary(),
                 f"success: {self.success}"]
        return "\n".join(lines)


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


def knot_forces(scenario: Scenario, model, traj: Trajectory, v_eps: float):
    """Plant states and planned feedforward forces at the knots (snap of the interval that starts
    there; zero snap at the final knot)."""
    laws = friction_laws(scenario, model)
    snap = np.concatenate([traj.snap, np.zeros((1, 3))], axis=0)
    d = np.concatenate([traj.flat.reshape(-1, 3, 4), snap[:, :, None]], axis=2)
    fm = flat_map(scenario.crane, laws, d, smooth=True, v_eps=v_eps)
    return fm.state, fm.forces


def path_spec(spec: PathSpec | None = None, *, force_headroom: float = 0.0,
              friction_uncertainty: float = 0.0, payload_mass: tuple[float, float] | None = None,
              scenario: Scenario | None = None) -> PathSpec:
    """``spec`` (default :class:`PathSpec`) with a force headroom [N], a dry-friction band P and a
    payload-mass range [kg] (checked against ``scenario``'s nominal mass) applied, as
    :func:`plan_trajectory` plans with them; ``ValueError`` for values out of range."""
    spec = spec or PathSpec()
    if payload_mass is not None:
        if scenario is None:
            raise ValueError("a payload-mass range needs the scenario (its nominal mass_payload)")
        spec = dataclasses.replace(spec, payload_mass=check_payload_mass(scenario, payload_mass))
    if not (np.isfinite(force_headroom) and force_headroom >= 0.0):
        raise ValueError(f"force_headroom must be a finite number >= 0 N, got {force_headroom}")
    if not (np.isfinite(friction_uncertainty) and 0.0 <= friction_uncertainty < MAX_FRICTION_UNCERTAINTY):
        raise ValueError(f"friction_uncertainty must be in [0, {MAX_FRICTION_UNCERTAINTY:g}), "
                         f"got {friction_uncertainty}")
    if force_headroom > 0.0:
        spec = dataclasses.replace(spec, force_backoff=spec.force_backoff + float(force_headroom))
    if friction_uncertainty > 0.0:
        spec = dataclasses.replace(spec, friction_uncertainty=float(friction_uncertainty))
    return spec


def plan_trajectory(scenario: Scenario, model: "str | FrictionModel" = "CM", seed: int = 0, *,
                    progress=print, solver: str = DEFAULT_SOLVER, options: dict | None = None,
                    spec: PathSpec | None = None, v_eps: float = DEFAULT_V_EPS,
                    mesh_ratio: float | None = None, remesh_tolerance: float = 0.08,
                    max_remesh: int = 3, scales: np.ndarray | None = None,
                    guess: Guess | None = None, coarse_levels: tuple[int, ...] | None = None,
                    screen: bool = True, force_headroom: float = 0.0,
                    friction_uncertainty: float = 0.0, coarse_screen: bool = True,
                    coarse_options: dict | None = None,
                    payload_mass: tuple[float, float] | None = None,
                    max_intervals: int = MAX_INTERVALS) -> PlanResult:
    """Plan a time-optimal rest-to-rest trajectory for ``scenario`` with friction ``model``.

    ``force_headroom`` [N] tightens every actuator-force limit by that much (on top of the
    spec's between-sample back-off), leaving control authority to the feedback: the
    time-optimal plan otherwise rides the limits and the PI saturates as soon as the real
    friction is higher than planned (see docs/PLANNING.md, "Force headroom").

    ``friction_uncertainty`` P (0 <= P < 1.5) makes the plan robust to dry friction that
    differs from ``model``'s by up to P of it, pointwise: every force-limit row holds for the
    worst case of the band |C~(q) - C(q)| <= P C(q) (per axis, direction and sample; both
    directions near zero velocity), and the dense re-check verifies the same band (see
    docs/PLANNING.md, "Robust plans"). A P the crane's force limits cannot carry raises
    :class:`~drake_crane.errors.PlanningFailed` before any solve.

    ``payload_mass`` (lo, hi) [kg] makes the plan hold for every payload mass in that range
    (it must contain the scenario's ``crane.mass_payload``, the nominal mass its stored
    feedforward is for): every force row, the rope tension and the break-away pre-check at
    both ends (forces are affine in m_p along a fixed flat path, :mod:`.mass_range`), together
    with the friction band when both are given; the re-check verifies both ends.

    ``max_intervals`` bounds the knot intervals of the plan: one longer than ``max_intervals``
    x ``planner.dt`` (a slow range plan) is planned, and re-checked, on knots ``T /
    max_intervals`` apart (:func:`~.mesh.knot_spacing`); such a *long* plan skips the warm
    coarse levels less than :data:`LEVEL_OVER_FINE` x coarser (see docs/PLANNING.md, "Long plans").

    ``solver``: ``"ipopt-mumps"`` (the default: IPOPT's C interface with MUMPS and dual warm
    starts, :mod:`.ipopt_c`; without its library the planner says so and uses ``"ipopt"``),
    ``"ipopt"`` (Drake's ``IpoptSolver``, SPRAL) or ``"snopt"``; the plan records which ran.

    ``mesh_ratio`` (the cold stage's mesh covers ``mesh_ratio`` x the guess's duration) and
    ``coarse_levels`` (multiples of dt) default to 0.5 and (8, 4, 2), and for a payload-mass
    range to 1.0 and (16, 8, 4, 2) (:data:`RANGE_STAGES`).

    ``coarse_screen`` keeps only the near-active path rows in the warm coarse stages (as
    ``screen`` does in the fine one); ``coarse_options`` are IPOPT options for those stages
    on top of :data:`COARSE_OPTIONS` and ``options``.

    ``progress`` receives one-line status messages (``None`` for silence). Raises
    :class:`~drake_crane.planning.initial_guess.GuessFailed` when a payload path exists but the
    guess stage found no guess, and :class:`~drake_crane.errors.PlanningFailed` when no
    hanging-rope payload path exists at the margin (:mod:`.reachability`) or the limits are
    infeasible at the start or goal or for the friction band
    (:func:`~drake_crane.planning.precheck.check_feasibility`);
    a failed optimization or re-check is reported through ``PlanResult.success``.
    """
    say = progress or (lambda *_: None)
    solver = _solver_available(solver, say)
    if not (isinstance(max_intervals, (int, np.integer)) and max_intervals >= 8):
        raise ValueError(f"max_intervals must be an integer >= 8, got {max_intervals!r}")
    model = FrictionModel.parse(model)
    laws = friction_laws(scenario, model)
    spec = path_spec(spec, force_headroom=force_headroom, friction_uncertainty=friction_uncertainty,
                     payload_mass=payload_mass, scenario=scenario)
    scales = DEFAULT_SCALES if scales is None else np.asarray(scales, float)
    stages = RANGE_STAGES if spec.payload_mass is not None else NOMINAL_STAGES
    mesh_ratio = stages[0] if mesh_ratio is None else float(mesh_ratio)
    coarse_levels = stages[1] if coarse_levels is None else tuple(coarse_levels)
    t_start = time.perf_counter()
    # Infeasible on the way (the friction band eats the force range) or at the fixed start and
    # goal knots (e.g. no force room for the dry friction): fail now, not after minutes.
    check_feasibility(scenario, laws, spec, v_eps)
    if guess is None:
        # No hanging-rope path at the margin: PlanningFailed now; else RRT* and, only if it
        # fails, the retries (docs/PLANNING.md, "The guess stage").
        guess = find_guess(scenario, laws, seed, v_eps=v_eps, progress=say, masses=spec.payload_mass)
    dt = scenario.planner.dt

    def spacing(T: float) -> float:
        # The knot spacing of a plan of duration T [s]: dt, or T / max_intervals if longer.
        return knot_spacing(dt, T, max_intervals)

    solves: list[dict] = []
    logs: list[str] = []

    # IPOPT options of a solve from a previous solution, long plans included. (A long plan's
    # fine solve used to stop as the coarse stages do; its T then depended on the path there by
    # up to 0.6 %: three_obstacles 0.4-0.6 kg with P = 0.2 6.200 s instead of 6.164 s.)
    warm_options = {**WARM_START_OPTIONS, **(options or {})}

    evaluator = PathEvaluator(scenario, laws, v_eps, spec)

    def run(N: int, h: float, start: Trajectory, opts: dict | None, label: str,
            screened: bool = False, after: SolveOutput | None = None, fine: bool = False,
            scaled_start: bool = False, keep: np.ndarray | None = None) -> SolveOutput:
        # ``after``: the solve whose solution ``start`` resamples (its multipliers start the
        # duals on the MUMPS path; Drake's IpoptSolver takes no dual start). ``fine``: a fine
        # stage (the exact Hessian when dual-started, EXACT_HESSIAN; convexified on band and
        # range plans).
        # ``scaled_start``: variables scaled by ``start`` (a range plan's first cold attempt,
        # RANGE_COLD_TARGETS). ``keep``: rows kept besides the screened ones (same mesh).
        mesh = Mesh(N, N * h)
        mask = screen_rows(evaluator, start, mesh, **SCREENING) if screened else None
        if mask is not None and keep is not None:
            mask |= keep
        own = start_scales(start, mesh, scales, RANGE_COLD_TARGETS) if scaled_start else scales
        problem = TrajectoryProblem(scenario, laws, mesh, v_eps=v_eps, scales=own, spec=spec,
                                    row_mask=mask)
        multipliers, hessian, convex = None, {}, False
        if DUAL_START and after is not None and "multipliers" in after.details:
            multipliers = transfer_multipliers(after.details["row_mask"], after.details["multipliers"],
                                               problem.row_mask)
            if fine and EXACT_HESSIAN:
                convex = bool(spec.friction_uncertainty) or spec.payload_mass is not None
                hessian = CONVEX_HESSIAN_OPTIONS if convex else EXACT_HESSIAN_OPTIONS
            opts = {**(opts or {}), **DUAL_START_OPTIONS, **hessian}
        res = problem.solve(start, solver=solver, options=opts, progress=progress or None, label=label,
                            multipliers=multipliers, convex_hessian=convex)
        res.details["screened"] = screened
        res.details["row_mask"] = problem.row_mask
        if mask is not None:
            label += f" ({mask.mean():.0%} of path rows)"
        logs.append(res.details.get("log", ""))
        T = res.trajectory.T
        solves.append({"stage": label, "N": N, "T": T, "iterations": res.iterations,
                       "hessian": "exact, convexified" if convex else (opts or {}).get("hessian_approximation",
                                                                                       "limited-memory"),
                       "solve_time": res.solve_time, "status": res.status, "converged": res.converged,
                       "path_time": res.details.get("path_time"), "scales": [float(v) for v in own]})
        say(f"{label}: N = {N}, T = {T:.4f} s (spacing {T / N * 1000:.2f} ms), "
            f"{res.iterations} iterations, {res.solve_time:.2f} s, {res.status}")
        return res

    h = spacing(mesh_ratio * guess.T)
    N = max(4, int(round(mesh_ratio * guess.T / h)))
    current = guess_on_mesh(guess, N)
    fine_options = options
    previous: Trajectory | None = None
    previous_out: SolveOutput | None = None  # the solve that gave ``previous``
    for level, factor in enumerate(coarse_levels):
        # Coarse stages: cheap iterations do the long way from the slow guess; each stage
        # starts from the previous one's solution, resampled exactly.
        cold = previous is None
        hc = factor * dt
        if not cold and hc < LEVEL_OVER_FINE * spacing(previous.T):
            continue  # a long plan: this level is hardly coarser than its own knots
        if cold:
            Nc = max(8, int(round(mesh_ratio * guess.T / hc)))
            start, opts = guess_on_mesh(guess, Nc), {"max_iter": COLD_MAX_ITER, **(options or {})}
        else:
            # Warm: only feeds the next stage, so it may stop earlier, on the near-active rows.
            Nc = max(8, int(round(previous.T / hc)))
            start = resample(previous, Nc)
            opts = {**COARSE_OPTIONS, **(fine_options or {}), **(coarse_options or {})}
        label = f"coarse solve {level + 1} (h = {hc * 1000:.0f} ms)"
        if cold and spec.payload_mass is not None:
            # A range plan: first scaled by the guess and stopped at the first acceptable point,
            # within RANGE_COLD_MAX_ITER; if that fails, the cold stage as before.
            scaled = {**COARSE_OPTIONS, "max_iter": RANGE_COLD_MAX_ITER, **(options or {})}
            coarse = run(Nc, hc, start, scaled, label, scaled_start=True)
            if not coarse.converged:
                say(f"{label}: {coarse.status} scaled by the guess; again with the default scales")
                coarse = run(Nc, hc, start, opts, label)
        else:
            coarse = run(Nc, hc, start, opts, label, screened=coarse_screen and not cold, after=previous_out)
        if cold and not coarse.converged and not _usable_start(coarse):
            again = None
            retry = max(8, int(round(guess.T / hc)))
            if retry > Nc:
                # The cold mesh assumed that T halves; when it does not (strong actuators: the
                # guess is already near the optimum), its spacing is up to 2x hc and the stage
                # can fail (locally infeasible). Once more at hc on the guess's own duration,
                # instead of the cold fine solve below.
                again = (retry, hc, f"spacing {hc * 1000:.0f} ms on the guess")
            elif (spec.payload_mass is not None
                  and (mesh_ratio, factor) != (NOMINAL_STAGES[0], NOMINAL_STAGES[1][0])):
                # A range plan's cold stage over the guess's own duration failed: once more as
                # a nominal plan's (hoist_over 0.35-0.65 kg, SM: locally infeasible after 384
                # iterations on 160 ms over 25.9 s; converged in 316 on 80 ms over 12.95 s).
                ratio, hn = NOMINAL_STAGES[0], NOMINAL_STAGES[1][0] * dt
                again = (max(8, int(round(ratio * guess.T / hn))), hn,
                         f"spacing {hn * 1000:.0f} ms over {ratio:g} x the guess's duration")
            if again is not None:
                n, h_again, where = again
                say(f"{label}: {coarse.status}; again with N = {n} ({where})")
                coarse = run(n, h_again, guess_on_mesh(guess, n), opts, label)
        if not coarse.converged:
            if not (cold and _usable_start(coarse)):
                break
            say(f"coarse solve {level + 1} stopped at its iteration limit at a feasible point; "
                "the next stages start from there")
        previous, previous_out = coarse.trajectory, coarse
        fine_options = warm_options
    if previous is not None:
        h = spacing(previous.T)
        N = max(4, int(round(previous.T / h)))
        current = resample(previous, N)
        if h > dt:
            say(f"long plan (T ~ {previous.T:.1f} s > {max_intervals} x dt): knots {h * 1000:.1f} ms apart")
    else:
        fine_options = options
    warm = fine_options is not options
    out: SolveOutput | None = None
    fine_run: dict = {}  # the last fine solve's arguments of ``run``
    for attempt in range(max_remesh + 1):
        fine_run = dict(N=N, h=h, start=current, opts=fine_options, label=f"solve {attempt + 1}",
                        after=previous_out)
        out = run(**fine_run, screened=screen and warm, fine=True)
        T = out.trajectory.T
        actual, h = T / N, spacing(T)
        if not out.converged:
            break
        if abs(actual - h) <= remesh_tolerance * h or attempt == max_remesh:
            break
        N = max(4, int(round(T / h)))
        current, previous_out = resample(out.trajectory, N), out
        fine_options = warm_options
        warm = True
        say(f"re-mesh: knot spacing {actual * 1000:.2f} ms is more than "
            f"{remesh_tolerance:.0%} from {h * 1000:.1f} ms; N -> {N}")
    assert out is not None

    def check(candidate: Trajectory) -> RecheckReport:
        return recheck(scenario, model.value, candidate.t, candidate.flat, candidate.snap,
                       q_min_fraction=spec.q_min_fraction, friction_uncertainty=spec.friction_uncertainty,
                       payload_mass=spec.payload_mass, max_intervals=max_intervals)

    traj = out.trajectory
    report = check(traj)
    if out.converged and not report.passed and out.details.get("screened"):
        # A dropped row is violated: the fine solve moved away from the start it was screened
        # around. Solve it again from the same start, keeping also the rows near its solution.
        # (A solve from that solution itself, with more rows, did not settle: hoist_over
        # 0.35-0.65 kg, 3000 iterations with every row, >570 re-screened, sliding towards the
        # path around the wall's end; docs/PLANNING.md, "A screened fine solve that fails the
        # dense re-check".)
        # (run screens around the start again: the failed solve's own rows, plus ``keep``.)
        Nf, label = fine_run["N"], fine_run["label"]
        keep = screen_rows(evaluator, traj, Mesh(Nf, Nf * fine_run["h"]), **SCREENING)
        say(f"re-check failed on the screened problem ({', '.join(c.name for c in report.failures)}); "
            f"{label} again with the rows near its solution too")
        last = out
        out = run(**{**fine_run, "label": f"{label}, re-screened"}, screened=True, fine=True, keep=keep)
        traj = out.trajectory
        report = check(traj)
        if not (out.converged and report.passed):
            last = out if out.converged else last
            say("re-check failed again; solving again with every path row")
            out = run(len(last.trajectory.snap), spacing(last.trajectory.T), last.trajectory, warm_options,
                      "full solve", after=last, fine=True)
            traj = out.trajectory
            report = check(traj)
    success = bool(out.converged and report.passed)
    states, forces = knot_forces(scenario, model, traj, v_eps)
    iterations = int(sum(max(0, s["iterations"]) for s in solves))
    solve_time = float(sum(s["solve_time"] for s in solves))
    gt = np.linspace(0.0, guess.T, max(2, int(round(guess.T / dt)) + 1))
    gd = guess.derivatives(gt)
    extras = {
        "guess_t": gt,
        "guess_flat": gd[..., :4].reshape(len(gt), 12),
        "guess_waypoints": guess.waypoints,
        "v_eps": np.array(float(v_eps)),
        "iterations": np.array(iterations),
        "solver_status": np.array(out.status),
        "solver": np.array(solver),
        "recheck": np.array(report.to_json()),
        "versions": np.array(json.dumps(files.versions(), sort_keys=True)),
        "seed": np.array(int(seed)),
        "force_headroom": np.array(float(force_headroom)),
        "friction_uncertainty": np.array(float(spec.friction_uncertainty)),
        "solves": np.array(json.dumps(solves, sort_keys=True)),
        "max_intervals": np.array(int(max_intervals)),
    }
    if spec.payload_mass is not None:
        extras["payload_mass"] = np.array(spec.payload_mass, float)
    plan = files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces,
                   model=model.value, scenario=scenario_to_text(scenario), solve_time=solve_time,
                   success=success, extras=extras)
    return PlanResult(plan=plan, success=success, converged=out.converged, status=out.status,
                      recheck=report, iterations=iterations, solve_time=solve_time,
                      total_time=time.perf_counter() - t_start, guess=guess, solves=solves,
                      logs=logs)


__all__ = ["PlanResult", "path_spec", "plan_trajectory", "GuessFailed", "resample", "guess_on_mesh"]
