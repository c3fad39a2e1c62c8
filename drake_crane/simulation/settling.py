"""Settling in crane terms: the time from which the payload stays within a tolerance band
around the goal, and its swing within the same band, to the end of the simulated window.

A crane engineer states settling as "within +-tol of the goal, and staying there, by time
t_s" (a port-crane tender: +-50 mm within 5 s of a full-speed stop), not as exact rest: a PI
against stiction hunts its last fraction of a millimetre by design (the paper's stop time
and the ``rest`` diagnosis of :mod:`.metrics` stay beside this, unchanged).

Definitions (lengths in m, times in s, at the output samples):

* position: ``|p - goal|``, the payload's distance from the goal;
* swing: ``|p - [x_t, y_t, -L]|``, the payload's distance from the rest point below the
  trolley (the residual swing);
* ``position_time`` / ``swing_time``: the first sample from which that distance is at most
  the tolerance at every later sample (null if the last sample is outside);
* ``time`` = the later of the two (null if either is), ``after_plan`` = ``time`` - T.
"""

from __future__ import annotations

import numpy as np

# 2 mm: a fifth of the 10 mm safety margin the shared scenarios plan with (a settled payload
# keeps most of its clearance), 0.4 % of the lab crane's 0.5 m travel, and four times the
# residue a PI against stiction leaves while it creeps its last fraction of a millimetre.
DEFAULT_SETTLE_TOL = 0.002  # [m]


def settle_time(t: np.ndarray, distance: np.ndarray, tolerance: float) -> float | None:
    """The first sample time [s] from which ``distance`` <= ``tolerance`` at every later
    sample (None if the last sample is outside)."""
    outside = np.asarray(distance) > tolerance
    if outside[-1]:
        return None
    if not outside.any():
        return float(t[0])
    return float(t[np.flatnonzero(outside)[-1] + 1])


def settling(t: np.ndarray, states: np.ndarray, payload: np.ndarray, goal, plan_duration: float,
             tolerance: float = DEFAULT_SETTLE_TOL) -> dict:
    """The ``settling`` metrics of one run (see the module docstring)."""
    t = np.asarray(t, float)
    below = np.column_stack([states[:, 0], states[:, 2], -states[:, 4]])
    position = np.linalg.norm(payload - np.asarray(goal, float), axis=1)
    swing = np.linalg.norm(payload - below, axis=1)
    t_position = settle_time(t, position, tolerance)
    t_swing = settle_time(t, swing, tolerance)
    time = None if t_position is None or t_swing is None else max(t_position, t_swing)
    return {
        "tolerance": float(tolerance),
        "settled": time is not None,
        "time": time,
        "after_plan": None if time is None else time - float(plan_duration),
        "position_time": t_position,
        "swing_time": t_swing,
        "final_goal_distance": float(position[-1]),
        "final_swing": float(swing[-1]),
        "window_end": float(t[-1]),
    }
