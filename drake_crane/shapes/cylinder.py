"""The vertical cylinder (a column, a tank, a silo): everything the package needs of it.

Parameters ``prm`` (5,) = axis (x, y), radius, z_min, z_max [m]. A point's distance is the
hypotenuse of its radial excess (beyond the radius) and its vertical excess (outside
[z_min, z_max]); the rope segment's distance is the minimum over the segment, a convex
function of the segment parameter, found by golden-section search (to 1e-12 in s).
Units: metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import ScenarioError
from . import kernels
from .base import GOLDEN, check_length, check_range, golden_segment

NAME = "cylinder"
REQUIRED = ("center", "radius", "z")
NAN = float("nan")


@dataclass
class Cylinder:
    """A vertical cylinder [m] (``shape: cylinder``).

    Attributes:
        name: Optional, unique among the obstacles; used in messages and the viewer.
        shape: ``"cylinder"``.
        center: ``[x, y]`` of its vertical axis [m].
        radius: Its radius [m], positive.
        z: ``[min, max]`` of its height [m] (z < 0: below the trolley plane).
    """

    name: str = ""
    shape: str = NAME
    center: list[float] = field(default_factory=list)  # axis [x, y]
    radius: float = NAN
    z: list[float] = field(default_factory=list)  # [z_min, z_max]


SCHEMA = Cylinder


def check(cyl: Cylinder, label: str, source: str) -> None:
    """A finite axis, a positive radius and a [z_min, z_max] pair."""
    check_length(cyl.center, 2, f"{label}.center", source)
    if not (math.isfinite(cyl.radius) and cyl.radius > 0):
        raise ScenarioError(f"must be a positive number, got {cyl.radius}", field=f"{label}.radius", source=source)
    check_range(cyl.z, f"{label}.z", source)


def params(cyl: Cylinder) -> np.ndarray:
    """(5,) axis x, y, radius, z_min, z_max [m]."""
    return np.array([cyl.center[0], cyl.center[1], cyl.radius, cyl.z[0], cyl.z[1]], dtype=float)


def bounds(prm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (3,) of the cylinder's bounding box."""
    cx, cy, r, z0, z1 = (float(v) for v in prm[:5])
    return np.array([cx - r, cy - r, z0]), np.array([cx + r, cy + r, z1])


# -- numpy ---------------------------------------------------------------------------------
def _excess(points: np.ndarray, prm: np.ndarray):
    p = np.asarray(points, dtype=float)
    radial = np.hypot(p[..., 0] - prm[0], p[..., 1] - prm[1])
    return p, radial, radial - prm[2], np.maximum(prm[3] - p[..., 2], p[..., 2] - prm[4])


def point_distance(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Distance [m] from points (..., 3) to the cylinder; 0 inside."""
    _, _, dr, dz = _excess(points, prm)
    return np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))


def signed_distance(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Signed distance [m]: positive outside, minus the penetration depth inside."""
    _, _, dr, dz = _excess(points, prm)
    worst = np.maximum(dr, dz)
    return np.where(worst > 0.0, np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0)), worst)


