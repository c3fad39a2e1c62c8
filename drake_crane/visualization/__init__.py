"""Meshcat visualization of the crane: scene, live visualizer, replay, static HTML.

Modules: ``style`` (colours, sizes), ``camera`` (extents, view), ``labels`` (3-D text),
``scene`` (static scene and crane model), ``tracks`` (states and collision intervals from
the files), ``animation`` (the replay), ``html_export`` (the offline file), ``live`` (the
``CraneVisualizer`` system), ``serve`` (Meshcat on localhost).
The ``view`` command is :mod:`drake_crane.commands.view`.
Everything public is re-exported here.

Everything is drawn in the paper's coordinates (docs/PAPER_NOTES.md): X along the rails, trolley plane
z = 0, payload below (z < 0). Units are metres and seconds.

Scene tree (each folder can be toggled in the Meshcat control panel)

* ``/workspace``: floor, runway rails along X with posts, the limits as a wire box,
  start and goal markers, and a legend.
* ``/obstacles/<name>``: translucent blue obstacles (each drawn by its shape module: boxes,
  cylinders) with their names as 3-D text (``box_<i>`` for an unnamed one, as in the
  simulation metrics).
* ``/plan``: planned payload path (green tube), trolley path (thin line at z = 0), and
  ``/plan/crane``: the planned crane (solid when there is no simulation, else a faint
  "ghost"). With several plans (by model): ``/plan/<name>/...`` in the model's colour.
* ``/sim/<name>`` (``CM``, ``SM``, ``NFM``, ...): simulated payload path and crane in the
  simulation's colour (CM orange, SM magenta, NFM dark yellow: ``style.MODEL_COLORS``, as
  in the study's figures); ``/sim/<name>/collisions/<box>``
  is a red copy of the obstacle, visible while that simulation collides with it;
  ``/sim/<name>/replans/<k>`` (blue dots) mark where the payload was when each new plan of
  a run with replanning took effect, ``/sim/<name>/pushes/<k>`` (magenta) where it was pushed.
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

from .animation import Panel, ReplayInfo, replay, replay_panels, simulation_name
from .camera import (DEFAULT_FOV, PANELS_FOV, camera_for, default_camera, floor_height, grid_camera, label_rotation,
                     panel_offset, panel_spacing, row_spacing, scene_bounds, workspace_bounds)
from .html_export import write_html, write_html_replay
from .labels import add_label, text_mesh
from .live import CraneVisualizer, add_visualizer
from .scene import SCENE_FOLDERS, add_crane, build_scene, clear_scene, crane_poses, set_crane_state, tube_mesh
from .serve import serve_until_interrupted, start_meshcat, wait_for_browser
from .style import (BEAM_WIDTH, COLLISION_COLOR, DEFAULT_FPS, EXTRA_COLORS, FLOOR_COLOR, FRAME_COLOR,
                    GHOST_OPACITY, LIMITS_COLOR, LIVE_COLOR, MAX_LINE_POINTS, OBSTACLE_COLOR, PAYLOAD_RADIUS,
                    PLAN_COLOR, ROPE_RADIUS, SIM_COLORS, TEXT_COLOR, TEXT_HEIGHT, TROLLEY_SIZE, sim_color)
from .tracks import (collision_intervals, event_marks, plan_payload, plan_states, sampled_collision_intervals,
                     simulation_states)

__all__ = ["CraneVisualizer", "Panel", "ReplayInfo", "add_crane", "add_label", "add_visualizer",
           "build_scene", "camera_for", "clear_scene", "collision_intervals", "crane_poses", "event_marks",
           "default_camera", "label_rotation", "panel_spacing", "plan_payload", "plan_states",
           "replay", "replay_panels", "sampled_collision_intervals", "serve_until_interrupted",
           "set_crane_state", "simulation_name", "simulation_states", "start_meshcat", "text_mesh",
           "tube_mesh", "wait_for_browser", "write_html_replay"]
