"""Obstacle shapes: one module per shape, and the registry (shape name -> module).

A shape module holds everything the package needs of that shape (see :data:`REQUIRED`):
its scenario dataclass (``SCHEMA``, with ``name`` and ``shape`` fields) and ``check``;
``params`` (the numbers every other function takes); ``bounds`` (axis-aligned, for the
broad phase, the camera and the figures); numpy distances of points, of the rope segment
(``segment_distance`` golden-section, ``segment_closest`` exact for the NLP's numpy
reference) and of the hanging rope (``hanging_distance``, the guess); the reachability
check's top slice (``slice_clearance``, ``vertical_gap``, ``footprint_*``); the compiled
kernels of :mod:`.kernels` (``nb_point``, ``nb_segment``, ``nb_point_hessian``,
``nb_hanging``, ``nb_signed``: the NLP rows, their exact Hessian, RRT*'s validity check and
the simulator's collision metric); and the drawing (``draw`` in Meshcat, ``outline`` for the
figures). A new shape is one module and one :func:`register` call.

The compiled planner and metric kernels take the obstacles as an :class:`ObstacleTable`:
per obstacle its kind (index into the registry) and parameter row, and per kind its
compiled functions (first-class functions in typed lists), so one compiled kernel serves
every registered shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numba import types
from numba.typed import List

from . import box, cylinder, kernels
from .base import check_length, check_range, sampled_footprint_gap

#: What a shape module defines.
REQUIRED = ("NAME", "REQUIRED", "SCHEMA", "check", "params", "bounds", "point_distance", "signed_distance",
            "closest_point", "segment_distance", "segment_closest", "hanging_distance", "vertical_gap",
            "slice_clearance", "footprint_distance", "footprint_boundary", "nb_point", "nb_segment",
            "nb_point_hessian", "nb_hanging", "nb_signed", "draw", "outline")

SHAPES: dict[str, ModuleType] = {}


def register(module) -> object:
    """Add a shape module (or any object with the attributes of :data:`REQUIRED`) under its
    ``NAME``; returns it. Scenarios may then use ``shape: NAME``."""
    missing = [a for a in REQUIRED if not hasattr(module, a)]
    if missing:
        raise TypeError(f"shape module {getattr(module, 'NAME', module)!r} lacks {', '.join(missing)}")
    SHAPES[module.NAME] = module
    _FUNCTIONS.clear()
    return module


def unregister(name: str) -> None:
    """Remove the shape ``name`` from the registry."""
    del SHAPES[name]
    _FUNCTIONS.clear()


def shape_of(obstacle) -> ModuleType:
    """The module of an obstacle (by its ``shape`` field)."""
    return SHAPES[obstacle.shape]


def params(obstacle) -> np.ndarray:
    """The obstacle's parameters (P,) (its module's ``params``)."""
    return shape_of(obstacle).params(obstacle)


def bounds(obstacle) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lower (3,), upper (3,)) [m] of the obstacle."""
    return shape_of(obstacle).bounds(params(obstacle))


def point_distance(obstacle, points: np.ndarray) -> np.ndarray:
    """Distance [m] of points (..., 3) to the obstacle (0 inside)."""
    return shape_of(obstacle).point_distance(points, params(obstacle))


