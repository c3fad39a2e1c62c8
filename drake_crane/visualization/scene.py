"""The static scene (floor, runway, limits, start/goal, obstacles, legend) and the crane
model drawn in Meshcat: its parts, its poses from a plant state, paths as tubes."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import Cylinder, Meshcat, MeshcatAnimation, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from ..dynamics import payload_position_from_state
from ..scenario import Scenario
from ..shapes import bounds, draw
from .camera import default_camera, floor_height, label_rotation, workspace_bounds
from .labels import add_label
from .style import (BEAM_WIDTH, FLOOR_COLOR, FRAME_COLOR, GHOST_PAYLOAD_SCALE, LIMITS_COLOR, MAX_LINE_POINTS,
                    OBSTACLE_COLOR, PAYLOAD_RADIUS, ROPE_RADIUS, TEXT_COLOR, TEXT_HEIGHT, TROLLEY_SIZE,
                    _path_name, _with_alpha)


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
    for i, obstacle in enumerate(scenario.obstacles):
        name = _path_name(obstacle.name or f"box_{i}")
        blo, bhi = bounds(obstacle)
        draw(meshcat, f"{P}/obstacles/{name}/box", obstacle, OBSTACLE_COLOR)
        paths.append(f"{P}/obstacles/{name}/box")
        if labels:  # above the crane frame (nothing hides it there), with a leader line
            top = np.array([0.5 * (blo[0] + bhi[0]), 0.5 * (blo[1] + bhi[1]), bhi[2]])
            tag = np.array([top[0], top[1], max(top[2], 0.0) + 0.07 + 0.02 * (i % 2)])
            add_label(meshcat, f"{P}/obstacles/{name}/label", obstacle.name or name, tag + [0, 0, 0.012], rot)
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
    # A ghost's payload is a little smaller: where it meets the solid one (at rest at the start
    # and the goal) it hides inside instead of tinting it.
    radius = PAYLOAD_RADIUS if opacity >= 1.0 else GHOST_PAYLOAD_SCALE * PAYLOAD_RADIUS
    meshcat.SetObject(f"{path}/payload/sphere", Sphere(radius), tint)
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
