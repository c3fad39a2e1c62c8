"""Meshcat visualization of the crane: scene, live visualizer, replay, static HTML, ``view``.

Everything is drawn in the paper's coordinates (ERRATA): X along the rails, trolley plane
z = 0, payload below (z < 0). Units are metres and seconds.

Scene tree (each folder can be toggled in the Meshcat control panel)

* ``/workspace``: floor, runway rails along X with posts, the limits as a wire box,
  start and goal markers, and a legend.
* ``/obstacles/<name>``: translucent blue boxes with their names as 3-D text (``box_<i>``
  for an unnamed box, as in the simulation metrics).
* ``/plan``: planned payload path (green tube), trolley path (thin line at z = 0), and
  ``/plan/crane``: the planned crane (solid when there is no simulation, else a faint
  "ghost"). With several plans (by model): ``/plan/<name>/...`` in the model's colour.
* ``/sim/<name>`` (``CM``, ``SM``, ``NFM``, ...): simulated payload path and crane in the
  simulation's colour (CM orange, SM magenta, NFM yellow); ``/sim/<name>/collisions/<box>``
  is a red copy of the box, visible while that simulation collides with the box.
* ``/live``: the crane drawn by :class:`CraneVisualizer` during a running simulation.

The replay is one Meshcat animation (play/pause/scrub under "Animations" in the control
panel); each folder above can be hidden in the panel's scene tree.

Collision metrics read from ``Simulation.metrics`` (:func:`collision_intervals`): the
metrics decide *which* boxes were hit; the red box is then shown while the simulation's
own samples (payload and rope) are inside it (:func:`sampled_collision_intervals`), or
from the reported times if the samples show none. Accepted shapes of
``metrics["collisions"]``:

* the simulator's: ``{"boxes": {name: {"payload": part, "rope": part}}, ...}`` with
  ``part = {"samples": n, "first_time": t or null, ...}`` (n = 0 means no collision);
* ``{name: entry}`` or ``[{"box"|"name"|"obstacle": name, ...entry}]``, where an entry
  is a number (a time), a list of times or of [t0, t1], or a mapping with
  ``"intervals"``, ``"times"``, ``"first_time"``/``"time"``/``"start"``,
  ``"last_time"``/``"end"``; ``"collided": false``, ``"samples": 0`` or ``"count": 0``
  mean no collision. Anything else is ignored.
"""

from __future__ import annotations

import math
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import Cylinder, Meshcat, MeshcatAnimation, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from .dynamics import STATE_SIZE, payload_position_from_state
from .errors import UserInputError
from .flatness import trolley_coordinates
from .geometry import box_bounds, point_box_distance, segment_box_distance
from .io import Plan, Simulation, load_plan, load_simulation, write_text_atomic
from .scenario import Scenario, scenario_from_text

# --- Style (distinct hues so people and the browser test can tell the parts apart) ------
OBSTACLE_COLOR = Rgba(0.15, 0.35, 1.0, 0.45)
COLLISION_COLOR = Rgba(1.0, 0.0, 0.0, 0.85)
PLAN_COLOR = Rgba(0.05, 0.75, 0.2, 1.0)
GHOST_OPACITY = 0.3
SIM_COLORS = {"CM": Rgba(1.0, 0.45, 0.0, 1.0),  # orange
              "SM": Rgba(0.85, 0.1, 0.85, 1.0),  # magenta
              "NFM": Rgba(0.95, 0.85, 0.0, 1.0)}  # yellow
EXTRA_COLORS = (Rgba(0.0, 0.8, 0.8, 1.0), Rgba(0.55, 0.3, 0.1, 1.0), Rgba(0.5, 0.5, 0.5, 1.0))
LIVE_COLOR = Rgba(1.0, 0.45, 0.0, 1.0)
FRAME_COLOR = Rgba(0.35, 0.35, 0.4, 1.0)
FLOOR_COLOR = Rgba(0.82, 0.82, 0.8, 1.0)
LIMITS_COLOR = Rgba(0.2, 0.2, 0.2, 1.0)
TEXT_COLOR = Rgba(0.1, 0.1, 0.15, 1.0)

PAYLOAD_RADIUS = 0.025  # [m] (drawing only; the planner treats the payload as a point)
ROPE_RADIUS = 0.003  # [m]
TROLLEY_SIZE = (0.05, 0.05, 0.025)  # [m]
BEAM_WIDTH = 0.014  # [m] cross-section of the moving rail and the runway rails
TEXT_HEIGHT = 0.03  # [m] height of capital letters of labels
DEFAULT_FPS = 30.0  # animation keyframes per second of scene time
MAX_LINE_POINTS = 4000


def sim_color(name: str, index: int = 0) -> Rgba:
    """Colour of a simulation: fixed for CM/SM/NFM, then a small cycle."""
    return SIM_COLORS.get(name.upper(), EXTRA_COLORS[index % len(EXTRA_COLORS)])


def _with_alpha(c: Rgba, a: float) -> Rgba:
    return Rgba(c.r(), c.g(), c.b(), a)


def _path_name(name: str) -> str:
    """A Meshcat-path-safe name (no slashes or spaces)."""
    clean = re.sub(r"[^A-Za-z0-9_.+-]+", "_", str(name)).strip("_")
    return clean or "unnamed"


# --- Geometry of the scene -----------------------------------------------------------------

def floor_height(scenario: Scenario) -> float:
    """z of the floor [m]: below the longest rope and every obstacle."""
    lows = [-scenario.limits.rope_length[1]] + [b.z[0] for b in scenario.obstacles]
    return float(min(lows))


