"""Rope points: the paper's r_r,j, equidistant from trolley to payload. The obstacle
distances are in :mod:`drake_crane.shapes` (one module per shape). Units: metres."""

from __future__ import annotations

import numpy as np


def rope_points(trolley: np.ndarray, payload: np.ndarray, count: int) -> np.ndarray:
    """``count`` equidistant points (..., count, 3) from trolley to payload (paper's r_r,j)."""
    w = np.linspace(0.0, 1.0, count)
    t = np.asarray(trolley, dtype=float)[..., None, :]
    p = np.asarray(payload, dtype=float)[..., None, :]
    return (1.0 - w)[:, None] * t + w[:, None] * p
