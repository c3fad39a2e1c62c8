"""Cluttered layouts of the kind real cells have: slots in full-height walls, a goal
in a pocket, staggered walls with corridors, a maze, hanging beams over a low wall.

Each layout is the shared crane and limits of a built-in scenario (``three_obstacles`` or
``hoist_over``: the same crane, payload at rest 0.45 m or 0.60 m below the trolley) with its
own obstacles, start and goal. "Full height" walls reach z = -0.10 m, above the payload of
the shortest rope (z = -0.15 m): they cannot be hoisted over. Units: m.
"""

from __future__ import annotations

import dataclasses

from drake_crane.scenario import Box, Scenario, load_scenario, scenario_to_text
from drake_crane.shapes import Cylinder

TALL = (-0.75, -0.10)  # a wall the payload cannot be hoisted over
LOW = (-0.75, -0.40)  # a wall it can (with the rope shorter than 0.40 m - margin)
BEAM = (-0.32, -0.05)  # hung from above: the rope cannot pass through it


def _box(name, x, y, z=TALL) -> Box:
    return Box(name=name, x=list(x), y=list(y), z=list(z))


def slot(width: float, base: str = "three_obstacles") -> Scenario:
    """A full-height wall across the cell (x 0.22..0.28 m) with a slot of ``width`` [m] at
    y = 0.30 m; start and goal off the slot's axis, on either side."""
    s = load_scenario(base)
    depth = s.start[2]
    lo, hi = 0.30 - width / 2, 0.30 + width / 2
    return dataclasses.replace(
        s, name=f"slot_{width * 100:g}cm_{base}", start=[0.05, 0.12, depth], goal=[0.45, 0.48, depth],
        obstacles=[_box("wall_lower", (0.22, 0.28), (0.0, lo)), _box("wall_upper", (0.22, 0.28), (hi, 0.60))])


def pocket(width: float = 0.08, base: str = "three_obstacles") -> Scenario:
    """The goal at the bottom of a pocket ``width`` [m] wide and 0.2 m deep, closed by the
    workspace bound x = 0.5 m; open towards -x."""
    s = load_scenario(base)
    depth = s.start[2]
    lo, hi = 0.30 - width / 2, 0.30 + width / 2
    return dataclasses.replace(
        s, name=f"pocket_{width * 100:g}cm_{base}", start=[0.05, 0.50, depth], goal=[0.45, 0.30, depth],
        obstacles=[_box("pocket_lower", (0.30, 0.50), (lo - 0.06, lo)),
                   _box("pocket_upper", (0.30, 0.50), (hi, hi + 0.06))])


def corridors(gap: float = 0.08, base: str = "three_obstacles") -> Scenario:
    """Three staggered full-height walls along y with corridors ``gap`` [m] wide between them
    and 0.10 m openings at their alternate ends: the payload weaves through both corridors."""
    s = load_scenario(base)
    depth = s.start[2]
    t = 0.03
    x1 = 0.10
    x2 = x1 + t + gap
    x3 = x2 + t + gap
    return dataclasses.replace(
        s, name=f"corridors_{gap * 100:g}cm_{base}", start=[0.05, 0.05, depth], goal=[0.46, 0.30, depth],
        obstacles=[_box("wall_1", (x1, x1 + t), (0.0, 0.50)), _box("wall_2", (x2, x2 + t), (0.10, 0.60)),
                   _box("wall_3", (x3, x3 + t), (0.0, 0.50))])


def maze(gap: float = 0.08, base: str = "three_obstacles") -> Scenario:
    """A serpentine of four full-height walls along x, corridors ``gap`` [m] wide, 0.08 m
    openings at alternate ends; start at one end, goal at the other."""
    s = load_scenario(base)
    depth = s.start[2]
    t = 0.03
    walls = []
    y = 0.12
    for k in range(4):
        x = (0.0, 0.42) if k % 2 == 0 else (0.08, 0.50)
        walls.append(_box(f"maze_{k + 1}", x, (y, y + t)))
        y += t + gap
    return dataclasses.replace(s, name=f"maze_{gap * 100:g}cm_{base}", start=[0.05, 0.05, depth],
                               goal=[0.45, 0.55, depth], obstacles=walls)


