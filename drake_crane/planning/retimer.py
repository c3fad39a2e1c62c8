"""Path-velocity control in the closed loop (``simulate --retime HZ``): slow the plan down only
when, and only as much as, the crane needs.

A crane whose real friction differs from the model's needs a different force for the same
motion; on a time-optimal plan, which uses the whole force range, the PI then saturates, the
crane leaves the path and may hit an obstacle. The same path run slower needs less force
for its accelerations. :class:`Retimer` keeps the base plan's path and changes only its
speed: the payload follows r(tau(t)) with the path clock tau advancing at a rate rho
(0 < ``rho_min`` <= rho <= 1). A plan run at a constant rate rho from base time tau0,
r_new(t) = r(tau0 + rho t), is again an exact piecewise quartic with piecewise-constant snap:
knots (t_i - tau0) / rho, the k-th flat derivative times rho^k, the snap times rho^4
(:func:`retimed_plan`). Its payload path, the obstacles' clearance of the payload and the
goal are the base plan's; the trolley and the rope follow the slower motion (the rope hangs
more nearly vertical), so every retimed plan is dense re-checked before it is used.

At each replan tick (``replan(state, t_next)``) the retimer

1. advances the path clock to tau0, the base time the clock reaches at ``t_next`` at the
   rate in effect;
2. reads what the loop sees of the model's error: the PI's integrator force b per axis [N]
   (``set_force_bias``, which settles at the force the model is missing while the crane
   moves) or, with ``RetimeOptions.evaluate = "friction"``, the online estimate of each axis's
   dry-friction scale (``set_friction_scale``);
3. chooses the new rate: the largest rho on a grid of step ``grid`` within ``max_step`` of
   the present rate and within [``rho_min``, 1] for which the rest of the base plan from
   tau0, retimed by rho, needs forces within the limits on its dense samples: F_rho + b
   (each axis's bias b if it exceeds ``deadband``, with ``backoff`` added) or F_rho under the
   scaled friction. If no rate in the window suffices, the lowest one (the crane needs all
   the slowing it can get);
4. builds the plan exactly: the rate ramped in from the reference in effect over the first
   of ``transitions`` whose plan passes the dense re-check (:mod:`.rate_ramp`, no jump of
   the references; :func:`check_retimed`), or with ``at_once`` (or no transitions) the new
   rate at once (:func:`retimed_arrays`, the references jump; re-checked too), and returns
   it; it takes effect at ``t_next``. Where no ramp passes and the crane must slow down for
   a bias above ``jump_bias``, the new rate is taken at once too.
   When the rate stays (or the ramp in progress already goes there), or no plan passes the
   re-check, it returns None and the plan in effect stays (and with it the clock).

Why the integrator and not the friction estimate by default: the integrator shows the
missing force within a few tenths of a second of motion, in the direction the crane moves;
the estimate (``simulation/friction_estimate.py``) needs a fifth of a second of slip per
axis before it is used at all, and one scale per axis; the sweep measured the integrator
the better signal (docs/BENCHMARKS.md, "Path-velocity retiming in the loop").

Cost: the move takes longer by the time spent below rho = 1; on a crane whose friction
matches the model the bias stays within the deadband and the plan runs at full speed. A
call evaluates the flat map on the remaining samples once per candidate rate and re-checks
a plan per ramp tried: milliseconds, no solver.

Limits: the bias is the missing force in the crane's current direction of motion; a move
that reverses an axis later sees it applied with the same sign there. The retimer does not
correct the crane's deviation from the path (the PI does); it gives the PI the force to do so.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import files
from ..flatness import flat_map
from ..friction import DEFAULT_V_EPS, FrictionModel, friction_laws, scaled_dry_friction
from ..scenario import Scenario
from .mesh import Trajectory
from .planner import knot_forces
from .rate_ramp import RateRamp, ramp_trajectory
from .recheck import RecheckOptions, RecheckReport, dense_samples, recheck
from .replan_plans import plan_spec

EVALUATE = ("bias", "friction")  # RetimeOptions.evaluate
TOO_LATE = "too close to the end of the move for a rate ramp"  # the rate stays


@dataclass(frozen=True)
class RetimeOptions:
    """How the retimer chooses the path rate.

    Attributes:
        rho_min: the slowest rate of the path clock (0 < rho_min <= 1).
        max_step: the largest change of the rate per call (up or down).
        grid: the rates tried: multiples of this within the window.
        evaluate: what the forces are judged with: ``"bias"``, the planned force plus the
            PI's integrator force (``set_force_bias``); ``"friction"``, the force under the dry
            friction scaled by the online estimate (``set_friction_scale``).
        deadband: with ``"bias"``, an axis's bias [N] up to this is ignored (the integrator's
            force while the crane tracks the plan, not a model error); a larger one counts in full.
        backoff: with ``"bias"``, a margin [N] added to each counted bias, in its direction.
        sub: dense samples per knot interval of the rate search (the re-check samples 10).
        min_remaining: no retiming with less than this base time [s] left of the move.
        transitions: the new rate is ramped into over the first of these durations [s] whose
            plan passes the re-check (:mod:`.rate_ramp`): the retimed plan starts at the
            reference in effect (the payload's position and first three derivatives
            continuous, so the trolley's and the swing's references do not jump) and is the
            base path at the new rate from the ramp's end on; a short ramp costs force (about
            (change of rate) / duration^3), a long one reacts late. Empty: every change at
            once, from ``t_next`` on (the references jump with it).
        at_once: where no ramp passes the re-check, change the rate at once instead of
            keeping it (faster to slow down, at the price of a jump of the references).
        jump_bias: with ``"bias"``, slow down at once where no ramp passes the re-check if
            some axis's bias exceeds this [N]: a model error that large cannot wait for a
            ramp (a time-optimal plan rides a force limit, and a ramp that slows it costs
            force, so it often fails there), while the smaller biases of a crane near its
            model are left to the ramps, whose smooth references do not disturb the swing
            (infinite: never, unless ``at_once``).
    """

    rho_min: float = 0.5
    max_step: float = 0.5
    grid: float = 0.02
    evaluate: str = "bias"
    deadband: float = 0.3
    backoff: float = 0.2
    sub: int = 4
    min_remaining: float = 0.05
    transitions: tuple[float, ...] = (0.5, 1.0, 1.5)
    at_once: bool = False
    jump_bias: float = 2.0

    def __post_init__(self):
        if not 0.0 < self.rho_min <= 1.0:
            raise ValueError(f"rho_min must be in (0, 1], got {self.rho_min}")
        if not (self.max_step > 0.0 and self.grid > 0.0):
            raise ValueError("max_step and grid must be positive")
        if self.evaluate not in EVALUATE:
            raise ValueError(f"evaluate must be one of {', '.join(EVALUATE)}, got {self.evaluate!r}")


@dataclass(frozen=True)
class RetimeResult:
    """One call: ``status`` ``"retimed"`` (a new plan at rate ``rho``), ``"kept"`` (the rate
    stays, also when a ramp would not end before the move does), ``"failed"`` (no retimed plan
    passed the re-check: the plan in effect stays) or
    ``"ended"`` (the move is over); the call's instant ``t`` [s], the base time ``tau0`` [s]
    there, the rate ``rho`` in effect after the call, its CPU time [s] and why."""

    status: str
    t: float
    tau0: float
    rho: float
    cpu_time: float
    reason: str = ""

    @property
    def replanned(self) -> bool:
        return self.status == "retimed"


def retimed_arrays(plan: files.Plan, tau0: float, rho: float) -> Trajectory:
    """The rest of ``plan`` from its time ``tau0`` [s] run at the constant rate ``rho``:
    r_new(t) = r(tau0 + rho t), exactly (see the module docstring); the piece containing tau0
    is cut there."""
    t = np.asarray(plan.t, float)
    n = len(plan.snap)
    k = int(np.clip(np.searchsorted(t, tau0, side="right") - 1, 0, n - 1))
    if t[k + 1] - tau0 <= 1e-9 * max(1.0, t[-1]):  # tau0 on a knot (to rounding): start there
        k += 1
    if k >= n:
        raise ValueError(f"nothing left of the plan after {tau0} s (it ends at {t[-1]} s)")
    first = plan.derivatives_at(np.array(tau0))[:, :4] if tau0 > t[k] else plan.flat[k].reshape(3, 4)
    orders = rho ** np.arange(4)
    flat = np.vstack([first.reshape(12), plan.flat[k + 1:]]).reshape(-1, 3, 4) * orders
    times = np.concatenate([[0.0], (t[k + 1:] - tau0) / rho])
    return Trajectory(times, flat.reshape(-1, 12), plan.snap[k:] * rho ** 4)


def retimed_plan(scenario: Scenario, plan: files.Plan, tau0: float, rho: float,
                 v_eps: float | None = None) -> files.Plan:
    """:func:`retimed_arrays` as a :class:`~drake_crane.files.Plan`, its time 0 at base time
    ``tau0`` [s] (:func:`plan_of`)."""
    return plan_of(scenario, plan, retimed_arrays(plan, tau0, rho), v_eps)


def plan_of(scenario: Scenario, base: files.Plan, traj: Trajectory, v_eps: float | None = None) -> files.Plan:
    """A retimed trajectory of ``base`` as a plan: states and feedforward forces from the flat
    map of ``scenario``'s crane with the base's model, its start state in
    ``extras["initial_state"]``, the base's band and payload-mass range kept."""
    v_eps = float(base.extras.get("v_eps", DEFAULT_V_EPS)) if v_eps is None else v_eps
    states, forces = knot_forces(scenario, base.model, traj, v_eps)
    extras = {key: base.extras[key] for key in ("friction_uncertainty", "payload_mass", "force_headroom", "v_eps",
                                                "versions") if key in base.extras}
    extras["initial_state"] = states[0].copy()
    return files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces, model=base.model,
                      scenario=base.scenario, solve_time=0.0, success=True, extras=extras)