def closest_point(points: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """The cylinder's point (..., 3) nearest each point (the point itself inside)."""
    p, radial, _, _ = _excess(points, prm)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(radial > prm[2], prm[2] / radial, 1.0)
    q = np.empty_like(p)
    q[..., 0] = prm[0] + f * (p[..., 0] - prm[0])
    q[..., 1] = prm[1] + f * (p[..., 1] - prm[1])
    q[..., 2] = np.clip(p[..., 2], prm[3], prm[4])
    return q


def segment_distance(a: np.ndarray, b: np.ndarray, prm: np.ndarray,
                     iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from segments a->b (..., 3) to the cylinder and s* (golden section)."""
    return golden_segment(point_distance, a, b, prm, iterations)


def segment_closest(a: np.ndarray, b: np.ndarray, prm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same as :func:`segment_distance` (the NLP's numpy reference)."""
    return segment_distance(a, b, prm)


def hanging_distance(points: np.ndarray, prm: np.ndarray, payload_only: bool = False) -> np.ndarray:
    """Distance [m] of payload points (..., 3) and the vertical rope above them (to z = 0)."""
    if payload_only:
        return point_distance(points, prm)
    p, _, dr, _ = _excess(points, prm)
    gap = np.maximum(0.0, np.maximum(prm[3], p[..., 2] - prm[4]))
    return np.hypot(np.maximum(dr, 0.0), gap)


# -- the reachability check's top slice ----------------------------------------------------
def vertical_gap(prm: np.ndarray, z_top: float) -> float:
    """Vertical gap [m] between the cylinder and the hanging rope [z_top, 0]."""
    return max(0.0, float(prm[3]), z_top - float(prm[4]))


def slice_clearance(x: np.ndarray, y: np.ndarray, z_top: float, prm: np.ndarray) -> np.ndarray:
    """(nx, ny) clearance [m] of the hanging rope [z_top, 0] at the grid (x, y)."""
    dr = np.maximum(0.0, np.hypot((np.asarray(x) - prm[0])[:, None], (np.asarray(y) - prm[1])[None, :]) - prm[2])
    return np.hypot(dr, vertical_gap(prm, z_top))


def footprint_distance(xy: np.ndarray, prm: np.ndarray) -> np.ndarray:
    """Horizontal distance [m] of points (..., 2) to the disc."""
    return np.maximum(0.0, np.hypot(xy[..., 0] - prm[0], xy[..., 1] - prm[1]) - prm[2])


def footprint_boundary(prm: np.ndarray, count: int) -> np.ndarray:
    """``count`` points (count, 2) on the circle."""
    t = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    return np.column_stack([prm[0] + prm[2] * np.cos(t), prm[1] + prm[2] * np.sin(t)])


def footprint_gap(prm_a: np.ndarray, prm_b: np.ndarray) -> float:
    """Horizontal gap [m] between two cylinders' discs (0 if they overlap)."""
    return max(0.0, math.hypot(prm_a[0] - prm_b[0], prm_a[1] - prm_b[1]) - prm_a[2] - prm_b[2])


# -- compiled (the signatures of :mod:`.kernels`) --------------------------------------------
@njit(kernels.POINT, cache=True)
def nb_point(pt, prm, n):
    """Distance from a point; n (3,) receives the outward unit normal (0 inside)."""
    ux, uy = pt[0] - prm[0], pt[1] - prm[1]
    radial = math.sqrt(ux * ux + uy * uy)
    f = prm[2] / radial if radial > prm[2] else 1.0
    n[0] = ux - f * ux
    n[1] = uy - f * uy
    n[2] = pt[2] - min(prm[4], max(prm[3], pt[2]))
    d = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    for i in range(3):
        n[i] = n[i] / d if d > 0.0 else 0.0
    return d


@njit(kernels.SEGMENT, cache=True)
def nb_segment(a, b, prm):
    """Distance from the segment a->b and s*: golden-section search (convex in s), then the
    best of s*, 0 and 1."""
    n = np.empty(3)
    p = np.empty(3)
    left, right = 0.0, 1.0
    for _ in range(60):
        s1 = right - GOLDEN * (right - left)
        s2 = left + GOLDEN * (right - left)
        for i in range(3):
            p[i] = a[i] + s1 * (b[i] - a[i])
        d1 = nb_point(p, prm, n)
        for i in range(3):
            p[i] = a[i] + s2 * (b[i] - a[i])
        d2 = nb_point(p, prm, n)
        if d1 > d2:
            left = s1
        else:
            right = s2
    best_d, best_s = np.inf, 0.0
    for s in (0.5 * (left + right), 0.0, 1.0):
        for i in range(3):
            p[i] = a[i] + s * (b[i] - a[i])
        d = nb_point(p, prm, n)
        if d < best_d:
            best_d, best_s = d, s
    return best_d, best_s


@njit(kernels.POINT_HESSIAN, cache=True)
def nb_point_hessian(p, prm, n, d, H):
    """d2 d / dp2 = (g_r g_r^T + g_z g_z^T + d_r d2 d_r - n n^T) / d, with d_r the radial and
    d_z the vertical excess where positive (g their gradients), d2 d_r = (I - u u^T) / rho
    in (x, y)."""
    ux, uy = p[0] - prm[0], p[1] - prm[1]
    radial = math.sqrt(ux * ux + uy * uy)
    g = np.zeros(3)
    for i in range(3):
        for j in range(3):
            H[i, j] = -n[i] * n[j]
    if radial > prm[2]:
        g[0], g[1] = ux / radial, uy / radial
        dr = radial - prm[2]
        for i in range(2):
            for j in range(2):
                H[i, j] += g[i] * g[j] + dr * ((1.0 if i == j else 0.0) - g[i] * g[j]) / radial
    if p[2] < prm[3] or p[2] > prm[4]:
        H[2, 2] += 1.0
    for i in range(3):
        for j in range(3):
            H[i, j] /= d


@njit(kernels.HANGING, cache=True)
def nb_hanging(x, y, z, prm, payload_only):
    """Distance of the payload point and the vertical rope above it (:func:`hanging_distance`)."""
    ux, uy = x - prm[0], y - prm[1]
    dr = max(0.0, math.sqrt(ux * ux + uy * uy) - prm[2])
    if payload_only:
        dz = max(0.0, max(prm[3] - z, z - prm[4]))
    else:
        dz = max(0.0, max(prm[3], z - prm[4]))
    return math.sqrt(dr * dr + dz * dz)


@njit(kernels.SIGNED, cache=True)
def nb_signed(x, y, z, prm):
    """:func:`signed_distance` of one point."""
    ux, uy = x - prm[0], y - prm[1]
    dr = math.sqrt(ux * ux + uy * uy) - prm[2]
    dz = max(prm[3] - z, z - prm[4])
    worst = max(dr, dz)
    if worst > 0.0:
        a, b = max(dr, 0.0), max(dz, 0.0)
        return math.sqrt(a * a + b * b)
    return worst


# -- drawing -------------------------------------------------------------------------------
def draw(meshcat, path: str, prm: np.ndarray, color, pad: float = 0.0) -> None:
    """The cylinder in Meshcat at ``path``, grown by ``pad`` [m]."""
    from pydrake.geometry import Cylinder as CylinderShape
    from pydrake.math import RigidTransform

    cx, cy, r, z0, z1 = (float(v) for v in prm[:5])
    meshcat.SetObject(path, CylinderShape(r + pad, max(z1 - z0 + 2 * pad, 1e-4)), color)
    meshcat.SetTransform(path, RigidTransform([cx, cy, 0.5 * (z0 + z1)]))


def outline(prm: np.ndarray, axes: tuple[int, int]) -> np.ndarray:
    """The cylinder projected on the plane of ``axes`` (0 x, 1 y, 2 z): a circle (64 points)
    from above, a rectangle from the side."""
    if tuple(axes) == (0, 1):
        return footprint_boundary(prm, 64)
    lo, hi = bounds(prm)
    i, j = axes
    return np.array([[lo[i], lo[j]], [hi[i], lo[j]], [hi[i], hi[j]], [lo[i], hi[j]]])
