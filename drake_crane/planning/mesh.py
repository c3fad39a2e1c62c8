"""The NLP's mesh and trajectory types (:class:`Mesh`, :class:`Trajectory`,
:class:`SolveOutput`), the knot spacing a plan of a given duration gets
(:func:`knot_spacing`), the normalized-time form of a trajectory, and the screening of the
path rows worth keeping near a reference trajectory (:func:`screen_rows`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .evaluator import PathEvaluator


# Most knot intervals of a plan: a plan longer than MAX_INTERVALS x planner.dt spreads this many
# intervals over its duration instead of taking dt (:func:`knot_spacing`). 600 x 10 ms = 6 s is
# above every shared nominal plan (2.6-5.0 s), so those keep dt; a slow range plan (hoist_over
# for 0.35-0.65 kg, T ~ 17 s) gets ~28 ms knots instead of 1,700 intervals of 10 ms.
MAX_INTERVALS = 600


def knot_spacing(dt: float, T: float, max_intervals: int = MAX_INTERVALS) -> float:
    """The knot spacing [s] a plan of duration ``T`` [s] is planned and re-checked on: the
    scenario's ``planner.dt``, or ``T / max_intervals`` when that is longer."""
    return max(float(dt), float(T) / int(max_intervals))


@dataclass
class Mesh:
    """N intervals over the reference duration T0 [s]."""

    N: int
    T0: float

    @property
    def h0(self) -> float:
        return self.T0 / self.N


@dataclass
class Trajectory:
    """A discrete flat trajectory in physical units: knots, flat states, snaps."""

    t: np.ndarray  # (N+1,) [s]
    flat: np.ndarray  # (N+1, 12) [x, x', x'', x''', y, ..., z''']
    snap: np.ndarray  # (N, 3) [m/s^4]

    @property
    def T(self) -> float:
        return float(self.t[-1])


@dataclass
class SolveOutput:
    trajectory: Trajectory
    converged: bool
    status: str
    iterations: int
    solve_time: float  # wall time of the solver call [s]
    cost: float
    details: dict = field(default_factory=dict)


def _normalize(traj: Trajectory, mesh: Mesh):
    """Normalized (Y (N+1,3,4), W (N,3), c) for a trajectory whose duration defines c."""
    c = traj.T / mesh.T0
    Y = traj.flat.reshape(-1, 3, 4) * (c ** np.arange(4.0))
    W = traj.snap * c ** 4
    return Y, W, c


def start_scales(traj: Trajectory, mesh: Mesh, scales: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Variable scales by derivative order (position, velocity, ..., snap; m, m/s, ...) for a
    solve that starts from ``traj`` on ``mesh``: order 0 as in ``scales``; orders 1-4 such
    that the start's largest normalized value of that order (all knots and axes) is
    ``targets`` (4,) in scaled units (as in ``scales`` where the start has none of it)."""
    Y, W, _ = _normalize(traj, mesh)
    largest = np.concatenate([np.abs(Y[..., 1:]).max(axis=(0, 1)), [np.abs(W).max()]])
    out = np.array(scales, dtype=float)
    moving = largest > 0.0
    out[1:][moving] = largest[moving] / np.asarray(targets, dtype=float)[moving]
    return out


def screen_rows(evaluator: PathEvaluator, traj: Trajectory, mesh: Mesh, *, window: int = 6,
                force_fraction: float = 0.5, limit_fraction: float = 0.25,
                clearance_distance: float = 0.06) -> np.ndarray:
    """(N, R) mask of the path rows worth keeping near a reference trajectory on ``mesh``.

    A row is kept if, within ``window`` intervals, its slack is below ``force_fraction`` (force
    rows) or ``limit_fraction`` (trolley/rope/tension rows) of the limit range, or the
    clearance is below margin + ``clearance_distance`` (obstacle rows). The caller re-checks
    the result densely; if a dropped row is violated, the fine stage is solved again with the
    rows near its solution kept too (planner).
    """
    Y, W, c = _normalize(traj, mesh)
    rows, _ = evaluator.evaluate(Y[:-1], W, np.full(mesh.N, c), mesh.h0, jacobian=False)
    lo, hi = evaluator.lower, evaluator.upper
    out = evaluator.row_output
    slack = np.minimum(rows - lo, hi - rows)
    rng = np.where(np.isfinite(hi - lo), hi - lo, np.nan)
    lim = evaluator.scenario.limits
    force_range = np.array([np.diff(lim.force_x)[0], np.diff(lim.force_y)[0], np.diff(lim.force_hoist)[0]])
    scale = np.ones_like(lo)
    thresh = np.ones_like(lo)
    for r, o in enumerate(out):
        if o < 6:
            scale[r], thresh[r] = force_range[o % 3], force_fraction
        elif o < 9:
            scale[r], thresh[r] = rng[r], limit_fraction
        elif o == 9:
            scale[r], thresh[r] = evaluator.scenario.crane.gravity, limit_fraction
        else:
            scale[r], thresh[r] = 1.0, clearance_distance
    near = slack / scale < thresh
    keep = near.copy()
    for s in range(1, window + 1):
        keep[s:] |= near[:-s]
        keep[:-s] |= near[s:]
    keep[0] = True  # the first interval keeps everything (its snap is free and forces jump)
    # Every interval keeps at least the row nearest its threshold: the program has one path
    # binding per interval (Drake adds none for zero rows, and the MUMPS path reads N).
    empty = ~keep.any(axis=1)
    if empty.any():
        excess = np.nan_to_num(slack / scale - thresh, nan=np.inf)
        keep[np.flatnonzero(empty), np.argmin(excess[empty], axis=1)] = True
    return keep