def workspace_bounds(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Corners of the drawn workspace limits [m]: trolley travel in X/Y, rope reach in z."""
    lim = scenario.limits
    lo = np.array([lim.trolley_x[0], lim.trolley_y[0], -lim.rope_length[1]])
    hi = np.array([lim.trolley_x[1], lim.trolley_y[1], 0.0])
    return lo, hi


def scene_bounds(scenario: Scenario, panels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Corners [m] of what the camera must see: the workspace down to the floor, for
    ``panels`` copies side by side along X (see :func:`panel_spacing`)."""
    lo, hi = workspace_bounds(scenario)
    lo[2] = floor_height(scenario)
    hi[0] += (panels - 1) * panel_spacing(scenario)
    return lo, hi


def panel_spacing(scenario: Scenario) -> float:
    """Distance [m] along X between side-by-side copies of the scene."""
    x0, x1 = scenario.limits.trolley_x
    return (x1 - x0) + 0.35


DEFAULT_FOV = 75.0  # Meshcat's vertical field of view [deg]
PANELS_FOV = 30.0  # narrower for side-by-side panels: less perspective distortion [deg]


def camera_for(lo: np.ndarray, hi: np.ndarray, panel_size: float | None = None,
               fov: float = DEFAULT_FOV) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) [m] framing the box [lo, hi] (of panels of diagonal
    ``panel_size`` [m] side by side along X, if given) with a vertical ``fov`` [deg].

    A view from -Y (slightly from -X), about 40 degrees above the trolley plane: X runs to
    the right, Y away from the viewer, and walls normal to X are seen nearly edge-on, so
    they hide little of the payload.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    center = 0.5 * (lo + hi)
    size = float(np.linalg.norm(hi - lo))
    direction = np.array([-0.12, -1.0, 0.8])
    direction /= np.linalg.norm(direction)
    if panel_size is not None:  # wide: the width sets the distance (~100 deg horizontal view)
        size = max(panel_size, 0.68 * float(hi[0] - lo[0]))
    target = center + np.array([0.03 * size, 0.0, -0.05 * size])
    distance = 0.9 * size * math.tan(math.radians(DEFAULT_FOV) / 2) / math.tan(math.radians(fov) / 2)
    return target + distance * direction, target


def default_camera(scenario: Scenario, panels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) in world [m] that frames the whole workspace (all panels)."""
    if panels <= 1:
        return camera_for(*scene_bounds(scenario))
    lo, hi = scene_bounds(scenario)
    return camera_for(*scene_bounds(scenario, panels), panel_size=float(np.linalg.norm(hi - lo)),
                      fov=PANELS_FOV)


def label_rotation(camera: np.ndarray, target: np.ndarray) -> RotationMatrix:
    """Orientation of text labels: planes facing the camera, upright."""
    normal = (camera - target) / np.linalg.norm(camera - target)  # local +z
    up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal  # local +y: world z in the plane
    up /= np.linalg.norm(up)
    right = np.cross(up, normal)  # local +x: reading direction
    return RotationMatrix(np.column_stack([right, up, normal]))


def crane_poses(state: np.ndarray) -> dict[str, RigidTransform]:
    """Poses of the moving parts for one plant state (10,), relative to the crane folder.

    Keys: ``bridge`` (moving rail, at x_t), ``trolley`` ([x_t, y_t, 0]), ``rope`` (at the
    trolley, its -z axis along the rope; scale z by L), ``payload``.
    """
    s = np.asarray(state, dtype=float)
    x_t, y_t, a, b = s[0], s[2], s[6], s[8]
    payload = payload_position_from_state(s)
    # R = Ry(-b) Rx(pi/2 - a) maps -z onto the rope direction (sa sb, ca, -sa cb).
    c, sn = math.cos(math.pi / 2 - a), math.sin(math.pi / 2 - a)
    rx = np.array([[1, 0, 0], [0, c, -sn], [0, sn, c]])
    cb, sb = math.cos(-b), math.sin(-b)
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    return {"bridge": RigidTransform([x_t, 0.0, 0.0]),
            "trolley": RigidTransform([x_t, y_t, 0.0]),
            "rope": RigidTransform(RotationMatrix(ry @ rx), [x_t, y_t, 0.0]),
            "payload": RigidTransform(payload)}


# --- Text labels as triangle meshes ---------------------------------------------------------

@lru_cache(maxsize=256)
def _text_bitmap(text: str) -> np.ndarray:
    """Boolean bitmap (rows top-down) of ``text`` in DejaVu Sans Bold, ~40 px capitals."""
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    font = FT2Font(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans",
                                                                      weight="bold")))
    font.set_size(40, 72)
    font.set_text(text, 0.0)
    font.draw_glyphs_to_bitmap(antialiased=False)
    image = np.asarray(font.get_image())
    return image > 127


def text_mesh(text: str, height: float = TEXT_HEIGHT, *, left: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (3, N) and faces (3, M) of flat text in the local x-y plane.

    Centred on the origin, or starting at it (``left``).

    Built from one quad per horizontal run of lit pixels; ``height`` is the bitmap
    height in metres (about the capital height).
    """
    bitmap = _text_bitmap(text)
    rows, cols = bitmap.shape
    if rows == 0 or not bitmap.any():
        return np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32)
    pixel = height / rows
    vertices, faces = [], []
    for r in range(rows):
        line = np.concatenate([[False], bitmap[r], [False]]).astype(np.int8)
        starts = np.flatnonzero(np.diff(line) == 1)
        ends = np.flatnonzero(np.diff(line) == -1)
        y0, y1 = (rows - r - 1) * pixel, (rows - r) * pixel
        for c0, c1 in zip(starts, ends):
            x0, x1 = c0 * pixel, c1 * pixel
            k = len(vertices)
            vertices += [(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)]
            faces += [(k, k + 1, k + 2), (k, k + 2, k + 3)]
    v = np.array(vertices, dtype=float).T
    v[0] -= 0.0 if left else cols * pixel / 2
    v[1] -= rows * pixel / 2
    return np.asfortranarray(v), np.asfortranarray(np.array(faces, dtype=np.int32).T)


def add_label(meshcat: Meshcat, path: str, text: str, position, rotation: RotationMatrix,
              color: Rgba = TEXT_COLOR, height: float = TEXT_HEIGHT, *, left: bool = False) -> None:
    """3-D text at ``position`` [m] (its centre, or its left end if ``left``), in the plane
    given by ``rotation``."""
    vertices, faces = text_mesh(text, height, left=left)
    if faces.shape[1] == 0:
        return
    meshcat.SetTriangleMesh(path, vertices, faces, color)
    meshcat.SetTransform(path, RigidTransform(rotation, np.asarray(position, dtype=float)))


