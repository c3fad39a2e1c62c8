"""Distances between the crane (payload points, rope segments) and axis-aligned boxes.

All functions are vectorized with numpy over leading dimensions. Units: metres.
The paper's point-box distance (eq. for d_ji) is :func:`point_box_distance`; the
re-check and the simulation metrics use the exact segment distance and a signed
distance that also measures penetration.
"""

from __future__ import annotations

import numpy as np


def box_bounds(box) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of a scenario ``Box`` as arrays of shape (3,)."""
    lo = np.array([box.x[0], box.y[0], box.z[0]], dtype=float)
    hi = np.array([box.x[1], box.y[1], box.z[1]], dtype=float)
    return lo, hi


def point_box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from points (..., 3) to a box; 0 inside (paper's d_ji)."""
    p = np.asarray(points, dtype=float)
    d = np.maximum(0.0, np.maximum(lo - p, p - hi))
    return np.linalg.norm(d, axis=-1)


def point_box_signed_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed distance [m]: positive outside the box, minus the penetration depth inside."""
    p = np.asarray(points, dtype=float)
    outside = point_box_distance(p, lo, hi)
    depth = np.min(np.minimum(p - lo, hi - p), axis=-1)
    return np.where(outside > 0.0, outside, -np.maximum(depth, 0.0))


def segment_box_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                         iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from segments a->b (..., 3) to a box, and the segment parameter.

    The distance from a point moving linearly along the segment to a convex set is a
    convex function of the parameter s in [0, 1], so a golden-section search finds its
    minimum; ``iterations=60`` brackets s to 1e-12. Returns (distance, s*).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
    left = np.zeros(shape)
    right = np.ones(shape)
    ratio = (np.sqrt(5.0) - 1.0) / 2.0

    def dist(s):
        return point_box_distance(a + s[..., None] * (b - a), lo, hi)

    for _ in range(iterations):
        s1 = right - ratio * (right - left)
        s2 = left + ratio * (right - left)
        move_left = dist(s1) > dist(s2)  # the minimum lies in [s1, right]
        left = np.where(move_left, s1, left)
        right = np.where(move_left, right, s2)
    s = 0.5 * (left + right)
    candidates = np.stack([np.zeros(shape), s, np.ones(shape)], axis=-1)
    values = np.stack([dist(candidates[..., k]) for k in range(3)], axis=-1)
    k = np.argmin(values, axis=-1)
    return np.take_along_axis(values, k[..., None], -1)[..., 0], \
        np.take_along_axis(candidates, k[..., None], -1)[..., 0]


def rope_points(trolley: np.ndarray, payload: np.ndarray, count: int) -> np.ndarray:
    """``count`` equidistant points (..., count, 3) from trolley to payload (paper's r_r,j)."""
    w = np.linspace(0.0, 1.0, count)
    t = np.asarray(trolley, dtype=float)[..., None, :]
    p = np.asarray(payload, dtype=float)[..., None, :]
    return (1.0 - w)[:, None] * t + w[:, None] * p
