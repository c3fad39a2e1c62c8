"""The axis-aligned box: everything the planner, the simulator and the viewer need of it.

Parameters ``prm`` (6,) = lower corner (x, y, z), upper corner (x, y, z) [m]. The paper's
point-box distance d_ji is :func:`point_distance`; the NLP's rope row is the exact segment
distance :func:`segment_closest` (closed form) with its envelope-theorem gradient, compiled
in :func:`nb_segment` and :func:`nb_point`; the re-check uses the golden-section
:func:`segment_distance` (compiled, the steps of :func:`~.base.golden_segment`). Units: metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import kernels
from .base import GOLDEN, check_range

NAME = "box"
REQUIRED = ("x", "y", "z")


@dataclass
class Box:
    """An axis-aligned obstacle box [m] (``shape: box``, the default).

    Attributes:
        name: Optional, unique among the obstacles; used in messages and the viewer.
        shape: ``"box"``.
        x: ``[min, max]`` of the box in x [m].
        y: ``[min, max]`` in y [m].
        z: ``[min, max]`` in z [m] (z < 0: below the trolley plane).
    """

    name: str = ""
    shape: str = NAME
    x: list[float] = field(default_factory=list)  # [min, max]
    y: list[float] = field(default_factory=list)  # [min, max]
    z: list[float] = field(default_factory=list)  # [min, max]


SCHEMA = Box


def check(box: Box, label: str, source: str) -> None:
    """Each of x, y, z a [min, max] pair (:class:`~drake_crane.errors.ScenarioError`)."""
    for axis in ("x", "y", "z"):
        check_range(getattr(box, axis), f"{label}.{axis}", source)


def params(box: Box) -> np.ndarray:
    """(6,) lower and upper corner [m]."""
    return np.array([box.x[0], box.y[0], box.z[0], box.x[1], box.y[1], box.z[1]], dtype=float)


def bounds(prm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (3,) of the box."""
    return np.asarray(prm[:3], float), np.asarray(prm[3:], float)


