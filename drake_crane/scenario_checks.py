"""The physical checks of a loaded scenario (:func:`validate`): positive masses, ordered
ranges, non-negative friction inside the travel, a hoist range that can hold the payload,
planner settings, obstacle names, and rest positions inside the reach and clear of every
obstacle; then every number against its range (:data:`RANGES`, docs/FORMAT.md "Ranges"), so
that no value makes the planner's work sizes explode before anything is allocated. Each
failure is a :class:`ScenarioError` naming the field and the limit (the loader's messages)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .polynomial import polynomial
from .shapes import check_length as _check_length
from .shapes import check_range as _check_range
from .shapes import point_distance, segment_distance, shape_of
from .shapes.broad import lower_bounds


@dataclass(frozen=True)
class Range:
    """The closed interval [lo, hi] a scenario number must lie in, and why."""

    lo: float
    hi: float
    unit: str
    why: str

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"[{self.lo:g}, {self.hi:g}]{unit}"


# Every number's range, and why in a few words (the reasons in full: docs/FORMAT.md, "Ranges").
# The lab crane has masses of 0.5-2.2 kg, lengths of 0.15-0.7 m and forces of a few N; the
# planner's fixed variable scales (0.3 m, ...) and absolute tolerances (1e-7 on the
# constraints, 1e-6 at rest, 1 mm of clearance) carry a few decades either way of that.
LENGTH = 100.0  # [m] bound of any position, travel end or rope length
MIN_SWING_INTERVALS = 20  # knot intervals the shortest swing period 2 pi sqrt(L_min / g) spans
_MASS = "three decades either way of the lab crane's masses"
_FORCE = "the weight of 1000 kg at 100 m/s^2"
_FRICTION = "the largest force limit, 1e5 N (viscous: at 1 m/s)"
_LENGTH = "the planner's scales and millimetre tolerances are made for a crane of about a metre"
RANGES: dict[str, Range] = {
    "crane.gravity": Range(1.0, 100.0, "m/s^2", "from the Moon's 1.6 m/s^2 to 10 g"),
    "crane.mass_rail": Range(1e-3, 1e3, "kg", _MASS),
    "crane.mass_trolley": Range(1e-3, 1e3, "kg", _MASS),
    "crane.mass_payload": Range(1e-3, 1e3, "kg", _MASS),
    "crane.inertia_x": Range(0.0, 1e3, "kg", _MASS),
    "crane.inertia_y": Range(0.0, 1e3, "kg", _MASS),
    "crane.inertia_hoist": Range(0.0, 1e3, "kg", _MASS),
    "crane.friction.*.viscous*": Range(0.0, 1e5, "N s/m", _FRICTION),
    "crane.friction.*.dry*": Range(0.0, 1e5, "N", _FRICTION + " (the magnitude on the travel)"),
    "limits.trolley_x": Range(-LENGTH, LENGTH, "m", _LENGTH),
    "limits.trolley_y": Range(-LENGTH, LENGTH, "m", _LENGTH),
    "limits.rope_length": Range(1e-3, LENGTH, "m", _LENGTH + "; the minimum at least the 1 mm "
                                                    "clearance tolerance"),
    "limits.force_x": Range(-1e5, 1e5, "N", _FORCE),
    "limits.force_y": Range(-1e5, 1e5, "N", _FORCE),
    "limits.force_hoist": Range(-1e5, 1e5, "N", _FORCE),
    "limits.payload_x/y/z": Range(-LENGTH, LENGTH, "m", _LENGTH),
    "obstacles[*].*": Range(-1e3, 1e3, "m", "an obstacle may reach beyond the workspace, up to 1 km"),
    "planner.dt": Range(1e-3, 0.1, "s", "no plan has more than 600 knot intervals (max_intervals), so a "
                                        "finer dt refines nothing, and the coarse stages grow as 1 / dt"),
    "planner.snap_weight": Range(1e-4, 1.0, "s^7/m^2",
                                 "below, the snap term no longer regularizes the time-optimal snap and "
                                 "the solve crawls; above, it outweighs the duration"),
    "planner.safety_margin": Range(0.0, 1.0, "m", "larger than the lab crane's 0.5 x 0.6 m workspace"),
    "planner.rope_points": Range(2, 100, "", "trolley and payload at least; the obstacle rows grow with "
                                             "the points, and the re-check checks the whole rope exactly"),
}


def _in_range(value: float, key: str, name: str, source: str) -> None:
    r = RANGES[key]
    if not (math.isfinite(value) and r.lo <= value <= r.hi):
        _fail(name, f"{value:g} is outside the range {r.text()} ({r.why})", source)


def _fail(field_name: str, message: str, source: str) -> None:
    raise ScenarioError(message, field=field_name, source=source)


def validate(s, source: str = "<scenario>") -> None:
    """Raise :class:`ScenarioError` naming the first offending field of the scenario ``s``."""
    c = s.crane
    for name in ("gravity", "mass_rail", "mass_trolley", "mass_payload"):
        value = getattr(c, name)
        if not (math.isfinite(value) and value > 0):
            _fail(f"crane.{name}", f"must be a positive number, got {value}", source)
    for name in ("inertia_x", "inertia_y", "inertia_hoist"):
        value = getattr(c, name)
        if not (math.isfinite(value) and value >= 0):
            _fail(f"crane.{name}", f"must be a non-negative number, got {value}", source)
    lim = s.limits
    for name in ("trolley_x", "trolley_y", "rope_length", "force_x", "force_y", "force_hoist"):
        _check_range(getattr(lim, name), f"limits.{name}", source)
    if lim.rope_length[0] <= 0:
        _fail("limits.rope_length", f"minimum rope length must be positive, got {lim.rope_length[0]}", source)
    for name in ("trolley_x", "trolley_y", "rope_length", "force_x", "force_y", "force_hoist"):
        for v in getattr(lim, name):
            _in_range(float(v), f"limits.{name}", f"limits.{name}", source)
    _check_payload_bounds(lim, source)
    for axis, travel in (("x", lim.trolley_x), ("y", lim.trolley_y)):
        f = getattr(c.friction, axis)
        for name in ("viscous_pos", "viscous_neg"):
            value = getattr(f, name)
            if not (math.isfinite(value) and value >= 0):
                _fail(f"crane.friction.{axis}.{name}", f"must be a non-negative number, got {value}", source)
        for name in ("dry_pos", "dry_neg"):
            coeffs = getattr(f, name)
            _check_length(coeffs, 5, f"crane.friction.{axis}.{name}", source)
            grid = np.linspace(travel[0], travel[1], 2001)
            values = polynomial(np.asarray(coeffs, float), grid)
            if values.min() < 0:
                where = grid[np.argmin(values)]
                _fail(f"crane.friction.{axis}.{name}",
                      f"dry friction magnitude is negative ({values.min():.4g} N) at "
                      f"{axis}_t = {where:.4g} m inside the travel range limits.trolley_{axis} {list(travel)}", source)
            dry = RANGES["crane.friction.*.dry*"]
            if values.max() > dry.hi:
                where = grid[np.argmax(values)]
                _fail(f"crane.friction.{axis}.{name}",
                      f"dry friction magnitude {values.max():.4g} N at {axis}_t = {where:.4g} m is outside "
                      f"the range {dry.text()} ({dry.why})", source)
    for name in ("viscous", "dry"):
        value = getattr(c.friction.hoist, name)
        if not (math.isfinite(value) and value >= 0):
            _fail(f"crane.friction.hoist.{name}", f"must be a non-negative number, got {value}", source)
    _check_crane_ranges(s, source)
    holding = -c.mass_payload * c.gravity
    if not (lim.force_hoist[0] <= holding <= lim.force_hoist[1]):
        _fail("limits.force_hoist",
              f"the range {list(lim.force_hoist)} N cannot hold the payload at rest: that takes "
              f"F_l = -m_p g = {holding:.4g} N", source)
    p = s.planner
    if not (math.isfinite(p.dt) and p.dt > 0):
        _fail("planner.dt", f"must be positive, got {p.dt}", source)
    if not (math.isfinite(p.snap_weight) and p.snap_weight >= 0):
        _fail("planner.snap_weight", f"must be non-negative, got {p.snap_weight}", source)
    if not (math.isfinite(p.safety_margin) and p.safety_margin >= 0):
        _fail("planner.safety_margin", f"must be non-negative, got {p.safety_margin}", source)
    if p.rope_points < 2:
        _fail("planner.rope_points", f"needs at least 2 points (trolley and payload), got {p.rope_points}", source)
    _check_planner_ranges(s, source)
    names = set()
    for i, obstacle in enumerate(s.obstacles):
        label = f"obstacles[{i}]" + (f" ({obstacle.name})" if obstacle.name else "")
        shape_of(obstacle).check(obstacle, label, source)
        _check_obstacle_ranges(obstacle, label, source)
        if obstacle.name:
            if obstacle.name in names:
                _fail(f"{label}.name", f"duplicate obstacle name '{obstacle.name}'", source)
            names.add(obstacle.name)
    for name in ("start", "goal"):
        _check_rest_position(s, getattr(s, name), name, source)


def _check_obstacle_ranges(obstacle, label: str, source: str) -> None:
    """Every number of an obstacle, whatever its shape (a box's faces, a cylinder's center,
    radius and z), against :data:`RANGES` (its shape's ``check`` came first)."""
    for f in dataclasses.fields(obstacle):
        value = getattr(obstacle, f.name)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                _in_range(float(v), "obstacles[*].*", f"{label}.{f.name}", source)


def _check_payload_bounds(lim, source: str) -> None:
    """The optional payload workspace bounds: ordered, in range, and meeting the hanging
    payload's reach (the trolley's travel, the rope's length)."""
    reach = {"payload_x": lim.trolley_x, "payload_y": lim.trolley_y,
             "payload_z": [-lim.rope_length[1], -lim.rope_length[0]]}
    for name, (lo, hi) in reach.items():
        bound = getattr(lim, name)
        if bound is None:
            continue
        _check_range(bound, f"limits.{name}", source)
        for v in bound:
            _in_range(float(v), "limits.payload_x/y/z", f"limits.{name}", source)
        if bound[1] < lo or bound[0] > hi:
            _fail(f"limits.{name}", f"{list(bound)} leaves no room for the payload hanging below the trolley "
                                    f"(its reach on that axis: [{lo:g}, {hi:g}] m)", source)


def _check_crane_ranges(s, source: str) -> None:
    """The crane's numbers against :data:`RANGES` (the sign checks of :func:`validate` came
    first)."""
    c = s.crane
    for name in ("gravity", "mass_rail", "mass_trolley", "mass_payload",
                 "inertia_x", "inertia_y", "inertia_hoist"):
        _in_range(getattr(c, name), f"crane.{name}", f"crane.{name}", source)
    for axis, names in (("x", ("viscous_pos", "viscous_neg")), ("y", ("viscous_pos", "viscous_neg")),
                        ("hoist", ("viscous", "dry"))):
        for name in names:
            key = "crane.friction.*.dry*" if name == "dry" else "crane.friction.*.viscous*"
            _in_range(getattr(getattr(c.friction, axis), name), key, f"crane.friction.{axis}.{name}", source)


def _check_planner_ranges(s, source: str) -> None:
    """The planner settings against :data:`RANGES`, and the knot spacing against the shortest
    swing period (the sign checks of :func:`validate` came first)."""
    p = s.planner
    for name in ("dt", "snap_weight", "safety_margin", "rope_points"):
        _in_range(float(getattr(p, name)), f"planner.{name}", f"planner.{name}", source)
    l_min, g = float(s.limits.rope_length[0]), float(s.crane.gravity)
    period = 2.0 * math.pi * math.sqrt(l_min / g)
    if p.dt * MIN_SWING_INTERVALS > period:
        _fail("planner.dt", f"{p.dt:g} s leaves {period / p.dt:.3g} knot intervals over the shortest swing "
                            f"period 2 pi sqrt(L_min / g) = {period:.4g} s (limits.rope_length min {l_min:g} m, "
                            f"crane.gravity {g:g} m/s^2); the planner needs {MIN_SWING_INTERVALS}: "
                            f"dt at most {period / MIN_SWING_INTERVALS:.3g} s", source)


def check_rest_position(s, position, name: str, source: str = "") -> None:
    """Raise :class:`ScenarioError` (field ``name``) unless ``position`` [m] is a rest position
    of the payload in scenario ``s``, as its start and goal must be: inside the workspace and
    clear of every obstacle by the safety margin (payload and rope)."""
    _check_rest_position(s, position, name, source)


def _check_rest_position(s, position, name: str, source: str) -> None:
    """A rest position: inside the workspace and clear of every obstacle (payload and rope)."""
    _check_length(position, 3, name, source)
    x, y, z = (float(v) for v in position)
    lim = s.limits
    if not lim.trolley_x[0] <= x <= lim.trolley_x[1]:
        _fail(name, f"x = {x} m is outside the trolley travel limits.trolley_x {lim.trolley_x}", source)
    if not lim.trolley_y[0] <= y <= lim.trolley_y[1]:
        _fail(name, f"y = {y} m is outside the trolley travel limits.trolley_y {lim.trolley_y}", source)
    if not -lim.rope_length[1] <= z <= -lim.rope_length[0]:
        _fail(name, f"z = {z} m is outside the reach of the rope: at rest z must be in "
                    f"[-{lim.rope_length[1]}, -{lim.rope_length[0]}] (limits.rope_length)", source)
    for axis, value in zip("xyz", (x, y, z)):
        bound = getattr(lim, f"payload_{axis}")
        if bound is not None and not bound[0] <= value <= bound[1]:
            _fail(name, f"{axis} = {value} m is outside the payload workspace limits.payload_{axis} {bound}", source)
    margin = s.planner.safety_margin
    payload = np.array([x, y, z])
    trolley = np.array([x, y, 0.0])
    near = lower_bounds(s.obstacles, np.minimum(payload, trolley)[None], np.maximum(payload, trolley)[None]) < margin
    for i, obstacle in enumerate(s.obstacles):
        if not near[i]:  # its bounds are at least the margin from the payload and its rope
            continue
        label = obstacle.name or f"obstacles[{i}]"
        what = obstacle.shape  # "box", "cylinder", ...
        d_payload = float(point_distance(obstacle, payload))
        if d_payload < margin:
            where = "inside" if d_payload == 0 else f"{d_payload * 1000:.1f} mm from"
            _fail(name, f"the payload at {list(position)} is {where} {what} '{label}' "
                        f"(safety margin {margin * 1000:.1f} mm)", source)
        d_rope, _ = segment_distance(obstacle, trolley, payload)
        if float(d_rope) < margin:
            where = "passes through" if d_rope == 0 else f"passes {float(d_rope) * 1000:.1f} mm from"
            _fail(name, f"the hanging rope above {list(position)} {where} {what} '{label}' "
                        f"(safety margin {margin * 1000:.1f} mm)", source)
