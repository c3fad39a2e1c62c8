"""The physical checks of a loaded scenario (:func:`validate`): positive masses, ordered
ranges, non-negative friction inside the travel, a hoist range that can hold the payload,
planner settings, obstacle names, and rest positions inside the reach and clear of every
obstacle. Each failure is a :class:`ScenarioError` naming the field (the loader's messages)."""

from __future__ import annotations

import math

import numpy as np

from .errors import ScenarioError
from .polynomial import polynomial
from .shapes import check_length as _check_length
from .shapes import check_range as _check_range
from .shapes import point_distance, segment_distance, shape_of
from .shapes.broad import lower_bounds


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
                      f"{axis}_t = {where:.4g} m inside the travel range {list(travel)}", source)
    for name in ("viscous", "dry"):
        value = getattr(c.friction.hoist, name)
        if not (math.isfinite(value) and value >= 0):
            _fail(f"crane.friction.hoist.{name}", f"must be a non-negative number, got {value}", source)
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
    names = set()
    for i, obstacle in enumerate(s.obstacles):
        label = f"obstacles[{i}]" + (f" ({obstacle.name})" if obstacle.name else "")
        shape_of(obstacle).check(obstacle, label, source)
        if obstacle.name:
            if obstacle.name in names:
                _fail(f"{label}.name", f"duplicate obstacle name '{obstacle.name}'", source)
            names.add(obstacle.name)
    for name in ("start", "goal"):
        _check_rest_position(s, getattr(s, name), name, source)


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
