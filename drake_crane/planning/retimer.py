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
(:func:`~.retime_plans.retimed_plan`). Its payload path, the obstacles' clearance of the payload and the
goal are the base plan's; the trolley and the rope follow the slower motion (the rope hangs
more nearly vertical), so every retimed plan is dense re-checked before it is used.

At each replan tick (``replan(state, t_next)``) the retimer

1. advances the path clock to tau0, the base time the clock reaches at ``t_next`` at the
   rate in effect;
2. reads what the loop sees of the model's error: the PI's integrator force b per axis [N]
   (``set_force_bias``, which settles at the force the model is missing while the crane
   moves) or, with ``RetimeOptions.evaluate = "friction"``, the online estimate of each axis's
   dry-friction scale (``set_friction_scale``);
3. measures how far the crane is behind the clock (:mod:`.path_lag`): the path lag [s] of
   the predicted payload behind the clock's point of the path, and the largest deviation
   [m] of x_t, y_t or L from the reference in effect; each above its threshold
   (``lag_on``, ``deviation_on``) caps the rate, falling linearly to ``rho_min`` over its
   span (``lag_span``, ``deviation_span``); a deviation beyond its span stops the clock
   (``hold``): the path is restarted from standstill where the clock stands, the rate
   ramped from 0 back to ``rho_min``;
