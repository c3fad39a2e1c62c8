"""How the retimer chooses the path rate (``simulate --retime``, :class:`~.retimer.Retimer`): one
options object, with the meaning and default of each field."""

from __future__ import annotations

import math
from dataclasses import dataclass

EVALUATE = ("bias", "friction")  # RetimeOptions.evaluate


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
            once, from ``t_next`` on (the references jump with it). A slow-down for a crane
            still behind its clock (``lag_on``, ``deviation_on``) while an earlier slow-down
            ramp is in progress is taken at once.
        at_once: where no ramp passes the re-check, change the rate at once instead of
            keeping it (faster to slow down, at the price of a jump of the references).
        lag_on: the path lag [s of base time] of the predicted payload behind the clock up to
            which the rate is not capped (:mod:`.path_lag`; infinite: never).
        lag_span: beyond ``lag_on``, the lag [s] over which the cap falls from 1 to ``rho_min``.
        lag_window: how far back along the path [s of base time] the payload is looked for.
        lag_distance: a payload within this distance [m] of the clock's point of the path has
            no lag (where the path moves slowly, at its start and end, a few millimetres of
            tracking error are tenths of a second of lag).
        deviation_on: the largest deviation [m] of x_t, y_t or L from the reference in effect
            up to which the rate is not capped (infinite: never).
        deviation_span: beyond ``deviation_on``, the deviation [m] over which the cap falls
            from 1 to ``rho_min``.
        hold: beyond ``deviation_on + deviation_span`` stop the clock: restart the path from
            standstill where the clock stands, its rate ramped from 0 to ``rho_min`` over
            ``hold_ramp``, at every call until the crane is back within it (a crane stuck
            on one axis: the others wait for it instead of carrying the payload off its path).
        hold_time: how long [s] a hold stands still before its ramp (renewed while the crane
            is still stuck, once less than ``min_hold`` of it is left).
        hold_ramp: the ramp from standstill [s].
        min_hold: a hold in effect with more than this [s] of standstill left is kept.
        max_standstill: after the clock has stood still this long [s] in all, a crane still
            stuck is stopped for good: the payload held at rest where it is on the path, the
            move abandoned (an axis whose friction the actuator cannot overcome there).
        jump_bias: with ``"bias"``, slow down at once where no ramp passes the re-check if
            some axis's bias exceeds this [N]: a model error that large cannot wait for a
            ramp (a time-optimal plan rides a force limit, and a ramp that slows it costs
            force, so it often fails there), while the smaller biases of a crane near its
            model are left to the ramps, whose smooth references do not disturb the swing
            (infinite: never, unless ``at_once``).
        return_ramps: where the rest of the plan run at the new rate would carry the trolley
            or the rope beyond its travel (x_t, y_t or L beyond its limits: a plan whose
            payload swings out past the end of the rail while the trolley stands at it), the
            slower rate holds only up to a ramp back to full speed, of one of these durations
            [s], that ends before the slower run would first leave the travel; the base plan
            runs through that stretch (:mod:`.travel_return`). Empty: no return (such a
            slow-down fails the re-check and the rate stays).
        return_margins: how far before that point [s of base time] the ramp back may end (the
            candidates; the one that starts latest and passes the re-check is taken).
    """

    rho_min: float = 0.1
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
    lag_on: float = 0.05
    lag_span: float = 0.2
    lag_window: float = 2.0
    lag_distance: float = 0.005
    deviation_on: float = 0.01
    deviation_span: float = 0.02
    hold: bool = True
    hold_time: float = 1.0
    hold_ramp: float = 1.0
    min_hold: float = 0.2
    max_standstill: float = 10.0
    return_ramps: tuple[float, ...] = (1.0, 2.0, 3.0)
    return_margins: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0)

    def __post_init__(self):
        if not 0.0 < self.rho_min <= 1.0:
            raise ValueError(f"rho_min must be in (0, 1], got {self.rho_min}")
        if not (self.max_step > 0.0 and self.grid > 0.0):
            raise ValueError("max_step and grid must be positive")
        if not (self.lag_span > 0.0 and self.deviation_span > 0.0 and self.lag_window > 0.0 and self.hold_ramp > 0.0
                and self.hold_time > 0.0 and self.min_hold >= 0.0 and self.max_standstill >= 0.0):
            raise ValueError("lag_span, deviation_span, lag_window, hold_time and hold_ramp must be positive, "
                             "min_hold and max_standstill non-negative")
        if not all(0.0 < w < math.inf for w in self.return_ramps) or not all(0.0 <= m < math.inf
                                                                             for m in self.return_margins):
            raise ValueError("return_ramps must be positive durations in s, return_margins non-negative, both finite")
        if not (self.lag_on >= 0.0 and self.deviation_on >= 0.0):
            raise ValueError("lag_on and deviation_on must be non-negative (infinite: off)")
        if self.evaluate not in EVALUATE:
            raise ValueError(f"evaluate must be one of {', '.join(EVALUATE)}, got {self.evaluate!r}")
