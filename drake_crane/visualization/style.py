"""Colours and sizes of everything the viewer draws (distinct hues so people and the
browser test can tell the parts apart), and Meshcat-safe names. Sizes in metres.

:data:`MODEL_COLORS` is the one colour of each friction model, used by the viewer and by
the study's figures (``study/figures.py``) alike."""

from __future__ import annotations

import re

from pydrake.geometry import Rgba

OBSTACLE_COLOR = Rgba(0.15, 0.35, 1.0, 0.45)
COLLISION_COLOR = Rgba(1.0, 0.0, 0.0, 0.85)
PLAN_COLOR = Rgba(0.05, 0.75, 0.2, 1.0)
GHOST_OPACITY = 0.3
GHOST_PAYLOAD_SCALE = 0.85  # a ghost crane's payload radius, relative to PAYLOAD_RADIUS
MODEL_COLORS = {"CM": (1.0, 0.45, 0.0),  # orange (RGB in 0..1, as matplotlib takes it)
                "SM": (0.85, 0.1, 0.85),  # magenta
                "NFM": (0.85, 0.7, 0.0)}  # dark yellow (readable on the figures' white too)
SIM_COLORS = {model: Rgba(*rgb, 1.0) for model, rgb in MODEL_COLORS.items()}
EXTRA_COLORS = (Rgba(0.0, 0.8, 0.8, 1.0), Rgba(0.55, 0.3, 0.1, 1.0), Rgba(0.5, 0.5, 0.5, 1.0))
LIVE_COLOR = Rgba(1.0, 0.45, 0.0, 1.0)
FRAME_COLOR = Rgba(0.35, 0.35, 0.4, 1.0)
FLOOR_COLOR = Rgba(0.82, 0.82, 0.8, 1.0)
LIMITS_COLOR = Rgba(0.2, 0.2, 0.2, 1.0)
TEXT_COLOR = Rgba(0.1, 0.1, 0.15, 1.0)
REPLAN_COLOR = Rgba(0.1, 0.1, 0.9, 1.0)  # where a new plan took effect (replanning)
PUSH_COLOR = Rgba(0.9, 0.0, 0.6, 1.0)  # where the payload was pushed
MARK_RADIUS = 0.006  # [m] the markers of those events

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
