"""Axes held by dry friction at their force limit: ``metrics["force_limited"]``.

An axis whose actuator pushes toward its reference as hard as it can and still does not
move is held by more static dry friction than the actuator's limit: the PI cannot bring it
to the goal, however long it waits (its integrator is held at the limit by the
anti-windup). This names such axes from the logged signals, so a run that ends at rest
short of the goal says why.

Definitions (per axis x, y, hoist; at the logged samples; ``e = q_ref - q`` [m], forces
[N], times [s]):

* *pinned* at a sample: the applied force is within ``FORCE_TOL`` of the limit in the
  direction of the error (the upper limit for ``e > 0``, the lower for ``e < 0``: for the
  hoist, whose limits are both pulls, the weaker pull lets the rope out, the stronger one
  hauls it in) and ``|e| > ERROR_TOL``: the actuator pushes toward the reference as hard as
  it can;
* *still* at a sample: stuck (its stick mode), or slipping slower than ``STILL_SPEED`` (an
  axis whose static bound is a hair below its push slips on at a creep that gets it
  nowhere);
* a *stall*: a stretch of pinned samples that begins with the axis still and over which it
  moves at most ``HELD_TRAVEL``: stretches of samples still and pinned are joined while the
  samples between them are pinned and the whole moves at most that (the swing nudges a
  held axis in micro-slips of micrometres), and the last one reaches the run's end if the
  samples after it are pinned and it still moves at most that; its duration runs from its
  first sample to the sample after its last (or the run's end);
* ``held_at_end``: a stall reaches the run's end and lasts at least its last
  ``END_WINDOW``; ``since``: when that stall began (null unless held at the end);
* ``longest_stall``: the run's longest stall (a stall during the move is what leaves it
  short): ``start``, ``duration`` and the ``error`` at its last sample; null if none;
* ``error``, ``applied``, ``friction`` (the dry friction the plant applied, opposing the
  applied force when it holds the axis; null if not logged): at the last sample;
  ``limit``: the force limit in the direction of the last error;
* ``any``: an axis is held at the end; ``window``, ``error_tolerance``,
  ``force_tolerance``, ``travel_tolerance``, ``still_speed``: the constants above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = ("x", "y", "hoist")
END_WINDOW = 1.0  # [s] an axis stalled over the run's last second is held at the end
# 1 mm: an axis stuck closer than this to its reference is at the goal for the study
# (its ``GOAL_TOLERANCE``), half the simulator's default settling band.
ERROR_TOL = 1e-3  # [m]
# The saturation block clips to the limit exactly; 1 mN allows for rounding only.
FORCE_TOL = 1e-3  # [N]
# 0.1 mm: a held axis's micro-slips move it micrometres in a second, an axis that is still
# getting somewhere at its limit moves a millimetre or more (the sweep's runs).
HELD_TRAVEL = 1e-4  # [m]
STILL_SPEED = 1e-6  # [m/s] a thousandth of the creep speed of ``metrics["rest"]``


@dataclass(frozen=True)
class HeldTolerances:
    """The constants of the module docstring: ``window`` [s], ``error`` [m], ``force`` [N],
    ``travel`` [m], ``still_speed`` [m/s]."""

    window: float = END_WINDOW
    error: float = ERROR_TOL
    force: float = FORCE_TOL
    travel: float = HELD_TRAVEL
    still_speed: float = STILL_SPEED


def pinned(applied: np.ndarray, axis_error: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           tol: HeldTolerances = HeldTolerances()) -> np.ndarray:
    """(M, 3) bool: per sample and axis, the applied force [N] at the limit in the direction of
    the error [m], the error beyond ``tol.error`` (see the module docstring)."""
    applied, axis_error = np.asarray(applied, float), np.asarray(axis_error, float)
    at_upper = (axis_error > tol.error) & (applied >= np.asarray(upper, float) - tol.force)
    at_lower = (axis_error < -tol.error) & (applied <= np.asarray(lower, float) + tol.force)
    return at_upper | at_lower


def _stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample indices of each stretch of consecutive true samples."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist()))


def stalls(q: np.ndarray, at_limit: np.ndarray, still: np.ndarray, travel: float = HELD_TRAVEL
           ) -> list[tuple[int, int]]:
    """(first, last) sample indices of one axis's stalls (see the module docstring) from its
    positions ``q`` (M,) [m] and its pinned and still samples (M,) bool."""
    out: list[tuple[int, int]] = []
    for first, last in _stretches(at_limit & still):
        if out and at_limit[out[-1][0]:last + 1].all() and np.ptp(q[out[-1][0]:last + 1]) <= travel:
            out[-1] = (out[-1][0], last)
        else:
            out.append((first, last))
    if out and at_limit[out[-1][0]:].all() and np.ptp(q[out[-1][0]:]) <= travel:
        out[-1] = (out[-1][0], len(q) - 1)
    return out


def _axis_block(t: np.ndarray, q: np.ndarray, at_limit: np.ndarray, still: np.ndarray, error: np.ndarray,
                tol: HeldTolerances) -> dict:
    """``held_at_end``, ``since`` and ``longest_stall`` of one axis."""
    end = len(t) - 1
    found = stalls(q, at_limit, still, tol.travel)

    def duration(s):
        return float(t[min(s[1] + 1, end)] - t[s[0]])

    held = bool(found) and found[-1][1] == end and duration(found[-1]) >= tol.window - 1e-12
    longest = None
    if found:
        first, last = max(found, key=lambda s: (duration(s), -s[0]))  # the earliest of equals
        longest = {"start": float(t[first]), "duration": duration((first, last)), "error": float(error[last])}
    return {"held_at_end": held, "since": float(t[found[-1][0]]) if held else None, "longest_stall": longest}


def force_limited(t: np.ndarray, states: np.ndarray, applied: np.ndarray, axis_error: np.ndarray,
                  stuck: np.ndarray, lower: np.ndarray, upper: np.ndarray, friction: np.ndarray | None = None,
                  tol: HeldTolerances = HeldTolerances()) -> dict:
    """The ``force_limited`` metrics of one run (see the module docstring): ``t`` (M,) [s],
    the plant ``states`` (M, 10) (x_t, y_t, L and their velocities at columns 0-5),
    ``applied`` forces (M, 3) [N], ``axis_error`` q_ref - q (M, 3) [m], ``stuck`` (M, 3)
    bool (the stick modes), the force limits ``lower``/``upper`` (3,) [N] and the logged
    ``friction`` (M, 3) [N] (None: not logged)."""
    t, states = np.asarray(t, float), np.asarray(states, float)
    q, v = states[:, [0, 2, 4]], states[:, [1, 3, 5]]
    applied, axis_error = np.asarray(applied, float), np.asarray(axis_error, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    still = np.asarray(stuck, bool) | (np.abs(v) <= tol.still_speed)
    mask = pinned(applied, axis_error, lower, upper, tol)
    axes = {}
    for k, name in enumerate(AXES):
        e = float(axis_error[-1, k])
        axes[name] = {**_axis_block(t, q[:, k], mask[:, k], still[:, k], axis_error[:, k], tol),
                      "error": e, "applied": float(applied[-1, k]),
                      "limit": float(upper[k] if e >= 0.0 else lower[k]),
                      "friction": None if friction is None else float(np.asarray(friction)[-1, k])}
    return {"any": any(a["held_at_end"] for a in axes.values()), "window": tol.window,
            "error_tolerance": tol.error, "force_tolerance": tol.force, "travel_tolerance": tol.travel,
            "still_speed": tol.still_speed, "axes": axes}