# -- numpy ---------------------------------------------------------------------------------
def point_distance(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from points (..., 3) to the box; 0 inside (paper's d_ji)."""
    lo, hi = bounds(prm)
    p = np.asarray(points, dtype=float)
    d = np.maximum(0.0, np.maximum(lo - p, p - hi))
    return np.linalg.norm(d, axis=-1)


def signed_distance(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points (..., 3): positive outside, minus the penetration depth
    inside. Written per coordinate (no reductions over the short last axis)."""
    lo, hi = bounds(prm)
    p = np.asarray(points, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    dx = np.maximum(lo[0] - x, x - hi[0])  # per axis: > 0 outside that slab
    dy = np.maximum(lo[1] - y, y - hi[1])
    dz = np.maximum(lo[2] - z, z - hi[2])
    worst = np.maximum(np.maximum(dx, dy), dz)
    ox, oy, oz = np.maximum(dx, 0.0), np.maximum(dy, 0.0), np.maximum(dz, 0.0)
    outside = np.sqrt(ox * ox + oy * oy + oz * oz)
    return np.where(worst > 0.0, outside, worst)


def closest_point(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """The box's point (..., 3) nearest each point (the point itself inside)."""
    lo, hi = bounds(prm)
    return np.clip(points, lo, hi)


def segment_distance(a: np.ndarray, b: np.ndarray, prm: np.ndarray,
                     iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from segments a->b (..., 3) to the box and s* (golden section):
    :func:`~.base.golden_segment` over :func:`point_distance`, compiled (:func:`_nb_golden`),
    to the same bits."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    shape = a.shape[:-1]
    dist, s = np.empty(shape), np.empty(shape)
    _nb_golden(np.ascontiguousarray(a).reshape(-1, 3), np.ascontiguousarray(b).reshape(-1, 3),
               np.ascontiguousarray(prm, dtype=float), int(iterations), dist.reshape(-1), s.reshape(-1))
    return dist, s


def segment_closest(a: np.ndarray, b: np.ndarray, prm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from segments a->b (..., 3) to the box and the closest parameter s*.

    The squared distance is convex and piecewise quadratic in s, with breakpoints where a
    coordinate crosses a box face; minimizing each piece in closed form gives the minimum.
    """
    lo, hi = bounds(prm)
    e = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = np.concatenate([(lo - a) / e, (hi - a) / e], axis=-1)  # (..., 6)
    cross = np.where(np.isfinite(cross), np.clip(cross, 0.0, 1.0), 0.0)
    knots = np.sort(np.concatenate([np.zeros(a.shape[:-1] + (1,)), cross,
                                    np.ones(a.shape[:-1] + (1,))], axis=-1), axis=-1)  # (..., 8)
    s0, s1 = knots[..., :-1], knots[..., 1:]  # 7 pieces
    mid = 0.5 * (s0 + s1)
    pm = a[..., None, :] + mid[..., None] * e[..., None, :]  # (..., 7, 3)
    below = pm < lo
    above = pm > hi
    target = np.where(below, lo, np.where(above, hi, 0.0))
    active = below | above
    r0 = np.where(active, a[..., None, :] - target, 0.0)
    ev = np.where(active, e[..., None, :], 0.0)
    A = np.sum(ev * ev, axis=-1)
    B = np.sum(ev * r0, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_opt = np.where(A > 0, -B / A, s0)
    s_opt = np.clip(s_opt, s0, s1)
    cand = np.concatenate([s_opt, s0[..., :1], s1[..., -1:]], axis=-1)  # (..., 9)
    pc = a[..., None, :] + cand[..., None] * e[..., None, :]
    q = np.clip(pc, lo, hi)
    dist = np.linalg.norm(pc - q, axis=-1)
    k = np.argmin(dist, axis=-1)
    return np.take_along_axis(dist, k[..., None], -1)[..., 0], np.take_along_axis(cand, k[..., None], -1)[..., 0]


def hanging_distance(points: np.ndarray, prm: np.ndarray, payload_only: bool = False) -> np.ndarray:
    """Distance [m] of payload points (..., 3) and the vertical rope above them (to z = 0)."""
    p = np.asarray(points, dtype=float)
    if payload_only:
        return point_distance(p, prm)
    lo, hi = bounds(prm)
    # The vertical segment's distance in closed form: horizontal offset and the vertical gap
    # between [z_p, 0] and [z_lo, z_hi].
    dxy = np.maximum(0.0, np.maximum(lo[:2] - p[..., :2], p[..., :2] - hi[:2]))
    gap = np.maximum(0.0, np.maximum(lo[2] - 0.0, p[..., 2] - hi[2]))
    return np.minimum(np.sqrt(np.sum(dxy * dxy, axis=-1) + gap * gap), point_distance(p, prm))


# -- the reachability check's top slice ----------------------------------------------------
def vertical_gap(prm: np.ndarray, z_top: float) -> float:
    """Vertical gap [m] between the box and the hanging rope [z_top, 0]."""
    return max(0.0, float(prm[2]), z_top - float(prm[5]))


def slice_clearance(x: np.ndarray, y: np.ndarray, z_top: float, prm: np.ndarray) -> np.ndarray:
    """(nx, ny) clearance [m] of the hanging rope [z_top, 0] at the grid (x, y) to the box."""
    dx = np.maximum(0.0, np.maximum(prm[0] - x, x - prm[3]))
    dy = np.maximum(0.0, np.maximum(prm[1] - y, y - prm[4]))
    gz = vertical_gap(prm, z_top)
    return np.sqrt(np.add.outer(dx * dx + gz * gz, dy * dy))


def footprint_distance(xy: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Horizontal distance [m] of points (..., 2) to the box's footprint."""
    d = np.maximum(0.0, np.maximum(prm[:2] - xy, xy - prm[3:5]))
    return np.hypot(d[..., 0], d[..., 1])


def footprint_boundary(prm: np.ndarray, count: int) -> np.ndarray:
    """``count`` points (count, 2) on the footprint's boundary (the corners among them)."""
    t = np.linspace(0.0, 4.0, count, endpoint=False)
    corners = np.array([[prm[0], prm[1]], [prm[3], prm[1]], [prm[3], prm[4]], [prm[0], prm[4]], [prm[0], prm[1]]])
    k = np.minimum(t.astype(int), 3)
    f = (t - k)[:, None]
    return np.vstack([(1.0 - f) * corners[k] + f * corners[k + 1], corners[:4]])


def footprint_gap(prm_a: np.ndarray, prm_b: np.ndarray) -> float:
    """Horizontal gap [m] between two boxes' footprints (0 if they overlap)."""
    dx = max(0.0, prm_a[0] - prm_b[3], prm_b[0] - prm_a[3])
    dy = max(0.0, prm_a[1] - prm_b[4], prm_b[1] - prm_a[4])
    return math.hypot(dx, dy)


# -- compiled (the signatures of :mod:`.kernels`) --------------------------------------------
@njit(kernels.POINT, cache=True)
def nb_point(pt, prm, n):
    """Distance from a point to the box; n (3,) receives the outward unit normal (0 inside)."""
    d2 = 0.0
    for i in range(3):
        q = min(prm[3 + i], max(prm[i], pt[i]))
        n[i] = pt[i] - q
        d2 += n[i] * n[i]
    d = math.sqrt(d2)
    for i in range(3):
        n[i] = n[i] / d if d > 0.0 else 0.0
    return d


@njit(kernels.SEGMENT, cache=True)
def nb_segment(a, b, prm):
    """Exact distance from the segment a->b to the box and s* (:func:`segment_closest` on
    scalars: the minimum of the convex piecewise quadratic)."""
    e = b - a
    knots = np.empty(8)
    knots[0] = 0.0
    knots[7] = 1.0
    for i in range(3):
        for j in range(2):
            bound = prm[3 * j + i]
            x = (bound - a[i]) / e[i] if e[i] != 0.0 else 0.0
            if not math.isfinite(x):
                x = 0.0
            knots[1 + 2 * i + j] = min(1.0, max(0.0, x))
    knots.sort()
    best_d, best_s = np.inf, 0.0
    for piece in range(9):
        if piece < 7:
            s0, s1 = knots[piece], knots[piece + 1]
            mid = 0.5 * (s0 + s1)
            A = 0.0
            B = 0.0
            for i in range(3):
                pm = a[i] + mid * e[i]
                if pm < prm[i] or pm > prm[3 + i]:
                    target = prm[i] if pm < prm[i] else prm[3 + i]
                    A += e[i] * e[i]
                    B += e[i] * (a[i] - target)
            s = -B / A if A > 0.0 else s0
            s = min(s1, max(s0, s))
        else:
            s = knots[0] if piece == 7 else knots[7]
        d2 = 0.0
        for i in range(3):
            pc = a[i] + s * e[i]
            q = min(prm[3 + i], max(prm[i], pc))
            d2 += (pc - q) * (pc - q)
        d = math.sqrt(d2)
        if d < best_d:
            best_d, best_s = d, s
    return best_d, best_s


@njit(kernels.POINT_HESSIAN, cache=True)
def nb_point_hessian(p, prm, n, d, H):
    """d2 d / dp2 = (P - n n^T) / d, P the axes along which p is outside the box."""
    for i in range(3):
        outside = p[i] < prm[i] or p[i] > prm[3 + i]
        for j in range(3):
            H[i, j] = ((1.0 if (i == j and outside) else 0.0) - n[i] * n[j]) / d


@njit(kernels.HANGING, cache=True)
def nb_hanging(x, y, z, prm, payload_only):
    """Distance of the payload point and the vertical rope above it (:func:`hanging_distance`
    on scalars; the payload is on the rope, so one distance covers both)."""
    dx = max(0.0, max(prm[0] - x, x - prm[3]))
    dy = max(0.0, max(prm[1] - y, y - prm[4]))
    if payload_only:
        dz = max(0.0, max(prm[2] - z, z - prm[5]))
    else:
        dz = max(0.0, max(prm[2], z - prm[5]))
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(kernels.SIGNED, cache=True)
def nb_signed(x, y, z, prm):
    """:func:`signed_distance` of one point, the same operations."""
    dx = max(prm[0] - x, x - prm[3])
    dy = max(prm[1] - y, y - prm[4])
    dz = max(prm[2] - z, z - prm[5])
    worst = max(max(dx, dy), dz)
    if worst > 0.0:
        ox, oy, oz = max(dx, 0.0), max(dy, 0.0), max(dz, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz)
    return worst


@njit(cache=True, inline="always")
def _np_max(x, y):
    """np.maximum of two floats (NaN if either is)."""
    if x != x or y != y:
        return math.nan
    return x if x >= y else y


@njit(cache=True, inline="always")
def _golden_point(ax, ay, az, ex, ey, ez, s, prm):
    """:func:`point_distance` of the point a + s e, its operations in numpy's order."""
    px, py, pz = ax + s * ex, ay + s * ey, az + s * ez
    dx = _np_max(0.0, _np_max(prm[0] - px, px - prm[3]))
    dy = _np_max(0.0, _np_max(prm[1] - py, py - prm[4]))
    dz = _np_max(0.0, _np_max(prm[2] - pz, pz - prm[5]))
    return math.sqrt((dx * dx + dy * dy) + dz * dz)


@njit(cache=True)
def _nb_golden(a, b, prm, iterations, dist, s_best):
    """:func:`~.base.golden_segment` of :func:`point_distance` for the segments a[k] -> b[k]
    (M, 3), into ``dist`` and ``s_best`` (M,): the same steps on scalars, every segment's
    bracket advanced together (one loop over the segments per step, which vectorises)."""
    m = a.shape[0]
    left, right = np.zeros(m), np.ones(m)
    ax, ay, az = a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy()
    ex, ey, ez = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1], b[:, 2] - a[:, 2]
    for _ in range(iterations):
        for k in range(m):
            lo, hi = left[k], right[k]
            s1 = hi - GOLDEN * (hi - lo)
            s2 = lo + GOLDEN * (hi - lo)
            move_left = (_golden_point(ax[k], ay[k], az[k], ex[k], ey[k], ez[k], s1, prm)
                         > _golden_point(ax[k], ay[k], az[k], ex[k], ey[k], ez[k], s2, prm))
            left[k] = s1 if move_left else lo
            right[k] = hi if move_left else s2
    for k in range(m):
        s = 0.5 * (left[k] + right[k])
        best, at = _golden_point(ax[k], ay[k], az[k], ex[k], ey[k], ez[k], 0.0, prm), 0.0
        d = _golden_point(ax[k], ay[k], az[k], ex[k], ey[k], ez[k], s, prm)
        if d < best:
            best, at = d, s
        d = _golden_point(ax[k], ay[k], az[k], ex[k], ey[k], ez[k], 1.0, prm)
        if d < best:
            best, at = d, 1.0
        dist[k], s_best[k] = best, at


# -- drawing -------------------------------------------------------------------------------
def draw(meshcat, path: str, prm: np.ndarray, color, pad: float = 0.0) -> None:
    """The box in Meshcat at ``path``, grown by ``pad`` [m] on every side."""
    from pydrake.geometry import Box as BoxShape
    from pydrake.math import RigidTransform

    lo, hi = bounds(prm)
    lo, hi = lo - pad, hi + pad
    meshcat.SetObject(path, BoxShape(*np.maximum(hi - lo, 1e-4)), color)
    meshcat.SetTransform(path, RigidTransform(0.5 * (lo + hi)))


def outline(prm: np.ndarray, axes: tuple[int, int]) -> np.ndarray:
    """The box projected on the plane of coordinates ``axes`` (0 x, 1 y, 2 z): (4, 2) corners."""
    lo, hi = bounds(prm)
    i, j = axes
    return np.array([[lo[i], lo[j]], [hi[i], lo[j]], [hi[i], hi[j]], [lo[i], hi[j]]])
