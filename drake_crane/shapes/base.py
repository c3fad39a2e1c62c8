"""What every shape module shares: the field checks of an obstacle entry, the exact segment
distance by golden-section search over any point distance, and the footprint gap of two
shapes from their boundaries. Units: metres."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def check_length(value, n: int, name: str, source: str) -> None:
    """``value`` holds ``n`` finite numbers, else :class:`ScenarioError` naming ``name``."""
    if len(value) != n:
        raise ScenarioError(f"must have {n} numbers, got {len(value)}", field=name, source=source)
    for v in value:
        if not math.isfinite(float(v)):
            raise ScenarioError(f"must be finite numbers, got {list(value)}", field=name, source=source)


def check_range(value, name: str, source: str) -> None:
    """``value`` is a [min, max] pair with min <= max."""
    check_length(value, 2, name, source)
    if value[0] > value[1]:
        raise ScenarioError(f"min {value[0]} is greater than max {value[1]}", field=name, source=source)


def golden_segment(point_distance, a: np.ndarray, b: np.ndarray, prm: np.ndarray,
                   iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Exact distance [m] from segments a->b (..., 3) to a convex shape, and the parameter s*.

    The distance from a point moving linearly along the segment to a convex set is a convex
    function of s in [0, 1], so a golden-section search finds its minimum;
    ``iterations=60`` brackets s to 1e-12. ``point_distance(points, prm)`` is the shape's.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
    left = np.zeros(shape)
    right = np.ones(shape)

    def dist(s):
        return point_distance(a + s[..., None] * (b - a), prm)

    for _ in range(iterations):
        s1 = right - GOLDEN * (right - left)
        s2 = left + GOLDEN * (right - left)
        move_left = dist(s1) > dist(s2)  # the minimum lies in [s1, right]
        left = np.where(move_left, s1, left)
        right = np.where(move_left, right, s2)
    s = 0.5 * (left + right)
    candidates = np.stack([np.zeros(shape), s, np.ones(shape)], axis=-1)
    values = np.stack([dist(candidates[..., k]) for k in range(3)], axis=-1)
    k = np.argmin(values, axis=-1)
    return np.take_along_axis(values, k[..., None], -1)[..., 0], \
        np.take_along_axis(candidates, k[..., None], -1)[..., 0]


def sampled_footprint_gap(shape_a, prm_a: np.ndarray, shape_b, prm_b: np.ndarray, count: int = 720) -> float:
    """Horizontal gap [m] between two footprints: the smallest footprint distance of A over
    ``count`` points on B's footprint boundary, and of B over A's (0 if they overlap)."""
    gap = math.inf
    for (s, p), (t, q) in (((shape_a, prm_a), (shape_b, prm_b)), ((shape_b, prm_b), (shape_a, prm_a))):
        gap = min(gap, float(np.min(s.footprint_distance(t.footprint_boundary(q, count), p))))
    return gap