4. chooses the new rate: the largest rho, at most that cap, on a grid of step ``grid``
   within ``max_step`` of the present rate and within [``rho_min``, 1] for which the rest of the base plan from
   tau0, retimed by rho, needs forces within the limits on its dense samples: F_rho + b
   (each axis's bias b if it exceeds ``deadband``, with ``backoff`` added) or F_rho under the
   scaled friction. If no rate in the window suffices, the lowest one (the crane needs all
   the slowing it can get);
5. builds the plan exactly: the rate ramped in from the reference in effect over the first
   of ``transitions`` whose plan passes the dense re-check (:mod:`.rate_ramp`, no jump of
   the references; :func:`check_retimed`), or with ``at_once`` (or no transitions) the new
   rate at once (:func:`retimed_arrays`, the references jump; re-checked too), and returns
   it; it takes effect at ``t_next``. Where no ramp passes and the crane must slow down for
   a bias above ``jump_bias``, or for a crane behind its clock (a cap from step 3), the new
   rate is taken at once too; so is a slow-down for a crane still behind its clock while the
   slow-down ramp of an earlier call is in progress (a ramp lowers the rate by a few per
   cent in its first tenth of a second, so one started again at every call would hardly
   slow the path while the crane falls further behind). A plan that fails the re-check on
   the travel (x_t, y_t or L: the payload swings out past the end of the rail in the plan,
   and a slower run needs the trolley there) is made again with a return to full speed
   before that stretch (:mod:`.travel_return`, ``return_ramps``), the clock's return kept
   with it.
   When the rate stays (or the ramp in progress already goes there), or no plan passes the
   re-check, it returns None and the plan in effect stays (and with it the clock).

Why the integrator and not the friction estimate by default: the integrator shows the
missing force within a few tenths of a second of motion, in the direction the crane moves;
the estimate (``simulation/friction_estimate.py``) needs a fifth of a second of slip per
axis before it is used at all, and one scale per axis; the sweep measured the integrator
the better signal (docs/BENCHMARKS.md, "Path-velocity retiming in the loop").

Cost: the move takes longer by the time spent below rho = 1; on a crane whose friction
matches the model the bias stays within the deadband and the plan runs at full speed. A
call evaluates the flat map on the remaining samples for the rates it tries (a rate that goes
beyond the limits on the samples where the rate before went furthest beyond is refused on
those alone) and re-checks a plan per ramp tried: milliseconds, no solver.

Why the lag as well as the bias: where an axis's friction comes near its force limit the PI
saturates and its anti-windup caps the integrator, so the bias stops growing just when the
crane stops keeping up; the lag and the deviation then still grow, and the reference waits
for the crane (a path clock that follows the crane, as in path-velocity control). The
slowest rate ``rho_min`` (0.1) is low because a crane stuck on one axis must let the
others wait for it.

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
from .hold import held_trajectory, hold_clock, resting_point, still_trajectory
from .mesh import Trajectory
from .path_lag import PathLag, axis_deviation, rate_cap
from .rate_ramp import RateRamp, ramp_trajectory, retimed_arrays
from .recheck import RecheckOptions, RecheckReport, dense_samples
from .retime_options import RetimeOptions
from .retime_plans import check_retimed, plan_of
from .travel_return import first_beyond_travel, ramp_start, return_candidates, returning_rest

TOO_LATE = "too close to the end of the move for a rate ramp"  # the rate stays
TRAVEL_ROWS = ("trolley_x", "trolley_y", "rope_length")  # the re-check's rows of the crane's travel
# The rate search tries each rate first on this many samples where the rate before went
# furthest beyond the limits: beyond there is beyond (the flat map of all the samples not needed).
WORST = 32
STOPPED = "an axis has not followed its reference for max_standstill: the move is stopped on its path"


@dataclass(frozen=True)
class RetimeResult:
    """One call: ``status`` ``"retimed"`` (a new plan at rate ``rho``, or a hold), ``"kept"``
    (the rate stays, also when a ramp would not end before the move does), ``"failed"`` (no
    retimed plan passed the re-check: the plan in effect stays), ``"stopped"`` (the move is
    abandoned for a stuck axis: the plan holds the payload where it is) or ``"ended"`` (the
    move is over, or was stopped); the call's instant ``t`` [s], the base time ``tau0`` [s]
    there, the rate ``rho`` in effect after the call, its CPU time [s], why, and what the
    predicted state showed: the path ``lag`` [s] and the axis ``deviation`` [m]."""

    status: str
    t: float
    tau0: float
    rho: float
    cpu_time: float
    reason: str = ""
    lag: float = 0.0
    deviation: float = 0.0

    @property
    def replanned(self) -> bool:
        """Whether the call returned a plan (a retimed one, or the stop)."""
        return self.status in ("retimed", "stopped")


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
        self.later: RateRamp | None = None  # the clock's return to full speed the plan in effect has ahead
        self._returns: dict[tuple[float, float], tuple[float, float] | None] = {}  # (rate, limit) -> return
        self.current, self.current_start = plan, 0.0  # the plan in effect and its time 0 [s]
        self.spacing = float(np.max(np.diff(plan.t)))  # the base's longest piece [s]
        self.path_lag = PathLag(plan, self.options.lag_window, self.options.lag_distance)
        self.standstill, self.stopped = 0.0, False  # [s] the clock stood still; the move abandoned
        self._last_call = 0.0
        self.lag, self.deviation = 0.0, 0.0  # what the last call's state showed [s], [m]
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

    @property
    def wants_sway_damping(self) -> bool:
        """Whether the run should damp the payload's sway (unless it sets its own gain): a drop
        of the path's rate leaves the payload swinging, and the slowed crane has the force."""
        return True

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
    def holds(self) -> int:
        """Calls that stopped the clock for a stuck axis (``RetimeOptions.hold``)."""
        return sum(r.replanned and r.reason == "hold" for r in self.results)

    @property
    def failures(self) -> int:
        """Calls whose retimed plan failed the re-check."""
        return sum(r.status == "failed" for r in self.results)

    @property
    def longest_extension(self) -> float:
        """How much longer [s] than the base plan the move lasts at worst (all of it at ``rho_min``)."""
        return self.base.duration * (1.0 / self.options.rho_min - 1.0)

    def summary(self) -> dict:
        """What the retiming did along a run, for the simulation's metrics (``metrics["retime"]``):
        calls, retimed plans, holds, the time [s] the clock stood still, when the move was
        stopped [s] (None: not), the slowest rate, the largest path lag [s] and axis
        deviation [m] seen, and re-check failures."""
        results = self.results
        stop = next((r.t for r in results if r.status == "stopped"), None)
        return {"calls": self.count, "retimes": self.retimes, "holds": self.holds,
                "standstill": float(self.standstill), "stopped_at": stop,
                "slowest_rate": float(min([r.rho for r in results] or [1.0])),
                "max_lag": float(max([r.lag for r in results] or [0.0])),
                "max_deviation": float(max([r.deviation for r in results] or [0.0])),
                "failures": self.failures}

    def tau_at(self, t: float) -> float:
        """The base plan's time the path clock shows at the caller's time ``t`` [s]."""
        return self._clock_at(t).at(t)[0]

    def _clock_at(self, t: float) -> RateRamp:
        """The part of the path clock that runs at the caller's time ``t`` [s]."""
        return self.later if self.later is not None and t >= self.later.start else self.clock

    @property
    def rho(self) -> float:
        """The rate the path clock runs at (or ramps to)."""
        return self.clock.rho_to

    # -- one call ---------------------------------------------------------------------------
    def __call__(self, state: np.ndarray, t_next: float) -> files.Plan | None:
        """The base plan's rest retimed from ``t_next`` [s] on, or None to keep the plan in effect.
        ``state`` (the crane's predicted state at ``t_next``) gives the path lag and the axis
        deviation; the retimed plan continues the reference, not the crane."""
        cpu0 = time.process_time()
        t_next = float(t_next)
        self.clock = self._clock_at(t_next)
        if self.later is self.clock:
            self.later = None
        tau0, rate = self.clock.at(t_next)
        self.measure(state, t_next, tau0)
        if self.holding(t_next):
            self.standstill += t_next - self._last_call
        self._last_call = t_next
        plan, status, reason = None, "kept", ""
        if self.stopped:
            status, reason = "ended", "the move was stopped"
        elif self.base.duration - tau0 < self.options.min_remaining:
            status, reason = "ended", "the move is over"
        elif self.stuck() and self.standstill >= self.options.max_standstill:
            plan, reason = self._stop(tau0), STOPPED
            status = "stopped" if plan is not None else "failed"
            if plan is not None:
                self.stopped, self.clock, self.later = True, RateRamp(t_next, tau0, 0.0, 0.0, 0.0), None
                self.current, self.current_start = plan, t_next
        else:
            held = (self.stuck() and rate <= self.options.rho_min + 1e-9  # slowest first, then a hold
                    and self.base.duration - tau0 > self.options.hold_ramp)
            if held and self.holding(t_next + self.options.min_hold):
                held, rho, reason = False, self.clock.rho_to, "holding"  # the hold in effect goes on
            else:
                rho = self.options.rho_min if held else self.choose_rate(tau0, rate)
            if held or abs(rho - self.clock.rho_to) > 1e-12:
                plan, ramp, later, reason = (self._held(t_next, tau0) if held
                                             else self._retimed(t_next, tau0, rate, rho))
                if plan is not None:
                    status, self.clock, self.later = "retimed", ramp, later
                    self.current, self.current_start = plan, t_next
                else:
                    status = "kept" if reason == TOO_LATE else "failed"
        self.results.append(RetimeResult(status, t_next, tau0, self.rho, time.process_time() - cpu0, reason,
                                         self.lag, self.deviation))
        return plan

    def _retimed(self, t_next: float, tau0: float, rate: float, rho: float):
        """(plan, its clock, its return to full speed or None, "") of the rate change to ``rho``
        at ``t_next`` [s] from base time ``tau0`` [s] at the clock's rate ``rate``: ramped over
        the first of ``transitions`` whose plan passes the re-check; at once without them (or,
        if none passes, with ``at_once`` or a slow-down for a bias above ``jump_bias``); the
        rest after the change as :meth:`_with_rest` makes it; (None, None, None, why) if no
        plan passes."""
        start = self.current.derivatives_at(np.array(t_next - self.current_start))[:, :4]
        why = TOO_LATE
        for W in () if self.stuck() or self._behind(t_next, rate, rho) else self.options.transitions:
            ramp = RateRamp(t_next, tau0, rate, rho, float(W))
            s_end = ramp.at(t_next + W)[0]
            if self.base.duration - s_end < self.options.min_remaining:
                break
            pieces = max(4, int(np.ceil(W / self.spacing - 1e-9)))
            plan, later, report = self._with_rest(lambda after: ramp_trajectory(self.base, ramp, start, pieces, after),
                                                  s_end, rho, t_next + W)
            if report.passed:
                return plan, ramp, later, ""
            why = _why(report)
        if self.options.transitions and not (self.options.at_once or self._jump(rate, rho) or self.stuck()):
            return None, None, None, why
        plan, later, report = self._with_rest(lambda after: after, tau0, rho, t_next)
        if not report.passed:
            return None, None, None, _why(report)
        return plan, RateRamp(t_next, tau0, rho, rho, 0.0), later, ""

    def _with_rest(self, head, s_from: float, rho: float, t_from: float):
        """(plan, the clock's return to full speed in it or None, its re-check) of the
        trajectory ``head(rest)`` [a function of the rest that follows it], the rest the base
        plan from its time ``s_from`` [s] at the rate ``rho`` from the caller's time ``t_from``
        [s] on. Where that plan fails the re-check on the travel (x_t, y_t or L), with
        ``return_ramps``, again with a rest at ``rho`` only up to a ramp back to full speed
        before the first point where the run at ``rho`` leaves the travel
        (:mod:`.travel_return`); the first plan and its report if that fails too, or finds no
        room."""
        plan, report = self._checked(head(retimed_arrays(self.base, s_from, rho)))
        if report.passed or rho >= 1.0 or not self.options.return_ramps or not any(
                c.name in TRAVEL_ROWS for c in report.failures):
            return plan, None, report
        taus, d = self._samples(s_from)
        limit = first_beyond_travel(self.scenario, self._laws, taus, d, rho)
        way = None if limit is None else self._return(rho, limit)
        back = None if way is None else returning_rest(self.base, s_from, rho, t_from, *way, self.spacing)
        if back is None:
            return plan, None, report
        returning, second = self._checked(head(back[0]))
        return (returning, back[1], second) if second.passed else (plan, None, report)

    def _checked(self, traj: Trajectory, scenario: Scenario | None = None) -> tuple[files.Plan, RecheckReport]:
        """``traj``, a retimed trajectory of the base plan, as a plan (:func:`~.retime_plans.plan_of`)
        and its dense re-check (:func:`~.retime_plans.check_retimed`: no piece longer than the
        base's longest over ``rho_min``) in ``scenario`` (default: the retimer's)."""
        scenario = scenario or self.scenario
        plan = plan_of(scenario, self.base, traj, self.v_eps)
        return plan, check_retimed(scenario, plan, self.spacing / self.options.rho_min)

    def _return(self, rho: float, limit: float) -> tuple[float, float] | None:
        """(end [s of base time], duration [s]) of the return from ``rho`` to full speed before
        base time ``limit`` [s] (:func:`~.travel_return.return_candidates`): the first whose
        ramp, from the base plan at ``rho``, and the base plan after it pass the re-check;
        None if none does (remembered per rate and limit: it does not depend on the call)."""
        key = (round(rho, 9), round(limit, 9))
        if key not in self._returns:
            opt = self.options
            self._returns[key] = None
            for end, ramp in return_candidates(limit, rho, opt.return_ramps, opt.return_margins):
                s_up = ramp_start(end, ramp, rho)
                if s_up < 0.0:
                    continue
                tail, _ = returning_rest(self.base, s_up, rho, 0.0, end, ramp, self.spacing)
                if self._checked(tail)[1].passed:
                    self._returns[key] = (end, ramp)
                    break
        return self._returns[key]

    def _behind(self, t: float, rate: float, rho: float) -> bool:
        """Whether the slow-down from ``rate`` to ``rho`` at ``t`` [s] is for a crane still behind
        its clock (a cap from the lag or the deviation) while the slow-down ramp of an earlier
        call is in progress: it is taken at once, as for a stuck axis. A ramp lowers the rate
        by a few per cent in its first tenth of a second, so one started again at every call
        while the crane stays behind would hardly slow the path at all."""
        c = self.clock
        ramping_down = c.duration > 0.0 and c.rho_to < c.rho_from and t < c.start + c.duration
        return ramping_down and rho < rate and self.cap() < 1.0

    def _jump(self, rate: float, rho: float) -> bool:
        """Whether a slow-down from ``rate`` to ``rho`` that no ramp fits is made at once
        (``RetimeOptions.jump_bias``, or a crane behind its clock)."""
        opt = self.options
        big_bias = opt.evaluate == "bias" and float(np.max(np.abs(self.force_bias))) > opt.jump_bias
        return rho < rate and (big_bias or self.cap() < 1.0)

    def stuck(self) -> bool:
        """Whether the last measured axis deviation is beyond ``deviation_on + deviation_span``
        (``RetimeOptions.hold``): an axis the crane cannot move along its reference."""
        opt = self.options
        return opt.hold and self.deviation > opt.deviation_on + opt.deviation_span

    def holding(self, t: float) -> bool:
        """Whether the clock stands still at ``t`` [s] (a hold in effect, before its ramp)."""
        return self.clock.rho_from == 0.0 and t < self.clock.start

    def _held(self, t_next: float, tau0: float):
        """(plan, its clock, its return to full speed or None, "hold") of the path stopped at
        base time ``tau0`` [s] from ``t_next`` [s] for ``hold_time``, then ramped back to
        ``rho_min`` over ``hold_ramp`` (:mod:`.hold`), the rest as :meth:`_with_rest` makes it;
        re-checked; (None, None, None, why) if it fails."""
        opt = self.options
        clock = hold_clock(t_next, tau0, opt.rho_min, opt.hold_time, opt.hold_ramp)
        moving = clock.start + opt.hold_ramp  # the ramp's end: the base at rho_min from here

        def held(after):
            return held_trajectory(self.base, clock, t_next, self.spacing, after)

        plan, later, report = self._with_rest(held, clock.at(moving)[0], opt.rho_min, moving)
        return (plan, clock, later, "hold") if report.passed else (None, None, None, _why(report))

    def _stop(self, tau0: float) -> files.Plan | None:
        """The plan that ends the move where the clock stands, base time ``tau0`` [s]: the payload
        at rest at the path's point there for ``hold_time`` (re-checked with that point as its
        goal), or None if it fails."""
        start = resting_point(self.base, tau0)
        traj = still_trajectory(start, self.options.hold_time, self.spacing)
        here = dataclasses.replace(self.scenario, goal=[float(v) for v in start[:, 0]])
        plan, report = self._checked(traj, here)
        return plan if report.passed else None

    def measure(self, state: np.ndarray, t: float, tau0: float) -> None:
        """Record the path lag and the axis deviation of the predicted ``state`` at ``t`` [s],
        the clock at base time ``tau0`` [s] (:mod:`.path_lag`)."""
        opt = self.options
        self.lag = self.path_lag(state, tau0) if np.isfinite(opt.lag_on) else 0.0
        self.deviation = (axis_deviation(self.scenario, self._laws, self.current, t - self.current_start, state)
                          if np.isfinite(opt.deviation_on) else 0.0)

    def cap(self) -> float:
        """The rate the last measured lag and deviation allow (1: the crane keeps up)."""
        opt = self.options
        return min(rate_cap(self.lag, opt.lag_on, opt.lag_span, opt.rho_min),
                   rate_cap(self.deviation, opt.deviation_on, opt.deviation_span, opt.rho_min))

    def choose_rate(self, tau0: float, rate: float | None = None) -> float:
        """The largest rate on the grid within ``max_step`` of ``rate`` (default: the clock's)
        and within [``rho_min``, :meth:`cap`] whose retimed rest of the base plan from ``tau0``
        needs forces within the limits (module docstring, step 4); the lowest of them if none
        does."""
        opt = self.options
        rate = self.rho if rate is None else float(rate)
        top = max(opt.rho_min, np.floor(self.cap() / opt.grid + 1e-9) * opt.grid)
        lo, hi = max(opt.rho_min, min(rate - opt.max_step, top)), min(1.0, rate + opt.max_step, top)
        ks = np.arange(np.floor(hi / opt.grid + 1e-9), np.ceil(lo / opt.grid - 1e-9) - 1, -1)
        candidates = np.round(ks * opt.grid, 12) if len(ks) else np.array([lo])
        _, d = self._samples(tau0)
        margin = self._margin()
        worst = None  # the samples where the last rate tried went furthest beyond the limits
        for rho in candidates:
            if worst is not None and np.max(self.beyond(d[worst], rho, margin)) > 0.0:
                continue  # beyond on those samples already, so beyond on all of them
            beyond = self.beyond(d, rho, margin)
            if np.max(beyond) <= 0.0:
                return float(rho)
            worst = np.argpartition(beyond, -min(WORST, len(beyond)))[-WORST:]
        return float(candidates[-1])

    def _samples(self, tau0: float) -> tuple[np.ndarray, np.ndarray]:
        """(base times (M,) [s], the base plan's derivatives (M, 3, 5) there) on dense samples of
        its rest from ``tau0`` [s]."""
        traj = retimed_arrays(self.base, tau0, 1.0)
        times, _, d = dense_samples(traj.t, traj.flat, traj.snap, self.options.sub)
        return tau0 + times.reshape(-1), d.reshape(-1, 3, 5)

    def _margin(self) -> np.ndarray:
        """The force per axis [N] the retimed plan leaves on top of its own: with ``"bias"`` each
        axis's bias plus the backoff in its direction, where it exceeds the deadband (else none);
        none with ``"friction"``."""
        if self.options.evaluate != "bias":
            return np.zeros(3)
        b = self.force_bias
        return np.where(np.abs(b) > self.options.deadband, b + np.sign(b) * self.options.backoff, 0.0)

    def beyond(self, d: np.ndarray, rho: float, margin: np.ndarray) -> np.ndarray:
        """How far [N] the forces of the samples ``d`` (M, 3, 5; base time) run at ``rho``, plus
        ``margin`` (3,), go beyond the limits, per sample (M,) at its worst axis (the re-check's
        tolerance allowed; <= 0: within)."""
        scaled = d * rho ** np.arange(5)
        forces = flat_map(self.scenario.crane, self._laws, scaled, smooth=False).forces + margin
        return np.max(np.maximum(forces - self.upper, self.lower - forces) - self.tolerance, axis=-1)
