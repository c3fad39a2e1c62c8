"""Slow down where there is room: a retimed rest that returns to full speed before the stretch
where a slower run would carry the trolley past its travel (``RetimeOptions.return_ramps``).

A plan run at a rate rho < 1 keeps its payload path, but the trolley runs under a payload
that swings less: the rope's angle follows the payload's acceleration, which the rate scales
by rho^2. Where a time-optimal plan lets the payload swing out beyond the end of the trolley's
travel while the trolley stands at that end (braking into a goal next to the end of the
rail), every slower run needs travel the crane does not have there, and the dense re-check
refuses it, however early in the move the slow-down is asked for. The slow-down is then
planned up to that stretch, and the base plan's own speed through it:

    the base plan at rho from base time s_a, then a rate ramp from rho back to 1
    (:mod:`.rate_ramp`) ending before the run at rho would first leave the travel (x_t,
    y_t or L beyond its limits, :func:`first_beyond_travel`), then the base plan itself,
    which is within the travel (:func:`returning_rest`).

Speeding up costs force, and a time-optimal plan has little to spare, so where the ramp lies
and how long it is matters: the retimer tries the ramps of ``RetimeOptions.return_ramps``
ending ``RetimeOptions.return_margins`` before that point, the one that starts latest first
(:func:`return_candidates`, the longest slow stretch), and takes the first whose ramp and
the base plan after it pass the dense re-check. It re-checks the whole plan as every
retimed plan and keeps the ramp's clock: the plan in effect returns to full speed as
scheduled unless a later call retimes it again.
"""

from __future__ import annotations

import numpy as np

from .. import files
from ..flatness import flat_map
from ..friction import FrictionLaws
from ..scenario import Scenario
from .mesh import Trajectory
from .rate_ramp import RateRamp, joined, ramp_trajectory, retimed_arrays

TRAVEL = (0, 2, 4)  # x_t, y_t, L in the plant state


def first_beyond_travel(scenario: Scenario, laws: FrictionLaws, taus: np.ndarray, d: np.ndarray,
                        rho: float) -> float | None:
    """The first of the base times ``taus`` (M,) [s] at which the base plan's derivatives
    ``d`` (M, 3, 5) there, run at the rate ``rho``, put x_t, y_t or L beyond the scenario's
    limits (the flat map of its crane with ``laws``); None if nowhere."""
    state = flat_map(scenario.crane, laws, d * rho ** np.arange(5), smooth=False).state
    lim = scenario.limits
    lo, hi = (np.array([lim.trolley_x[i], lim.trolley_y[i], lim.rope_length[i]]) for i in (0, 1))
    q = state[:, list(TRAVEL)]
    beyond = np.any((q > hi) | (q < lo), axis=1)
    return float(taus[int(np.argmax(beyond))]) if beyond.any() else None


def ramp_start(end: float, ramp: float, rho: float) -> float:
    """The base time [s] a ramp from ``rho`` to 1 over ``ramp`` [s] that ends at base time
    ``end`` [s] starts at (it covers (rho + 1) / 2 times its duration)."""
    return end - 0.5 * (rho + 1.0) * ramp


def return_candidates(limit: float, rho: float, ramps: tuple[float, ...],
                      margins: tuple[float, ...]) -> list[tuple[float, float]]:
    """(end [s of base time], duration [s]) of every return from ``rho`` to 1 over one of
    ``ramps`` [s] that ends one of ``margins`` [s of base time] before ``limit`` [s], the
    latest start first."""
    pairs = [(limit - margin, float(ramp)) for ramp in ramps for margin in margins]
    return sorted(pairs, key=lambda c: -ramp_start(c[0], c[1], rho))


def returning_rest(plan: files.Plan, s_from: float, rho: float, t_from: float, end: float, ramp: float,
                   spacing: float) -> tuple[Trajectory, RateRamp] | None:
    """The base ``plan`` from its time ``s_from`` [s] at the rate ``rho``, from the caller's time
    ``t_from`` [s] on, then ramped back to rate 1 over ``ramp`` [s] so that the ramp ends at
    base time ``end`` [s], then the base plan at rate 1 (module docstring): the trajectory
    (its time 0 at ``t_from``, pieces of the ramp at most ``spacing`` [s]) and the ramp's
    clock; None if the ramp would have to start before ``s_from``."""
    s_up = ramp_start(end, ramp, rho)
    if s_up < s_from - 1e-9 * max(1.0, plan.duration):
        return None
    clock = RateRamp(t_from + (s_up - s_from) / rho, s_up, rho, 1.0, ramp)
    start = plan.derivatives_at(np.array(s_up))[:, :4] * rho ** np.arange(4)
    up = ramp_trajectory(plan, clock, start, max(4, int(np.ceil(ramp / spacing - 1e-9))),
                         retimed_arrays(plan, end, 1.0))
    if s_up - s_from <= 1e-9 * max(1.0, plan.duration):  # the ramp starts at once
        return up, RateRamp(t_from, s_from, rho, 1.0, ramp)
    return joined(retimed_arrays(plan, s_from, rho, until=s_up), up), clock