def signed_distance(obstacle, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points (..., 3): minus the penetration depth inside."""
    return shape_of(obstacle).signed_distance(points, params(obstacle))


def segment_distance(obstacle, a: np.ndarray, b: np.ndarray, iterations: int = 60):
    """(distance [m], s*) of segments a->b (..., 3) to the obstacle."""
    return shape_of(obstacle).segment_distance(a, b, params(obstacle), iterations)


def hanging_distance(obstacle, points: np.ndarray, payload_only: bool = False) -> np.ndarray:
    """Distance [m] of payload points (..., 3) and the vertical rope above them (to z = 0)."""
    return shape_of(obstacle).hanging_distance(points, params(obstacle), payload_only)


def footprint_gap(a, b) -> float:
    """Horizontal gap [m] between two obstacles' footprints (exact for two of one shape that
    defines ``footprint_gap``, else from boundary samples)."""
    sa, sb = shape_of(a), shape_of(b)
    if sa is sb and hasattr(sa, "footprint_gap"):
        return float(sa.footprint_gap(params(a), params(b)))
    return sampled_footprint_gap(sa, params(a), sb, params(b))


def draw(meshcat, path: str, obstacle, color, pad: float = 0.0) -> None:
    """The obstacle in Meshcat at ``path``, grown by ``pad`` [m]."""
    shape_of(obstacle).draw(meshcat, path, params(obstacle), color, pad)


def outline(obstacle, axes: tuple[int, int]) -> np.ndarray:
    """The obstacle's outline (N, 2) projected on the plane of coordinates ``axes``."""
    return shape_of(obstacle).outline(params(obstacle), axes)


def from_entry(entry: dict) -> object:
    """The shape dataclass of one scenario entry (``shape`` defaults to ``box``); the caller
    has checked the fields and their types against the module's ``SCHEMA``."""
    module = SHAPES[entry.get("shape", box.NAME)]
    values = {}
    for f in module.SCHEMA.__dataclass_fields__.values():
        if f.name in entry:
            v = entry[f.name]
            values[f.name] = [float(x) for x in v] if isinstance(v, list) else (
                float(v) if f.type in (float, "float") else v)
    return module.SCHEMA(**values)


# -- the compiled kernels' view of the obstacles --------------------------------------------
_FUNCTIONS: dict[str, List] = {}


def _functions(kind: str) -> List:
    """The compiled ``nb_<kind>`` function of every registered shape, in registry order."""
    if kind not in _FUNCTIONS:
        out = List.empty_list(types.FunctionType(kernels.SIGNATURES[kind]))
        for module in SHAPES.values():
            out.append(getattr(module, f"nb_{kind}"))
        _FUNCTIONS[kind] = out
    return _FUNCTIONS[kind]


@dataclass
class ObstacleTable:
    """The obstacles as the compiled kernels take them."""

    kind: np.ndarray  # (B,) int64: index of the obstacle's shape in the function lists
    prm: np.ndarray  # (B, P) parameters, C-contiguous rows (zero-padded to the widest)
    point: List
    segment: List
    point_hessian: List
    hanging: List
    signed: List

    def __len__(self) -> int:
        return len(self.kind)

    def subset(self, index) -> "ObstacleTable":
        """The table of the obstacles at ``index`` (same function lists)."""
        index = np.asarray(index, dtype=np.int64)
        return ObstacleTable(np.ascontiguousarray(self.kind[index]), np.ascontiguousarray(self.prm[index]),
                             self.point, self.segment, self.point_hessian, self.hanging, self.signed)


def obstacle_table(obstacles) -> ObstacleTable:
    """:class:`ObstacleTable` of a list of obstacles (scenario.obstacles)."""
    order = {name: k for k, name in enumerate(SHAPES)}
    rows = [params(o) for o in obstacles]
    width = max([len(r) for r in rows] + [1])
    prm = np.zeros((len(rows), width))
    for k, r in enumerate(rows):
        prm[k, :len(r)] = r
    kind = np.array([order[o.shape] for o in obstacles], dtype=np.int64)
    return ObstacleTable(kind, prm, *(_functions(k) for k in ("point", "segment", "point_hessian", "hanging",
                                                             "signed")))


register(box)
register(cylinder)

Box = box.Box
Cylinder = cylinder.Cylinder

__all__ = ["Box", "Cylinder", "ObstacleTable", "REQUIRED", "SHAPES", "bounds", "check_length", "check_range",
           "draw", "footprint_gap", "from_entry", "hanging_distance", "obstacle_table", "outline", "params",
           "point_distance", "register", "segment_distance", "shape_of", "signed_distance", "unregister"]
