"""The broad phase: which obstacles can be near the rope, from axis-aligned bounds only, so
that the exact distances are computed for those and not for every obstacle of a large cell.

Two tools:
* :func:`rope_boxes` and :func:`lower_bounds`: the rope segments of consecutive samples
  grouped into chunks, each chunk's bounding box, and per obstacle the smallest gap between
  its bounds and those boxes: a lower bound of its distance to the rope at every sample;
* :class:`Grid`: the obstacles listed per cell of a horizontal grid, for the compiled
  hanging-rope check of RRT* (a point's exact clearance where it is below ``reach``).

Units: metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import bounds

CHUNK = 8  # samples per rope box: small boxes hug the path, few boxes keep the test cheap


def aabbs(obstacles) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (B, 3) [m] of the obstacles."""
    pairs = [bounds(o) for o in obstacles]
    lo = np.array([p[0] for p in pairs], float).reshape(-1, 3)
    hi = np.array([p[1] for p in pairs], float).reshape(-1, 3)
    return lo, hi


def rope_boxes(trolley: np.ndarray, payload: np.ndarray, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes (C, 3) of the rope segments trolley -> payload (samples (M, 3)) in
    chunks of ``chunk`` consecutive samples (neighbouring chunks share a sample)."""
    a, b = np.asarray(trolley, float).reshape(-1, 3), np.asarray(payload, float).reshape(-1, 3)
    m = a.shape[0]
    starts = np.arange(0, max(m - 1, 1), chunk)
    lo, hi = np.minimum(a, b), np.maximum(a, b)  # (M, 3) per sample
    # Each chunk's samples starts[c] .. starts[c] + chunk: the blocks between the starts, and
    # the next chunk's first sample (the shared one; the last chunk ends with the samples).
    box_lo, box_hi = np.minimum.reduceat(lo, starts, axis=0), np.maximum.reduceat(hi, starts, axis=0)
    box_lo[:-1] = np.minimum(box_lo[:-1], lo[starts[1:]])
    box_hi[:-1] = np.maximum(box_hi[:-1], hi[starts[1:]])
    return box_lo, box_hi


def lower_bounds(obstacles, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
    """(B,) per obstacle the smallest gap [m] between its bounds and the boxes (C, 3): a lower
    bound of its distance to anything inside the boxes (0 where they overlap)."""
    lo, hi = aabbs(obstacles)
    if not len(lo) or not len(box_lo):
        return np.full(len(lo), np.inf)
    out = np.full(len(lo), np.inf)
    for s in range(0, len(box_lo), 256):  # (B, 256, 3) temporaries at most
        gap = np.maximum(0.0, np.maximum(lo[:, None, :] - box_hi[None, s:s + 256], box_lo[None, s:s + 256] - hi[:, None, :]))
        out = np.minimum(out, np.sqrt(np.sum(gap * gap, axis=-1)).min(axis=1))
    return out


def near_rope(obstacles, trolley: np.ndarray, payload: np.ndarray, reach: float) -> np.ndarray:
    """Indices of the obstacles whose bounds come within ``reach`` [m] of the rope at some
    sample (an obstacle left out is farther than ``reach`` from the rope at every sample)."""
    return np.flatnonzero(lower_bounds(obstacles, *rope_boxes(trolley, payload)) <= reach)


@dataclass
class Grid:
    """Obstacles per cell of a horizontal grid over [x0, x0 + nx h] x [y0, y0 + ny h]: cell
    (i, j) lists (``items[start[k]:start[k + 1]]``, k = i ny + j) every obstacle whose
    footprint bounds come within ``reach`` of the cell."""

    x0: float
    y0: float
    h: float
    nx: int
    ny: int
    start: np.ndarray  # (nx ny + 1,) int64
    items: np.ndarray  # int64 obstacle indices

    @classmethod
    def build(cls, obstacles, x: tuple[float, float], y: tuple[float, float], reach: float,
              cells: int = 64) -> "Grid":
        """The grid over the range ``x`` by ``y`` [m] (at most ``cells`` cells a side)."""
        lo, hi = aabbs(obstacles)
        h = max((x[1] - x[0]) / cells, (y[1] - y[0]) / cells, 1e-3)
        nx, ny = max(1, math.ceil((x[1] - x[0]) / h)), max(1, math.ceil((y[1] - y[0]) / h))
        lists = [[] for _ in range(nx * ny)]
        for b in range(len(lo)):
            i0 = max(0, math.floor((lo[b, 0] - reach - x[0]) / h))
            i1 = min(nx - 1, math.floor((hi[b, 0] + reach - x[0]) / h))
            j0 = max(0, math.floor((lo[b, 1] - reach - y[0]) / h))
            j1 = min(ny - 1, math.floor((hi[b, 1] + reach - y[0]) / h))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    lists[i * ny + j].append(b)
        start = np.zeros(nx * ny + 1, np.int64)
        start[1:] = np.cumsum([len(c) for c in lists])
        items = np.array([b for c in lists for b in c], np.int64)
        return cls(float(x[0]), float(y[0]), float(h), int(nx), int(ny), start, items)

    def arrays(self) -> tuple:
        """(geometry (3,) = x0, y0, h [m], shape (2,) = nx, ny, start, items): the grid as the
        compiled kernels take it (:func:`cell_of`)."""
        return (np.array([self.x0, self.y0, self.h]), np.array([self.nx, self.ny], np.int64), self.start,
                self.items)


@njit(cache=True)
def cell_of(geometry, shape, x, y):
    """The grid cell index of (x, y), or -1 outside the grid."""
    fx = (x - geometry[0]) / geometry[2]
    fy = (y - geometry[1]) / geometry[2]
    if not (0.0 <= fx < shape[0] and 0.0 <= fy < shape[1]):
        return -1
    return int(fx) * shape[1] + int(fy)
