"""A path clock that stands still: the plans of a retimer's hold and stop (``RetimeOptions.hold``).

Where one axis of the crane cannot follow its reference (its friction at the force limit),
the retimer stops the clock so that the other axes wait for it on the path. The payload's
reference then rests at the path's point where the clock stands, r(tau0), with every
derivative zero: pieces of zero snap, none longer than the base plan's longest (the dense
re-check samples each piece the same). A hold then restarts the clock from rest, its rate
ramped from 0 to the slowest rate (:mod:`.rate_ramp`), and ends on the base plan at that
rate; a stop rests there for good.

The reference's velocity jumps to zero at the start of a hold. The retimer only holds a
clock already at its slowest rate, so the jump is at most that rate times the plan's speed.
"""

from __future__ import annotations

import numpy as np

from .. import files
from .mesh import Trajectory
from .rate_ramp import RateRamp, joined, ramp_trajectory


def resting_point(plan: files.Plan, tau: float) -> np.ndarray:
    """The flat state (3, 4) at rest at ``plan``'s payload position at its time ``tau`` [s]."""
    return plan.derivatives_at(np.array(float(tau)))[:, :4] * np.array([1.0, 0.0, 0.0, 0.0])


def still_trajectory(start: np.ndarray, duration: float, spacing: float) -> Trajectory:
    """The payload at rest at the flat state ``start`` (3, 4) for ``duration`` [s], in pieces of
    at most ``spacing`` [s]."""
    pieces = max(1, int(np.ceil(duration / spacing - 1e-9)))
    return Trajectory(np.linspace(0.0, duration, pieces + 1), np.tile(start.reshape(12), (pieces + 1, 1)),
                      np.zeros((pieces, 3)))


def held_trajectory(base: files.Plan, clock: RateRamp, t_start: float, spacing: float,
                    after: Trajectory) -> Trajectory:
    """The hold from the caller's time ``t_start`` [s] on its ``clock`` (:func:`hold_clock`): at
    rest at ``base``'s point ``clock.tau`` until ``clock.start``, then the rate ramped from 0 to
    ``clock.rho_to`` over ``clock.duration``, ending on ``after`` (the base from the ramp's end at
    that rate: :func:`~.rate_ramp.retimed_arrays`), in pieces of at most ``spacing`` [s]."""
    start, still = resting_point(base, clock.tau), clock.start - t_start
    moving = ramp_trajectory(base, clock, start, max(4, int(np.ceil(clock.duration / spacing - 1e-9))), after)
    return joined(still_trajectory(start, still, spacing), moving)


def hold_clock(t_start: float, tau: float, rho: float, still: float, ramp: float) -> RateRamp:
    """The clock of a hold: at ``tau`` [s] from ``t_start`` to ``t_start + still`` [s], then
    ramping from 0 to ``rho`` over ``ramp`` [s]."""
    return RateRamp(t_start + still, tau, 0.0, rho, ramp)