def check_retimed(scenario: Scenario, plan: files.Plan, longest: float) -> RecheckReport:
    """The dense re-check of a retimed plan (:func:`recheck`, with the band and payload-mass
    rows the plan records, from its own start state).

    The knot-spacing row is not the planner's here: a retimed mesh is the base plan's
    stretched by 1 / rho, its first piece cut where the clock stands, after a ramp's pieces: a
    mesh the planner never makes. What the re-check relies on is that no piece is long (it
    samples each piece at 10 points), so the row checks that every piece is at most
    ``longest`` [s] (the base's spacing over the slowest rate); every other row (forces
    within the model's limits, travel, rope, tension, clearance of the rope segment, goal at
    rest, knot continuity) is as the planner's re-check."""
    spec = plan_spec(plan, scenario)
    report = recheck(scenario, plan.model, plan.t, plan.flat, plan.snap, q_min_fraction=spec.q_min_fraction,
                     friction_uncertainty=spec.friction_uncertainty, payload_mass=spec.payload_mass,
                     max_intervals=len(plan.snap), initial_state=plan.states[0])
    h = np.diff(plan.t)
    dev = float(np.max(h) / longest - 1.0)
    rows = [c if c.name != "knot_spacing" else dataclasses.replace(
        c, ok=dev <= 1e-9, violation=dev, tolerance=1e-9, value=float(np.max(h)), bound=float(longest))
        for c in report.checks]
    return dataclasses.replace(report, checks=rows, passed=all(c.ok for c in rows))


