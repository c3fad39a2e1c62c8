"""The live view: a Drake system that draws the crane from the plant state while a
closed-loop diagram runs (and records it for a replay)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from ..dynamics import STATE_SIZE, payload_position_from_state
from ..shapes import draw, point_distance, segment_distance
from ..scenario import Scenario
from .scene import _line, add_crane, build_scene, set_crane_state
from .style import COLLISION_COLOR, DEFAULT_FPS, LIVE_COLOR, PAYLOAD_RADIUS, ROPE_RADIUS, TROLLEY_SIZE, _path_name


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
            self._boxes = [(_path_name(b.name or f"box_{i}"), b) for i, b in enumerate(scenario.obstacles)]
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
            for name, obstacle in self._boxes:
                p = f"{self._path}/collisions/{name}"
                draw(self._meshcat, p, obstacle, COLLISION_COLOR, pad=0.002)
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
            for name, obstacle in self._boxes:
                hit = bool(point_distance(obstacle, payload) <= 0.0
                           or segment_distance(obstacle, trolley, payload, iterations=30)[0] <= 0.0)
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
