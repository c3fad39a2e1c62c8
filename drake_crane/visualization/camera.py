"""Scene extents and the camera: floor, workspace limits, side-by-side panels, the
default view and label orientation. Metres and degrees."""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RotationMatrix

from ..scenario import Scenario
from ..shapes import bounds


def floor_height(scenario: Scenario) -> float:
    """z of the floor [m]: below the longest rope and every obstacle."""
    lows = [-scenario.limits.rope_length[1]] + [float(bounds(b)[0][2]) for b in scenario.obstacles]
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


VIEW_DIRECTION = np.array([-0.12, -1.0, 0.8]) / np.linalg.norm([-0.12, -1.0, 0.8])  # target -> camera
TITLE_HEIGHT = 0.35  # [m] room above the trolley plane for a panel's title lines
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
    direction = VIEW_DIRECTION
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


def screen_up() -> np.ndarray:
    """Unit vector that points up on the screen (world z made normal to the view direction)."""
    up = np.array([0.0, 0.0, 1.0]) - VIEW_DIRECTION[2] * VIEW_DIRECTION
    return up / np.linalg.norm(up)


def row_spacing(scenario: Scenario) -> float:
    """Distance [m] between rows of panels, down the screen: one panel's height as seen
    from the camera (titles included), plus a margin."""
    lo, hi = scene_bounds(scenario)
    hi[2] += TITLE_HEIGHT
    return float(np.abs(screen_up()) @ (hi - lo)) + 0.08


def panel_offset(scenario: Scenario, index: int, columns: int) -> np.ndarray:
    """Translation [m] of panel ``index`` in a grid ``columns`` wide: along X by
    :func:`panel_spacing`, rows down the screen by :func:`row_spacing` (each row at the
    same distance from the camera, so all panels look the same size)."""
    row, column = divmod(index, max(columns, 1))
    return column * panel_spacing(scenario) * np.array([1.0, 0.0, 0.0]) - row * row_spacing(scenario) * screen_up()


def grid_camera(scenario: Scenario, panels: int, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target) [m] framing ``panels`` panels in rows ``columns`` wide."""
    rows = -(-panels // max(columns, 1))
    if rows <= 1:
        return default_camera(scenario, panels)
    lo, hi = scene_bounds(scenario)
    hi[2] += TITLE_HEIGHT
    corners = [lo + panel_offset(scenario, k, columns) for k in (0, panels - 1, columns - 1)]
    corners += [hi + panel_offset(scenario, k, columns) for k in (0, panels - 1, columns - 1)]
    size = max(float(np.linalg.norm(hi - lo)), 0.8 * rows * row_spacing(scenario))
    return camera_for(np.min(corners, axis=0), np.max(corners, axis=0), panel_size=size, fov=PANELS_FOV)


def label_rotation(camera: np.ndarray, target: np.ndarray) -> RotationMatrix:
    """Orientation of text labels: planes facing the camera, upright."""
    normal = (camera - target) / np.linalg.norm(camera - target)  # local +z
    up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal  # local +y: world z in the plane
    up /= np.linalg.norm(up)
    right = np.cross(up, normal)  # local +x: reading direction
    return RotationMatrix(np.column_stack([right, up, normal]))