def beams(gap: float = 0.06, base: str = "hoist_over") -> Scenario:
    """A low wall across the cell, hoistable, under two hanging beams that leave a gap of
    ``gap`` [m] over it: the payload must rise over the wall exactly there."""
    s = load_scenario(base)
    depth = s.start[2]
    lo, hi = 0.30 - gap / 2, 0.30 + gap / 2
    return dataclasses.replace(
        s, name=f"beams_{gap * 100:g}cm_{base}", start=[0.05, 0.20, depth], goal=[0.45, 0.40, depth],
        obstacles=[_box("low_wall", (0.22, 0.28), (0.0, 0.60), LOW),
                   _box("beam_lower", (0.18, 0.32), (0.0, lo), BEAM),
                   _box("beam_upper", (0.18, 0.32), (hi, 0.60), BEAM)])


def write(scenario: Scenario, path) -> str:
    """The layout as a scenario YAML file (for the CLI); returns the path."""
    with open(path, "w") as f:
        f.write(scenario_to_text(scenario))
    return str(path)


LAYOUTS = {
    "slot 4 cm": lambda: slot(0.04),
    "slot 6 cm": lambda: slot(0.06),
    "slot 8 cm": lambda: slot(0.08),
    "slot 6 cm (hoist_over)": lambda: slot(0.06, "hoist_over"),
    "pocket 6 cm": lambda: pocket(0.06),
    "pocket 8 cm (hoist_over)": lambda: pocket(0.08, "hoist_over"),
    "corridors 8 cm": lambda: corridors(0.08),
    "corridors 8 cm (hoist_over)": lambda: corridors(0.08, "hoist_over"),
    "maze 8 cm": lambda: maze(0.08),
    "beams 6 cm (hoist_over)": lambda: beams(0.06),
}


def _column(name, center, radius, z=TALL) -> Cylinder:
    return Cylinder(name=name, center=list(center), radius=radius, z=list(z))


def columns(base: str = "three_obstacles") -> Scenario:
    """Four full-height columns (radius 3-5 cm) between a start and a goal on a diagonal."""
    s = load_scenario(base)
    return dataclasses.replace(s, name=f"columns_{base}", obstacles=[
        _column("column_a", (0.15, 0.20), 0.04), _column("column_b", (0.25, 0.35), 0.05),
        _column("column_c", (0.35, 0.20), 0.04), _column("column_d", (0.38, 0.45), 0.03)])


def tank(base: str = "three_obstacles") -> Scenario:
    """A full-height tank of radius 12 cm on the line from the start to the goal."""
    s = load_scenario(base)
    depth = s.start[2]
    return dataclasses.replace(s, name=f"tank_{base}", start=[0.05, 0.30, depth], goal=[0.45, 0.30, depth],
                               obstacles=[_column("tank", (0.25, 0.30), 0.12)])


def gate(gap: float = 0.06, base: str = "three_obstacles") -> Scenario:
    """A full-height wall across the cell with a gate between two posts (radius 3 cm) ``gap``
    [m] apart (edge to edge) at y = 0.30 m."""
    s = load_scenario(base)
    depth = s.start[2]
    r = 0.03
    lo, hi = 0.30 - gap / 2 - r, 0.30 + gap / 2 + r  # the posts' axes
    return dataclasses.replace(
        s, name=f"gate_{gap * 100:g}cm_{base}", start=[0.05, 0.12, depth], goal=[0.45, 0.48, depth],
        obstacles=[_box("wall_lower", (0.235, 0.265), (0.0, lo)), _column("post_lower", (0.25, lo), r),
                   _column("post_upper", (0.25, hi), r), _box("wall_upper", (0.235, 0.265), (hi, 0.60))])


def silo() -> Scenario:
    """hoist_over with a full-height silo (radius 6 cm) behind its wall, beside the goal."""
    s = load_scenario("hoist_over")
    return dataclasses.replace(s, name="silo_hoist_over",
                               obstacles=[*s.obstacles, _column("silo", (0.36, 0.16), 0.06)])


def cylinder_layouts() -> dict:
    """The cylinder layouts by name (each a function returning the scenario)."""
    return {"columns": columns, "tank": tank, "gate 6 cm": gate, "silo (hoist_over)": silo,
            "gate 1.5 cm (closed)": lambda: gate(0.015)}
