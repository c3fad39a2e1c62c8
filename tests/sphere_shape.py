"""A sphere obstacle shape, defined and registered by the tests only: it shows that a new
shape is one module and one ``drake_crane.shapes.register`` call.

Parameters ``prm`` (4,) = centre (x, y, z), radius [m]."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from drake_crane.errors import ScenarioError
from drake_crane.shapes import kernels
from drake_crane.shapes.base import check_length, golden_segment

NAME = "sphere"
REQUIRED = ("center", "radius")


@dataclass
class Sphere:
    name: str = ""
    shape: str = NAME
    center: list[float] = field(default_factory=list)  # [x, y, z] [m]
    radius: float = float("nan")  # [m]


SCHEMA = Sphere


def check(s: Sphere, label: str, source: str) -> None:
    check_length(s.center, 3, f"{label}.center", source)
    if not (math.isfinite(s.radius) and s.radius > 0):
        raise ScenarioError(f"must be a positive number, got {s.radius}", field=f"{label}.radius", source=source)


def params(s: Sphere) -> np.ndarray:
    return np.array([*s.center, s.radius], dtype=float)


def bounds(prm):
    return prm[:3] - prm[3], prm[:3] + prm[3]


def _centre_distance(points, prm):
    return np.linalg.norm(np.asarray(points, float) - prm[:3], axis=-1)


def point_distance(points, prm):
    return np.maximum(_centre_distance(points, prm) - prm[3], 0.0)


def signed_distance(points, prm):
    return _centre_distance(points, prm) - prm[3]


def closest_point(points, prm):
    p = np.asarray(points, float)
    r = _centre_distance(p, prm)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r > prm[3], prm[:3] + (p - prm[:3]) * (prm[3] / r), p)


def segment_distance(a, b, prm, iterations=60):
    return golden_segment(point_distance, a, b, prm, iterations)


segment_closest = segment_distance


def hanging_distance(points, prm, payload_only=False):
    p = np.asarray(points, float)
    if payload_only:
        return point_distance(p, prm)
    top = p.copy()
    top[..., 2] = 0.0
    return segment_distance(top, p, prm)[0]


def vertical_gap(prm, z_top):
    return max(0.0, float(prm[2] - prm[3]), z_top - float(prm[2] + prm[3]))


def footprint_distance(xy, prm):
    return np.maximum(np.hypot(xy[..., 0] - prm[0], xy[..., 1] - prm[1]) - prm[3], 0.0)


def footprint_boundary(prm, count):
    t = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    return np.column_stack([prm[0] + prm[3] * np.cos(t), prm[1] + prm[3] * np.sin(t)])


def slice_clearance(x, y, z_top, prm):
    """The rope [z_top, 0] above (x, y): the vertical line's distance to the sphere's centre
    minus the radius (the closest height clipped to the rope)."""
    zc = min(0.0, max(z_top, float(prm[2])))
    d = np.sqrt(np.add.outer((np.asarray(x) - prm[0]) ** 2, (np.asarray(y) - prm[1]) ** 2) + (zc - prm[2]) ** 2)
    return np.maximum(d - prm[3], 0.0)


@njit(kernels.POINT, cache=True)
def nb_point(pt, prm, n):
    r2 = 0.0
    for i in range(3):
        n[i] = pt[i] - prm[i]
        r2 += n[i] * n[i]
    r = math.sqrt(r2)
    d = max(r - prm[3], 0.0)
    for i in range(3):
        n[i] = n[i] / r if d > 0.0 else 0.0
    return d


@njit(kernels.SEGMENT, cache=True)
def nb_segment(a, b, prm):
    """Closed form: the closest point of the line to the centre, clipped to the segment."""
    e2 = 0.0
    t = 0.0
    for i in range(3):
        e = b[i] - a[i]
        e2 += e * e
        t += (prm[i] - a[i]) * e
    s = min(1.0, max(0.0, t / e2)) if e2 > 0.0 else 0.0
    d2 = 0.0
    for i in range(3):
        q = a[i] + s * (b[i] - a[i]) - prm[i]
        d2 += q * q
    return max(math.sqrt(d2) - prm[3], 0.0), s


@njit(kernels.POINT_HESSIAN, cache=True)
def nb_point_hessian(p, prm, n, d, H):
    r = d + prm[3]
    for i in range(3):
        for j in range(3):
            H[i, j] = ((1.0 if i == j else 0.0) - n[i] * n[j]) / r


@njit(kernels.HANGING, cache=True)
def nb_hanging(x, y, z, prm, payload_only):
    zc = z if payload_only else min(0.0, max(z, prm[2]))  # the rope's point nearest the centre
    dz = zc - prm[2]
    return max(math.sqrt((x - prm[0]) ** 2 + (y - prm[1]) ** 2 + dz * dz) - prm[3], 0.0)


@njit(kernels.SIGNED, cache=True)
def nb_signed(x, y, z, prm):
    return math.sqrt((x - prm[0]) ** 2 + (y - prm[1]) ** 2 + (z - prm[2]) ** 2) - prm[3]


def draw(meshcat, path, prm, color, pad=0.0):
    from pydrake.geometry import Sphere as SphereShape
    from pydrake.math import RigidTransform

    meshcat.SetObject(path, SphereShape(float(prm[3]) + pad), color)
    meshcat.SetTransform(path, RigidTransform(np.asarray(prm[:3], float)))


def outline(prm, axes):
    t = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    i, j = axes
    return np.column_stack([prm[i] + prm[3] * np.cos(t), prm[j] + prm[3] * np.sin(t)])