def _why(report: RecheckReport) -> str:
    return "re-check failed: " + "; ".join(c.line().strip() for c in report.failures)


class Retimer:
    """The closed loop's replan callable that only retimes the base plan (module docstring).

    Args:
        scenario: the scenario the plan was made for (its crane and limits are the model).
        plan: the base plan; its time 0 is time 0 on the caller's clock.
        options: :class:`RetimeOptions`.
    """

    def __init__(self, scenario: Scenario, plan: files.Plan, options: RetimeOptions | None = None):
        self.scenario, self.base, self.options = scenario, plan, options or RetimeOptions()
        self.model = FrictionModel.parse(plan.model)
        self.v_eps = float(plan.extras.get("v_eps", DEFAULT_V_EPS))
        self._laws = friction_laws(scenario, self.model)
        self.lower, self.upper = scenario.limits.force_bounds()
        # The re-check's tolerance on the force limits [N] per axis.
        self.tolerance = RecheckOptions().rel_tol * np.maximum(np.abs(self.lower), np.abs(self.upper))
        self.clock = RateRamp(0.0, 0.0, 1.0, 1.0, 0.0)  # the path clock: s(t), s'(t)
        self.current, self.current_start = plan, 0.0  # the plan in effect and its time 0 [s]
        self.spacing = float(np.max(np.diff(plan.t)))  # the base's longest piece [s]
        self.force_bias = np.zeros(3)
        self.friction_scale = np.ones(3)
        self.results: list[RetimeResult] = []

    # -- what the loop hands over -----------------------------------------------------------
    @property
    def uses_force_bias(self) -> bool:
        """Whether the loop should hand over the PI's integrator force (``evaluate = "bias"``)."""
        return self.options.evaluate == "bias"

    @property
    def learns_friction(self) -> bool:
        """Whether the loop should estimate the dry friction (``evaluate = "friction"``)."""
        return self.options.evaluate == "friction"

    def set_force_bias(self, bias, t: float) -> None:
        """The PI's integrator force (3,) [N] at time ``t`` [s]."""
        self.force_bias = np.nan_to_num(np.asarray(bias, float).reshape(3))

    def set_friction_scale(self, scales, t: float) -> None:
        """The dry-friction scales (s_x, s_y, s_l) estimated at time ``t`` [s]."""
        self.friction_scale = np.asarray(scales, float).reshape(3).copy()
        self._laws = friction_laws(scaled_dry_friction(self.scenario, self.friction_scale), self.model)

    # -- counters ---------------------------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.results)

    @property
    def retimes(self) -> int:
        """Calls that returned a retimed plan."""
        return sum(r.replanned for r in self.results)

    @property
    def failures(self) -> int:
        """Calls whose retimed plan failed the re-check."""
        return sum(r.status == "failed" for r in self.results)

    @property
    def longest_extension(self) -> float:
        """How much longer [s] than the base plan the move lasts at worst (all of it at ``rho_min``)."""
        return self.base.duration * (1.0 / self.options.rho_min - 1.0)

    def tau_at(self, t: float) -> float:
        """The base plan's time the path clock shows at the caller's time ``t`` [s]."""
        return self.clock.at(t)[0]

    @property
    def rho(self) -> float:
        """The rate the path clock runs at (or ramps to)."""
        return self.clock.rho_to

    # -- one call ---------------------------------------------------------------------------
    def __call__(self, state: np.ndarray, t_next: float) -> files.Plan | None:
        """The base plan's rest retimed from ``t_next`` [s] on, or None to keep the plan in effect.
        (``state``, the crane's predicted state, is not used: the retimed plan continues the
        reference, not the crane.)"""
        cpu0 = time.process_time()
        t_next = float(t_next)
        tau0, rate = self.clock.at(t_next)
        plan, status, reason = None, "kept", ""
        if self.base.duration - tau0 < self.options.min_remaining:
            status, reason = "ended", "the move is over"
        else:
            rho = self.choose_rate(tau0, rate)
            if abs(rho - self.clock.rho_to) > 1e-12:
                plan, ramp, reason = self._retimed(t_next, tau0, rate, rho)
                if plan is not None:
                    status, self.clock, self.current, self.current_start = "retimed", ramp, plan, t_next
                else:
                    status = "kept" if reason == TOO_LATE else "failed"
        self.results.append(RetimeResult(status, t_next, tau0, self.rho, time.process_time() - cpu0, reason))
        return plan

    def _retimed(self, t_next: float, tau0: float, rate: float, rho: float):
        """(plan, its clock, "") of the rate change to ``rho`` at ``t_next`` [s] from base time
        ``tau0`` [s] at the clock's rate ``rate``: ramped over the first of ``transitions`` whose
        plan passes the re-check; at once without them (or, if none passes, with ``at_once`` or
        a slow-down for a bias above ``jump_bias``); (None, None, why) if no plan passes."""
        longest = self.spacing / self.options.rho_min
        start = self.current.derivatives_at(np.array(t_next - self.current_start))[:, :4]
        why = TOO_LATE
        for W in self.options.transitions:
            ramp = RateRamp(t_next, tau0, rate, rho, float(W))
            s_end = ramp.at(t_next + W)[0]
            if self.base.duration - s_end < self.options.min_remaining:
                break
            pieces = max(4, int(np.ceil(W / self.spacing - 1e-9)))
            traj = ramp_trajectory(self.base, ramp, start, pieces, retimed_arrays(self.base, s_end, rho))
            plan = plan_of(self.scenario, self.base, traj, self.v_eps)
            report = check_retimed(self.scenario, plan, longest)
            if report.passed:
                return plan, ramp, ""
            why = _why(report)
        if self.options.transitions and not (self.options.at_once or self._jump(rate, rho)):
            return None, None, why
        plan = plan_of(self.scenario, self.base, retimed_arrays(self.base, tau0, rho), self.v_eps)
        report = check_retimed(self.scenario, plan, longest)
        return (plan, RateRamp(t_next, tau0, rho, rho, 0.0), "") if report.passed else (None, None, _why(report))

    def _jump(self, rate: float, rho: float) -> bool:
        """Whether a slow-down from ``rate`` to ``rho`` that no ramp fits is made at once
        (``RetimeOptions.jump_bias``)."""
        opt = self.options
        return rho < rate and opt.evaluate == "bias" and float(np.max(np.abs(self.force_bias))) > opt.jump_bias

    def choose_rate(self, tau0: float, rate: float | None = None) -> float:
        """The largest rate on the grid within ``max_step`` of ``rate`` (default: the clock's)
        and within [``rho_min``, 1] whose retimed rest of the base plan from ``tau0`` needs
        forces within the limits (module docstring, step 3); the lowest of them if none does."""
        opt = self.options
        rate = self.rho if rate is None else float(rate)
        lo, hi = max(opt.rho_min, rate - opt.max_step), min(1.0, rate + opt.max_step)
        ks = np.arange(np.floor(hi / opt.grid + 1e-9), np.ceil(lo / opt.grid - 1e-9) - 1, -1)
        candidates = np.round(ks * opt.grid, 12) if len(ks) else np.array([lo])
        d = self._samples(tau0)
        margin = self._margin()
        for rho in candidates:
            if self.excess(d, rho, margin) <= 0.0:
                return float(rho)
        return float(candidates[-1])

    def _samples(self, tau0: float) -> np.ndarray:
        """The base plan's derivatives (M, 3, 5) on dense samples of its rest from ``tau0``."""
        traj = retimed_arrays(self.base, tau0, 1.0)
        _, _, d = dense_samples(traj.t, traj.flat, traj.snap, self.options.sub)
        return d.reshape(-1, 3, 5)

    def _margin(self) -> np.ndarray:
        """The force per axis [N] the retimed plan leaves on top of its own: with ``"bias"`` each
        axis's bias plus the backoff in its direction, where it exceeds the deadband (else none);
        none with ``"friction"``."""
        if self.options.evaluate != "bias":
            return np.zeros(3)
        b = self.force_bias
        return np.where(np.abs(b) > self.options.deadband, b + np.sign(b) * self.options.backoff, 0.0)

    def excess(self, d: np.ndarray, rho: float, margin: np.ndarray) -> float:
        """How far [N] the forces of the samples ``d`` (base time) run at ``rho``, plus ``margin``
        (3,), go beyond the limits at worst (the re-check's tolerance allowed; <= 0: within)."""
        scaled = d * rho ** np.arange(5)
        forces = flat_map(self.scenario.crane, self._laws, scaled, smooth=False).forces + margin
        beyond = np.maximum(forces - self.upper, self.lower - forces) - self.tolerance
        return float(np.max(beyond))
