"""How far the crane falls behind its path clock: the signals that make the retimer slow down
for a crane that cannot keep up (``RetimeOptions.lag_on``, ``RetimeOptions.deviation_on``).

The integrator force the retimer reads (:mod:`.retimer`) says how much force the model
misses; it cannot say that the crane has stopped following. Where an axis's dry friction
comes near its force limit the PI saturates, the anti-windup caps its integrator, and the
axis lags while the others keep to their time: a trolley that trails while the hoist lowers
the payload on schedule sets it down on the obstacle the path was going round. Two
measurements of the predicted crane state see this directly:

- the **path lag** [s of base time]: how far back along the plan's payload path, within
  ``window`` seconds of the clock, the point nearest the payload lies (:class:`PathLag`); it
  grows when the whole crane trails its clock;
- the **axis deviation** [m]: the largest distance of the trolley's x_t, y_t or the rope's L
  from the reference of the plan in effect (:func:`axis_deviation`); it grows when one axis
  is stuck while the others move on, where the payload stays near some other point of its
  path and the lag does not show it.

Each becomes a cap on the path rate (:func:`rate_cap`): full speed up to its threshold, then
falling linearly to the slowest rate over its span, so that the reference waits for a crane
that is behind and the axes that can move keep to the path with the one that cannot.
"""

from __future__ import annotations

import numpy as np

from .. import files
from ..dynamics import payload_position_from_state
from ..flatness import flat_map
from ..friction import FrictionLaws
from ..scenario import Scenario

ACTUATED = (0, 2, 4)  # x_t, y_t, L in the plant state


class PathLag:
    """The path lag of a crane state against a base plan.

    Args:
        plan: the base plan (its payload path is sampled once, every ``step`` seconds).
        window: how far back [s of base time] from the clock the nearest point is looked for.
        distance: a payload within this distance [m] of the clock's point has no lag (where
            the path moves slowly, at its start and end, millimetres are tenths of a second).
        step: the sampling of the path [s]; the lag is resolved to it.
    """

    def __init__(self, plan: files.Plan, window: float, distance: float = 0.0, step: float = 0.01):
        self.window, self.distance = float(window), float(distance)
        self.taus = np.append(np.arange(0.0, plan.duration, step), plan.duration)
        self.path = plan.derivatives_at(self.taus)[:, :, 0]  # (N, 3) payload positions [m]

    def __call__(self, state: np.ndarray, tau: float) -> float:
        """The base time [s] by which the payload of ``state`` trails the clock at base time
        ``tau``: tau minus the base time in [tau - window, tau] whose planned payload position
        is nearest it (0 when the nearest is the clock's own)."""
        p = payload_position_from_state(np.asarray(state, float))
        near = (self.taus >= tau - self.window) & (self.taus <= tau)
        if not np.any(near):
            return 0.0
        taus, gaps = self.taus[near], np.linalg.norm(self.path[near] - p, axis=1)
        if gaps[-1] <= self.distance:
            return 0.0
        return float(tau - taus[np.argmin(gaps)])


def axis_deviation(scenario: Scenario, laws: FrictionLaws, plan: files.Plan, t: float, state: np.ndarray) -> float:
    """The largest distance [m] of x_t, y_t or L of ``state`` from their reference on ``plan``
    at its time ``t`` [s] (the reference states from the flat map of ``scenario``'s crane)."""
    reference = flat_map(scenario.crane, laws, plan.derivatives_at(np.array(float(t))), smooth=False).state
    return float(np.max(np.abs(reference[list(ACTUATED)] - np.asarray(state, float)[list(ACTUATED)])))


def rate_cap(signal: float, on: float, span: float, rho_min: float) -> float:
    """The path rate a signal allows: 1 up to ``on``, then falling linearly to ``rho_min`` at
    ``on + span`` and staying there."""
    if not np.isfinite(on) or signal <= on:
        return 1.0
    return float(max(rho_min, 1.0 - (signal - on) / span * (1.0 - rho_min)))