# --- Scene -------------------------------------------------------------------------------------

def _set_box(meshcat: Meshcat, path: str, lo, hi, color: Rgba) -> None:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = np.maximum(hi - lo, 1e-4)
    meshcat.SetObject(path, BoxShape(*size), color)
    meshcat.SetTransform(path, RigidTransform(0.5 * (lo + hi)))


def _box_edges(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (3, 12) of the edges of an axis-aligned box."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    start = np.array([corners[i] for i, _ in pairs]).T
    end = np.array([corners[j] for _, j in pairs]).T
    return np.asfortranarray(start), np.asfortranarray(end)


def build_scene(meshcat: Meshcat, scenario: Scenario, *, labels: bool = True,
                legend: Mapping[str, Rgba] | None = None, camera: bool = True, prefix: str = "",
                view: tuple[np.ndarray, np.ndarray] | None = None) -> list[str]:
    """Draw the static scene: floor, runway, workspace limits, start/goal, obstacles.

    ``legend`` maps names (e.g. ``plan``, ``CM``) to colours for a 3-D legend. Sets the
    camera pose ``view`` = (camera, target) (default: :func:`default_camera`) if
    ``camera``; labels face it. ``prefix`` puts the whole scene under that path (for
    side-by-side copies). Returns the Meshcat paths it created.
    """
    paths: list[str] = []
    lim = scenario.limits
    x0, x1 = lim.trolley_x
    y0, y1 = lim.trolley_y
    z_floor = floor_height(scenario)
    pad = 0.06
    view = view or default_camera(scenario)
    rot = label_rotation(*view)
    P = prefix.rstrip("/")

    if not P:
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetTransform("/Axes", np.diag([0.2, 0.2, 0.2, 1.0]))  # 0.1 m axes at the origin
    _set_box(meshcat, f"{P}/workspace/floor", [x0 - pad, y0 - pad, z_floor - 0.006],
             [x1 + pad, y1 + pad, z_floor - 0.001], FLOOR_COLOR)
    paths.append(f"{P}/workspace/floor")
    # Runway rails along X (fixed), beside the trolley travel in Y, on four posts.
    z_rail = 0.5 * BEAM_WIDTH + 0.012
    for side, y in (("left", y0 - pad / 2), ("right", y1 + pad / 2)):
        p = f"{P}/workspace/runway/rail_{side}"
        _set_box(meshcat, p, [x0 - pad, y - BEAM_WIDTH / 2, z_rail - BEAM_WIDTH / 2],
                 [x1 + pad, y + BEAM_WIDTH / 2, z_rail + BEAM_WIDTH / 2], FRAME_COLOR)
        paths.append(p)
        for end, x in (("start", x0 - pad), ("end", x1 + pad)):
            p = f"{P}/workspace/runway/post_{side}_{end}"
            _set_box(meshcat, p, [x - 0.006, y - 0.006, z_floor], [x + 0.006, y + 0.006, z_rail],
                     FRAME_COLOR)
            paths.append(p)
    # Workspace limits: trolley travel x reach of the rope.
    lo, hi = workspace_bounds(scenario)
    start, end = _box_edges(lo, hi)
    meshcat.SetLineSegments(f"{P}/workspace/limits", start, end, 1.0, LIMITS_COLOR)
    paths.append(f"{P}/workspace/limits")
    for name, position, color in (("start", scenario.start, Rgba(0.3, 0.3, 0.3, 0.6)),
                                  ("goal", scenario.goal, Rgba(0.05, 0.6, 0.15, 0.6))):
        p = f"{P}/workspace/{name}"
        meshcat.SetObject(p, Sphere(0.6 * PAYLOAD_RADIUS), color)
        meshcat.SetTransform(p, RigidTransform(np.asarray(position, float)))
        paths.append(p)
        if labels:
            add_label(meshcat, f"{P}/workspace/{name}_label", name,
                      np.asarray(position, float) + [0, 0, -0.045], rot, TEXT_COLOR, 0.8 * TEXT_HEIGHT)
            paths.append(f"{P}/workspace/{name}_label")
    # Obstacles with their names.
    for i, box in enumerate(scenario.obstacles):
        name = _path_name(box.name or f"box_{i}")
        blo, bhi = box_bounds(box)
        _set_box(meshcat, f"{P}/obstacles/{name}/box", blo, bhi, OBSTACLE_COLOR)
        paths.append(f"{P}/obstacles/{name}/box")
        if labels:  # above the crane frame (nothing hides it there), with a leader line
            top = np.array([0.5 * (blo[0] + bhi[0]), 0.5 * (blo[1] + bhi[1]), bhi[2]])
            tag = np.array([top[0], top[1], max(top[2], 0.0) + 0.07 + 0.02 * (i % 2)])
            add_label(meshcat, f"{P}/obstacles/{name}/label", box.name or name, tag + [0, 0, 0.012], rot)
            meshcat.SetLine(f"{P}/obstacles/{name}/leader", np.asfortranarray(np.column_stack([top, tag])),
                            1.0, _with_alpha(OBSTACLE_COLOR, 1.0))
            paths += [f"{P}/obstacles/{name}/label", f"{P}/obstacles/{name}/leader"]
    if legend and labels:
        base = np.array([x1 + 0.08, y0 - 0.1, -0.02])
        for k, (name, color) in enumerate(legend.items()):
            p = f"{P}/workspace/legend/{_path_name(name)}"
            add_label(meshcat, p, name, base + rot.matrix() @ [0.0, -0.045 * k, 0.0], rot,
                      _with_alpha(color, 1.0), TEXT_HEIGHT, left=True)
            paths.append(p)
    if camera:
        meshcat.SetCameraPose(*view)
    return paths


SCENE_FOLDERS = ("/workspace", "/obstacles", "/plan", "/sim", "/live")


def clear_scene(meshcat: Meshcat) -> None:
    """Delete everything this module draws (the folders in ``SCENE_FOLDERS``)."""
    for folder in SCENE_FOLDERS:
        meshcat.Delete(folder)


def add_crane(meshcat: Meshcat, path: str, scenario: Scenario, color: Rgba, *,
              opacity: float = 1.0) -> list[str]:
    """Draw the moving crane (rail, trolley, rope, payload) under ``path``.

    The payload sphere has ``color``; the frame parts are grey. ``opacity`` < 1 draws a
    ghost. Returns the paths of the moving parts (animate them with :func:`crane_poses`).
    """
    lim = scenario.limits
    y0, y1 = lim.trolley_y
    pad = 0.06
    grey = _with_alpha(FRAME_COLOR, opacity)
    tint = _with_alpha(color, opacity)
    beam_len = (y1 - y0) + pad + BEAM_WIDTH
    z_rail = 0.5 * BEAM_WIDTH + 0.012
    meshcat.SetObject(f"{path}/bridge/beam", BoxShape(1.5 * BEAM_WIDTH, beam_len, BEAM_WIDTH), grey)
    meshcat.SetTransform(f"{path}/bridge/beam", RigidTransform([0.0, 0.5 * (y0 + y1), z_rail]))
    meshcat.SetObject(f"{path}/trolley/body", BoxShape(*TROLLEY_SIZE),
                      _with_alpha(Rgba(0.25, 0.25, 0.3, 1.0), opacity))
    meshcat.SetTransform(f"{path}/trolley/body", RigidTransform([0.0, 0.0, 0.004]))
    meshcat.SetObject(f"{path}/rope/line", Cylinder(ROPE_RADIUS, 1.0),
                      _with_alpha(Rgba(0.15, 0.15, 0.15, 1.0), opacity))
    meshcat.SetTransform(f"{path}/rope/line", RigidTransform([0.0, 0.0, -0.5]))
    meshcat.SetObject(f"{path}/payload/sphere", Sphere(PAYLOAD_RADIUS), tint)
    return [f"{path}/{part}" for part in ("bridge", "trolley", "rope", "payload")]


def set_crane_state(meshcat: Meshcat, path: str, state: np.ndarray,
                    time_in_recording: float | None = None) -> None:
    """Move the crane drawn by :func:`add_crane` to ``state`` (10,) now (and into a recording)."""
    for part, pose in crane_poses(state).items():
        meshcat.SetTransform(f"{path}/{part}", pose, time_in_recording)
    # SetTransform resets the scale; the rope is a unit cylinder stretched to L.
    meshcat.SetProperty(f"{path}/rope", "scale", [1.0, 1.0, max(float(state[4]), 1e-6)],
                        time_in_recording)


def _animate_crane(animation: MeshcatAnimation, path: str, states: np.ndarray) -> None:
    for k, state in enumerate(states):
        for part, pose in crane_poses(state).items():
            animation.SetTransform(k, f"{path}/{part}", pose)
        animation.SetProperty(k, f"{path}/rope", "scale", [1.0, 1.0, max(float(state[4]), 1e-6)])


def tube_mesh(points: np.ndarray, radius: float = 0.0025, sides: int = 6,
              max_points: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (3, N) and faces (3, M) of a tube of ``radius`` [m] along a polyline (n, 3).

    WebGL draws lines one pixel wide; a tube stays visible at any zoom.
    """
    p = np.asarray(points, dtype=float)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) > max_points:
        p = p[np.unique(np.linspace(0, len(p) - 1, max_points).round().astype(int))]
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6])
    p = p[keep]
    if len(p) < 2:
        return np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32)
    tangent = np.gradient(p, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    # Rotation-minimizing frame: parallel transport of a normal along the tangents.
    normals = np.empty_like(p)
    seed = np.array([0.0, 0.0, 1.0]) if abs(tangent[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(tangent[0], seed)
    for i in range(len(p)):
        n = n - np.dot(n, tangent[i]) * tangent[i]
        n /= max(np.linalg.norm(n), 1e-12)
        normals[i] = n
    binormals = np.cross(tangent, normals)
    angles = 2 * np.pi * np.arange(sides) / sides
    ring = (np.cos(angles)[None, :, None] * normals[:, None, :]
            + np.sin(angles)[None, :, None] * binormals[:, None, :])
    vertices = (p[:, None, :] + radius * ring).reshape(-1, 3)
    faces = []
    for i in range(len(p) - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            c, d = a + sides, b + sides
            faces += [(a, b, d), (a, d, c)]
    return np.asfortranarray(vertices.T), np.asfortranarray(np.array(faces, dtype=np.int32).T)


def _set_path(meshcat: Meshcat, path: str, points: np.ndarray, color: Rgba,
              radius: float = 0.0025) -> None:
    """A trajectory drawn as a thin tube (falls back to a line for < 2 distinct points)."""
    vertices, faces = tube_mesh(points, radius)
    if faces.shape[1]:
        meshcat.SetTriangleMesh(path, vertices, faces, color)
    elif _line(points).shape[1] >= 2:
        meshcat.SetLine(path, _line(points), 2.0, color)


def _line(points: np.ndarray) -> np.ndarray:
    """(3, n) Fortran-ordered vertices, thinned to at most MAX_LINE_POINTS."""
    p = np.asarray(points, dtype=float)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) > MAX_LINE_POINTS:
        keep = np.unique(np.linspace(0, len(p) - 1, MAX_LINE_POINTS).round().astype(int))
        p = p[keep]
    return np.asfortranarray(p.T)


# --- Trajectories ------------------------------------------------------------------------------

def plan_states(plan: Plan, times, gravity: float) -> np.ndarray:
    """Plant states (..., 10) of the plan at ``times`` [s], exact from the quartic pieces.

    Before 0 and after T the crane is at rest at the start / goal.
    """
    times = np.asarray(times, dtype=float)
    x_t, y_t, L, alpha, beta = trolley_coordinates(plan.derivatives_at(times), gravity)
    return np.stack([x_t.v, x_t.d, y_t.v, y_t.d, L.v, L.d, alpha.v, alpha.d, beta.v, beta.d], axis=-1)


def plan_payload(plan: Plan, times) -> np.ndarray:
    """Planned payload positions (..., 3) [m] at ``times`` [s]."""
    return plan.derivatives_at(times)[..., 0]


def simulation_states(sim: Simulation, times) -> np.ndarray:
    """Simulated states (..., 10) linearly interpolated at ``times``; held beyond the ends.

    Samples with non-finite values (a diverged run) are skipped.
    """
    t = np.asarray(sim.t, dtype=float)
    states = np.asarray(sim.states, dtype=float)
    good = np.isfinite(t) & np.all(np.isfinite(states), axis=1)
    t, states = t[good], states[good]
    times = np.asarray(times, dtype=float)
    if len(t) == 0:
        return np.full(times.shape + (STATE_SIZE,), np.nan)
    return np.stack([np.interp(times, t, states[:, i]) for i in range(STATE_SIZE)], axis=-1)


def _as_float(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    merged: list[tuple[float, float]] = []
    for t0, t1 in sorted(intervals):
        if merged and t0 <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], t1))
        else:
            merged.append((t0, t1))
    return merged


def _is_list(value) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes))


def collision_intervals(metrics: Mapping | None, duration: float,
                        min_length: float = 0.25) -> dict[str, list[tuple[float, float]]]:
    """Per box name, the collision time intervals [s] that ``metrics`` reports.

    Reads ``metrics["collisions"]`` defensively (module docstring lists the accepted
    shapes). A lone time t becomes [t, t + ``min_length``] so that the red box stays
    visible long enough to be seen. Boxes reported without collision are left out.
    """
    if not isinstance(metrics, Mapping):
        return {}
    raw = metrics.get("collisions", {})
    if isinstance(raw, Mapping) and isinstance(raw.get("boxes"), Mapping):
        raw = raw["boxes"]
    entries: list[tuple[str, object]] = []
    if isinstance(raw, Mapping):
        entries = [(str(k), v) for k, v in raw.items()]
    elif _is_list(raw):
        for item in raw:
            if isinstance(item, Mapping):
                name = item.get("box", item.get("name", item.get("obstacle")))
                if name is not None:
                    entries.append((str(name), item))
    out: dict[str, list[tuple[float, float]]] = {}

    def add(name: str, t0, t1=None) -> None:
        t0 = _as_float(t0)
        if t0 is None:
            return
        t1 = _as_float(t1)
        t1 = t0 + min_length if t1 is None else max(t1, t0 + min_length)
        out.setdefault(name, []).append((max(t0, 0.0), min(t1, max(duration, t0 + min_length))))

    def read(name: str, entry) -> None:
        if isinstance(entry, bool) or entry is None:
            return
        if isinstance(entry, (int, float)):
            add(name, entry)
        elif _is_list(entry):
            for t in entry:
                if _is_list(t) and len(t) == 2:
                    add(name, t[0], t[1])
                else:
                    add(name, t)
        elif isinstance(entry, Mapping):
            parts = [entry[k] for k in ("payload", "rope") if isinstance(entry.get(k), Mapping)]
            if parts:  # {"payload": {...}, "rope": {...}}
                for part in parts:
                    read(name, part)
                return
            if entry.get("collided", True) is False or any(
                    entry.get(k, 1) == 0 for k in ("samples", "count")):
                return
            if _is_list(entry.get("intervals")) and entry["intervals"]:
                read(name, list(entry["intervals"]))
            elif _is_list(entry.get("times")) and entry["times"]:
                read(name, list(entry["times"]))
            else:
                first = next((entry[k] for k in ("first_time", "time", "start") if k in entry), None)
                last = next((entry[k] for k in ("last_time", "end") if k in entry), None)
                add(name, first, last)

    for name, entry in entries:
        read(name, entry)
    return {name: _merge(intervals) for name, intervals in out.items() if intervals}


def sampled_collision_intervals(sim: Simulation, box, rope_points_count: int = 20,
                                min_length: float = 0.25) -> list[tuple[float, float]]:
    """Intervals [s] in which the simulation's payload or rope is inside ``box``.

    Computed from the samples (payload point and ``rope_points_count`` rope points), each
    interval lasting at least ``min_length``; used to refine what the metrics report.
    """
    if len(sim.t) == 0:
        return []
    lo, hi = box_bounds(box)
    trolley = np.column_stack([sim.states[:, 0], sim.states[:, 2], np.zeros(len(sim.t))])
    w = np.linspace(0.0, 1.0, rope_points_count)[None, :, None]
    points = (1 - w) * trolley[:, None, :] + w * np.asarray(sim.payload, float)[:, None, :]
    inside = np.any(np.all((points > lo) & (points < hi), axis=-1), axis=1)
    if not inside.any():
        return []
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    t = np.asarray(sim.t, float)
    return _merge([(float(t[a]), max(float(t[b]), float(t[a]) + min_length))
                   for a, b in zip(starts, ends)])


@dataclass
class ReplayInfo:
    """What :func:`replay` sent to Meshcat."""

    duration: float  # animation length [s]
    fps: float  # keyframes per second (duration * fps = frames - 1 exactly)
    frames: int  # number of keyframes
    paths: list[str] = field(default_factory=list)
    simulations: list[str] = field(default_factory=list)  # names under /sim
    collisions: dict[str, dict[str, list[tuple[float, float]]]] = field(default_factory=dict)


def simulation_name(sim: Simulation, fallback: str) -> str:
    """A simulation's display name: ``metrics["model"]``, ``extras["model"]`` or
    ``extras["plan_model"]`` (the friction model its plan was made with), else ``fallback``."""
    model = sim.metrics.get("model") if isinstance(sim.metrics, Mapping) else None
    for key in ("model", "plan_model"):
        if not model and key in sim.extras:
            model = str(sim.extras[key])
    return str(model) if model else fallback


def _unique(items) -> dict:
    named: dict = {}
    for name, value in items:
        base = key = _path_name(name)
        k = 2
        while key in named:
            key = f"{base}_{k}"
            k += 1
        named[key] = value
    return named


def _name_simulations(simulations) -> dict[str, Simulation]:
    if simulations is None:
        return {}
    if isinstance(simulations, Simulation):
        simulations = [simulations]
    if isinstance(simulations, Mapping):
        return _unique(simulations.items())
    return _unique((simulation_name(sim, f"sim{i}"), sim) for i, sim in enumerate(simulations))


def _draw_plan(meshcat: Meshcat, animation: MeshcatAnimation, base: str, scenario: Scenario,
               plan: Plan, color: Rgba, *, ghost: bool, radius: float, times: np.ndarray,
               show_time: float) -> list[str]:
    """Planned payload path, trolley path and (ghost) crane under ``base``."""
    g = scenario.crane.gravity
    dense = np.linspace(0.0, plan.duration, min(MAX_LINE_POINTS, max(200, int(plan.duration * 200))))
    _set_path(meshcat, f"{base}/path", plan_payload(plan, dense), color, radius=radius)
    trolley = plan_states(plan, dense, g)[:, [0, 2]]
    meshcat.SetLine(f"{base}/trolley_path", _line(np.column_stack([trolley, np.zeros(len(trolley))])),
                    1.0, _with_alpha(color, 0.5))
    if ghost:
        paths = add_crane(meshcat, f"{base}/crane", scenario, color, opacity=GHOST_OPACITY)
    else:
        paths = add_crane(meshcat, f"{base}/crane", scenario, color)
    _animate_crane(animation, f"{base}/crane", plan_states(plan, times, g))
    set_crane_state(meshcat, f"{base}/crane", plan_states(plan, show_time, g))
    return [f"{base}/path", f"{base}/trolley_path", *paths]


def _draw_simulation(meshcat: Meshcat, animation: MeshcatAnimation, base: str, scenario: Scenario,
                     sim: Simulation, color: Rgba, *, times: np.ndarray, show_time: float
                     ) -> tuple[list[str], dict[str, list[tuple[float, float]]]]:
    """Simulated path, crane and collision highlights under ``base``; returns (paths, intervals)."""
    states = simulation_states(sim, times)
    if not np.all(np.isfinite(states)):
        return [], {}  # no finite sample at all: nothing to show
    _set_path(meshcat, f"{base}/path", sim.payload, color)
    paths = [f"{base}/path", *add_crane(meshcat, f"{base}/crane", scenario, color)]
    _animate_crane(animation, f"{base}/crane", states)
    set_crane_state(meshcat, f"{base}/crane", simulation_states(sim, show_time))
    boxes = {_path_name(b.name or f"box_{i}"): b for i, b in enumerate(scenario.obstacles)}
    duration = float(times[-1])
    half_frame = 0.5 * (times[1] - times[0]) if len(times) > 1 else 0.0
    found: dict[str, list[tuple[float, float]]] = {}
    for box_name, reported in collision_intervals(sim.metrics, duration).items():
        key = _path_name(box_name)
        if key in boxes:  # the metrics say *whether* (and first when); the samples say when
            found[key] = sampled_collision_intervals(sim, boxes[key]) or reported
    for key, intervals in found.items():
        p = f"{base}/collisions/{key}"
        lo, hi = box_bounds(boxes[key])
        _set_box(meshcat, p, lo - 0.002, hi + 0.002, COLLISION_COLOR)
        paths.append(p)
        visible = np.zeros(len(times), dtype=bool)
        for t0, t1 in intervals:
            visible |= (times >= t0 - half_frame) & (times <= t1 + half_frame)
        meshcat.SetProperty(p, "visible", any(t0 <= show_time <= t1 for t0, t1 in intervals))
        for k in range(len(times)):  # a boolean key at every change (and at both ends)
            if k == 0 or k == len(times) - 1 or visible[k] != visible[k - 1]:
                animation.SetProperty(k, p, "visible", bool(visible[k]))
    return paths, found


def replay(meshcat: Meshcat, scenario: Scenario, plan: Plan | Mapping[str, Plan] | None = None,
           simulations: Mapping[str, Simulation] | Sequence[Simulation] | Simulation | None = None,
           *, fps: float = DEFAULT_FPS, autoplay: bool = True, labels: bool = True,
           show_time: float = 0.0, side_by_side: bool = False) -> ReplayInfo:
    """Build the scene and a play/pause/scrub animation of a plan and/or simulations.

    ``plan``: one plan, or plans by name (each drawn under ``/plan/<name>``; a simulation
    whose name matches gets that plan as its ghost). ``simulations``: by name, or a list
    (named by ``metrics["model"]`` or ``extras["model"]``, else ``sim0``, ``sim1``...).
    The animation runs from 0 to the longest of the plan durations and the simulations'
    last times, with keyframes at ``fps`` (adjusted so the last one lands on the end).
    Before the animation plays (``autoplay=False``) the scene shows time ``show_time`` [s].

    ``side_by_side`` (with two or more simulations): each simulation gets its own copy of
    the scene, ``/sim/<name>/scene``, shifted along X by :func:`panel_spacing`, with its
    plan's ghost (``/sim/<name>/plan``; plans without a simulation are not drawn) and a
    title; otherwise everything overlays in one scene and the control panel's tree toggles
    the simulations.
    """
    plans: dict[str, Plan] = {}
    if isinstance(plan, Plan):
        plans = {"plan": plan}
    elif isinstance(plan, Mapping):
        plans = {_path_name(k): v for k, v in plan.items()}
    sims = _name_simulations(simulations)
    if not plans and not sims:
        raise ValueError("replay needs a plan or a simulation")
    ends = [p.duration for p in plans.values()] + [float(s.t[-1]) for s in sims.values() if len(s.t)]
    duration = max(max(ends), 1e-3)
    frames = max(int(math.ceil(duration * fps)), 1) + 1
    fps_exact = (frames - 1) / duration
    times = np.linspace(0.0, duration, frames)
    animation = MeshcatAnimation(frames_per_second=fps_exact)
    animation.set_autoplay(autoplay)
    animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopOnce)
    animation.set_clamp_when_finished(True)

    # One plan: green path, ghost crane. Several plans (e.g. by friction model): each in its
    # model's colour, translucent, next to the simulation of the same name.
    sim_colors = {name: sim_color(name, i) for i, name in enumerate(sims)}
    several = len(plans) > 1
    plan_colors = {name: (_with_alpha(sim_colors.get(name, sim_color(name, i)), 0.45) if several
                          else PLAN_COLOR) for i, name in enumerate(plans)}
    collisions: dict[str, dict[str, list[tuple[float, float]]]] = {}
    paths: list[str] = []

    if side_by_side and len(sims) >= 2:
        view = default_camera(scenario, panels=len(sims))
        rot = label_rotation(*view)
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetProperty("/Axes", "visible", False)
        x0, x1 = scenario.limits.trolley_x
        for i, (name, sim) in enumerate(sims.items()):
            root = f"/sim/{name}"
            meshcat.SetTransform(root, RigidTransform([i * panel_spacing(scenario), 0.0, 0.0]))
            paths += build_scene(meshcat, scenario, labels=labels, camera=False, prefix=f"{root}/scene",
                                 view=view)
            add_label(meshcat, f"{root}/title", name, [0.5 * (x0 + x1), scenario.limits.trolley_y[1],
                                                      0.3], rot, sim_colors[name], 2 * TEXT_HEIGHT)
            ghost = plans.get(name) or (next(iter(plans.values())) if len(plans) == 1 else None)
            if ghost is not None:
                paths += _draw_plan(meshcat, animation, f"{root}/plan", scenario, ghost,
                                    plan_colors.get(name, PLAN_COLOR), ghost=True, radius=0.0025,
                                    times=times, show_time=show_time)
            drawn, collisions[name] = _draw_simulation(meshcat, animation, root, scenario, sim,
                                                       sim_colors[name], times=times, show_time=show_time)
            paths += drawn
        meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=PANELS_FOV, aspect=1.6))
        meshcat.SetCameraPose(*view)
    else:
        legend: dict[str, Rgba] = {}
        if several:
            legend.update(sim_colors)
            legend.update({n: _with_alpha(c, 1.0) for n, c in plan_colors.items() if n not in sims})
            legend["faint: plan"] = Rgba(0.4, 0.4, 0.4, 1.0)
        else:
            legend.update({"plan": PLAN_COLOR} if plans else {})
            legend.update(sim_colors)
        paths += build_scene(meshcat, scenario, labels=labels, legend=legend)
        for name, p in plans.items():
            solid = _with_alpha(plan_colors[name], 1.0) if several else SIM_COLORS["CM"]
            paths += _draw_plan(meshcat, animation, f"/plan/{name}" if several else "/plan", scenario, p,
                                plan_colors[name] if sims else solid, ghost=bool(sims),
                                radius=0.0018 if several else 0.0025, times=times, show_time=show_time)
        for name, sim in sims.items():
            drawn, collisions[name] = _draw_simulation(meshcat, animation, f"/sim/{name}", scenario, sim,
                                                       sim_colors[name], times=times, show_time=show_time)
            paths += drawn
    meshcat.SetAnimation(animation)
    return ReplayInfo(duration=duration, fps=fps_exact, frames=frames, paths=paths,
                      simulations=list(sims), collisions=collisions)


def write_html_replay(scenario: Scenario, plan: Plan | Mapping[str, Plan] | None,
                      simulations: Mapping[str, Simulation] | Sequence[Simulation] | Simulation | None,
                      path: str | Path, *, fps: float = DEFAULT_FPS, autoplay: bool = True,
                      show_time: float = 0.0, labels: bool = True, side_by_side: bool = False) -> Path:
    """Write a self-contained HTML replay (Meshcat ``StaticHtml``) atomically; returns its path.

    Arguments as in :func:`replay`. The file opens offline in any WebGL browser.
    """
    meshcat = Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))
    try:
        replay(meshcat, scenario, plan, simulations, fps=fps, autoplay=autoplay, show_time=show_time,
               labels=labels, side_by_side=side_by_side)
        html = meshcat.StaticHtml()
    finally:
        del meshcat
    return write_text_atomic(path, html)


# --- Live visualizer -----------------------------------------------------------------------------

class CraneVisualizer(LeafSystem):
    """Publishes the crane's trolley, rope and payload to Meshcat from the plant ``state``.

    Input port ``state``: the 10-vector ``[x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta,
    beta']``. Publishes every ``period`` [s], at initialization and on ``ForcedPublish``.
    Every publish also goes into the Meshcat recording at the context time (call
    :meth:`StartRecording` before simulating and :meth:`PublishRecording` after, for a
    replay with the animation controls). With ``trail`` the payload path so far is drawn
    as a line; with a ``scenario`` a box turns red while the payload or rope is inside it.
    """

    def __init__(self, meshcat: Meshcat, scenario: Scenario | None = None, *, path: str = "/live",
                 period: float = 1.0 / 30.0, color: Rgba = LIVE_COLOR, trail: bool = True):
        LeafSystem.__init__(self)
        self._meshcat = meshcat
        self._scenario = scenario
        self._path = path.rstrip("/")
        self._color = color
        self._trail_enabled = trail
        self._trail: list[np.ndarray] = []
        self._last_time = -math.inf
        self._boxes = []
        if scenario is not None:
            self._boxes = [(_path_name(b.name or f"box_{i}"), *box_bounds(b))
                           for i, b in enumerate(scenario.obstacles)]
        self._colliding: dict[str, bool] = {}
        self._drawn = False
        self.DeclareVectorInputPort("state", STATE_SIZE)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        self.DeclareInitializationPublishEvent(self._publish)

    @property
    def path(self) -> str:
        return self._path

    def StartRecording(self, frames_per_second: float = DEFAULT_FPS) -> None:
        """Record every publish into the Meshcat animation (see ``Meshcat.StartRecording``)."""
        self._meshcat.StartRecording(frames_per_second=frames_per_second)

    def StopRecording(self) -> None:
        self._meshcat.StopRecording()

    def PublishRecording(self) -> None:
        """Send the recording to Meshcat as an animation (play/pause/scrub)."""
        self._meshcat.PublishRecording()

    def _draw(self) -> None:
        if self._scenario is not None:
            add_crane(self._meshcat, f"{self._path}/crane", self._scenario, self._color)
            for name, lo, hi in self._boxes:
                p = f"{self._path}/collisions/{name}"
                _set_box(self._meshcat, p, lo - 0.002, hi + 0.002, COLLISION_COLOR)
                self._meshcat.SetProperty(p, "visible", False)
                self._colliding[name] = False
        else:
            self._meshcat.SetObject(f"{self._path}/crane/payload/sphere", Sphere(PAYLOAD_RADIUS), self._color)
            self._meshcat.SetObject(f"{self._path}/crane/trolley/body", BoxShape(*TROLLEY_SIZE),
                                    Rgba(0.25, 0.25, 0.3, 1.0))
            self._meshcat.SetObject(f"{self._path}/crane/rope/line", Cylinder(ROPE_RADIUS, 1.0),
                                    Rgba(0.15, 0.15, 0.15, 1.0))
            self._meshcat.SetTransform(f"{self._path}/crane/rope/line", RigidTransform([0, 0, -0.5]))
        self._drawn = True

    def _publish(self, context) -> None:
        if not self._drawn:
            self._draw()
        state = self.get_input_port(0).Eval(context)
        t = float(context.get_time())
        restart = t < self._last_time or self._last_time == -math.inf
        if restart:  # a (new) simulation from its start
            self._trail.clear()
        self._last_time = t
        self._meshcat.SetSimulationTime(t)
        set_crane_state(self._meshcat, f"{self._path}/crane", state, t)
        payload = payload_position_from_state(np.asarray(state))
        if self._trail_enabled:
            self._trail.append(payload)
            if len(self._trail) >= 2:
                self._meshcat.SetLine(f"{self._path}/trail", _line(np.array(self._trail)), 2.0,
                                      self._color)
        if self._boxes:
            trolley = np.array([state[0], state[2], 0.0])
            for name, lo, hi in self._boxes:
                hit = bool(point_box_distance(payload, lo, hi) <= 0.0
                           or segment_box_distance(trolley, payload, lo, hi, iterations=30)[0] <= 0.0)
                if restart or hit != self._colliding.get(name):  # keys at t0 and at changes
                    self._colliding[name] = hit
                    self._meshcat.SetProperty(f"{self._path}/collisions/{name}", "visible", hit, t)


def add_visualizer(builder, plant_state_port, meshcat: Meshcat, scenario: Scenario, *,
                   path: str = "/live", period: float = 1.0 / 30.0, draw_scene: bool = True,
                   color: Rgba = LIVE_COLOR, trail: bool = True) -> CraneVisualizer:
    """Add a :class:`CraneVisualizer` to ``builder`` fed from ``plant_state_port``.

    Draws the static scene first (``draw_scene``). Returns the visualizer (use its
    ``StartRecording``/``PublishRecording`` for a replay after the simulation).
    """
    if draw_scene:
        build_scene(meshcat, scenario)
    visualizer = builder.AddSystem(CraneVisualizer(meshcat, scenario, path=path, period=period,
                                                   color=color, trail=trail))
    visualizer.set_name(f"crane_visualizer{path.replace('/', '_')}")
    builder.Connect(plant_state_port, visualizer.get_input_port(0))
    return visualizer


# --- Command line ---------------------------------------------------------------------------------

def _wait_forever() -> None:  # replaced in tests
    while True:
        time.sleep(1.0)


def serve_until_interrupted() -> None:
    """Keep the process (and so the Meshcat server thread) alive until Ctrl-C."""
    try:
        _wait_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)


def wait_for_browser(meshcat: Meshcat, timeout: float | None = None, poll: float = 0.1) -> bool:
    """Block until a browser has the Meshcat page open, or ``timeout`` [s] passed; returns
    whether one has (Ctrl-C raises KeyboardInterrupt). Call it from the thread that made
    ``meshcat`` (Drake's Meshcat methods are single-threaded)."""
    end = math.inf if timeout is None else time.monotonic() + timeout
    while meshcat.GetNumActiveConnections() == 0:
        if time.monotonic() >= end:
            return False
        time.sleep(poll)
    return True


def start_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost (``port``, or the first free one from 7000); a port in
    use is a :class:`UserInputError`."""
    try:
        return Meshcat(MeshcatParams(host="localhost", port=port, show_stats_plot=False))
    except RuntimeError as e:
        where = f"port {port}" if port else "a free port in 7000-7099"
        raise UserInputError(f"cannot start Meshcat on {where} (in use?): {e}") from None


def run_view(args) -> int:
    """``drake-crane view PLAN.npz [SIM.npz ...] [--html OUT.html] [--port N]``.

    Honours ``args.side_by_side`` if the parser declares it (``--side-by-side``).
    """
    plan = load_plan(args.plan)
    scenario = scenario_from_text(plan.scenario, source=f"{args.plan} (key 'scenario')")
    loaded = [(file, load_simulation(file)) for file in args.simulations]
    sims = _unique((simulation_name(sim, Path(file).stem), sim) for file, sim in loaded)
    side_by_side = bool(getattr(args, "side_by_side", False))
    if args.html:
        start = time.perf_counter()
        out = write_html_replay(scenario, plan, sims, args.html, side_by_side=side_by_side)
        size = out.stat().st_size / 1e6
        print(f"wrote {out} ({size:.1f} MB, {time.perf_counter() - start:.1f} s); open it in a browser")
        return 0
    meshcat = start_meshcat(args.port)
    info = replay(meshcat, scenario, plan, sims, side_by_side=side_by_side)
    print(f"Meshcat: {meshcat.web_url()}  (replay {info.duration:.2f} s"
          f"{', simulations: ' + ', '.join(info.simulations) if info.simulations else ''}; "
          f"Ctrl-C to quit)", flush=True)
    serve_until_interrupted()
    return 0


__all__ = ["CraneVisualizer", "ReplayInfo", "add_crane", "add_label", "add_visualizer",
           "build_scene", "camera_for", "clear_scene", "collision_intervals", "crane_poses",
           "default_camera", "label_rotation", "panel_spacing", "plan_payload", "plan_states",
           "replay", "run_view", "sampled_collision_intervals", "serve_until_interrupted",
           "set_crane_state", "simulation_name", "simulation_states", "start_meshcat", "text_mesh",
           "tube_mesh", "wait_for_browser", "write_html_replay"]
