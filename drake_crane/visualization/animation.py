"""The replay: plans and simulations as one Meshcat animation (play/pause/scrub), overlaid
in one scene or side by side in panels."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, MeshcatAnimation, Rgba, Sphere
from pydrake.math import RigidTransform

from ..shapes import draw
from ..files import Plan, Simulation
from ..scenario import Scenario
from .camera import PANELS_FOV, grid_camera, label_rotation, panel_offset
from .labels import add_label
from .scene import _animate_crane, _line, _set_path, add_crane, build_scene, set_crane_state
from .style import (COLLISION_COLOR, DEFAULT_FPS, GHOST_OPACITY, MARK_RADIUS, MAX_LINE_POINTS, PLAN_COLOR,
                    PUSH_COLOR, REPLAN_COLOR, TEXT_COLOR, TEXT_HEIGHT, _path_name, _with_alpha, sim_color)
from .tracks import (collision_intervals, event_marks, plan_payload, plan_states, sampled_collision_intervals,
                     simulation_states)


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
    for kind, points in event_marks(sim).items():  # where new plans took effect, pushes
        color = REPLAN_COLOR if kind == "replans" else PUSH_COLOR
        for k, point in enumerate(points):
            meshcat.SetObject(f"{base}/{kind}/{k}", Sphere(MARK_RADIUS), color)
            meshcat.SetTransform(f"{base}/{kind}/{k}", RigidTransform(point))
        paths.append(f"{base}/{kind}")
    for key, intervals in found.items():
        p = f"{base}/collisions/{key}"
        draw(meshcat, p, boxes[key], COLLISION_COLOR, pad=0.002)
        paths.append(p)
        visible = np.zeros(len(times), dtype=bool)
        for t0, t1 in intervals:
            visible |= (times >= t0 - half_frame) & (times <= t1 + half_frame)
        meshcat.SetProperty(p, "visible", any(t0 <= show_time <= t1 for t0, t1 in intervals))
        for k in range(len(times)):  # a boolean key at every change (and at both ends)
            if k == 0 or k == len(times) - 1 or visible[k] != visible[k - 1]:
                animation.SetProperty(k, p, "visible", bool(visible[k]))
    return paths, found


def _ends(sims) -> list[float]:
    return [float(s.t[-1]) for s in sims if len(s.t)]


def _new_animation(ends: list[float], fps: float, autoplay: bool) -> tuple[MeshcatAnimation, np.ndarray]:
    """An animation from 0 to the longest of ``ends`` [s] with keyframes at about ``fps``
    (adjusted so that the last one lands on the end), and the keyframe times [s]."""
    duration = max(max(ends), 1e-3)
    frames = max(int(math.ceil(duration * fps)), 1) + 1
    animation = MeshcatAnimation(frames_per_second=(frames - 1) / duration)
    animation.set_autoplay(autoplay)
    animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopOnce)
    animation.set_clamp_when_finished(True)
    return animation, np.linspace(0.0, duration, frames)


def _info(times: np.ndarray, paths: list[str], names: list[str], collisions: dict) -> ReplayInfo:
    duration = float(times[-1])
    return ReplayInfo(duration=duration, fps=(len(times) - 1) / duration, frames=len(times), paths=paths,
                      simulations=names, collisions=collisions)


@dataclass
class Panel:
    """One copy of the scene in a side-by-side replay: a simulation with its plan's ghost."""

    name: str  # Meshcat folder /sim/<name> (made path-safe)
    simulation: Simulation
    plan: Plan | None = None  # drawn as the ghost
    title: str = ""  # big text above the panel (default: the name)
    subtitle: str = ""  # smaller lines under the title
    color: Rgba | None = None  # the simulation's colour (default: by name, see sim_color)
    plan_color: Rgba = field(default_factory=lambda: PLAN_COLOR)


def replay_panels(meshcat: Meshcat, scenario: Scenario, panels: Sequence[Panel], *, columns: int | None = None,
                  fps: float = DEFAULT_FPS, autoplay: bool = True, labels: bool = True,
                  show_time: float = 0.0) -> ReplayInfo:
    """One animation of ``panels``, each a copy of the scene (``/sim/<name>/scene``) with its
    plan's ghost (``/sim/<name>/plan``), its simulation, its red collision boxes and its
    title, in rows ``columns`` wide (default: one row; see :func:`panel_offset`).

    Arguments as in :func:`replay` (``labels=False`` also leaves out the titles).
    """
    named = _unique((p.name, p) for p in panels)
    if not named:
        raise ValueError("replay_panels needs at least one panel")
    columns = columns or len(named)
    animation, times = _new_animation([p.plan.duration for p in named.values() if p.plan is not None]
                                      + _ends(p.simulation for p in named.values()), fps, autoplay)
    view = grid_camera(scenario, len(named), columns)
    rot = label_rotation(*view)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    x_mid = 0.5 * sum(scenario.limits.trolley_x)
    y_top = scenario.limits.trolley_y[1]
    paths: list[str] = []
    collisions: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for i, (name, panel) in enumerate(named.items()):
        root = f"/sim/{name}"
        color = panel.color or sim_color(name, i)
        meshcat.SetTransform(root, RigidTransform(panel_offset(scenario, i, columns)))
        paths += build_scene(meshcat, scenario, labels=labels, camera=False, prefix=f"{root}/scene", view=view)
        if labels:  # the title and subtitle lines
            add_label(meshcat, f"{root}/title", panel.title or name, [x_mid, y_top, 0.3], rot, color,
                      2 * TEXT_HEIGHT)
            paths.append(f"{root}/title")
            for k, line in enumerate(panel.subtitle.splitlines()):
                p = f"{root}/subtitle" + (f"_{k + 1}" if k else "")
                add_label(meshcat, p, line, [x_mid, y_top, 0.3 - (2.0 + 1.5 * k) * TEXT_HEIGHT], rot, TEXT_COLOR,
                          1.2 * TEXT_HEIGHT)
                paths.append(p)
        if panel.plan is not None:
            paths += _draw_plan(meshcat, animation, f"{root}/plan", scenario, panel.plan, panel.plan_color,
                                ghost=True, radius=0.0025, times=times, show_time=show_time)
        drawn, collisions[name] = _draw_simulation(meshcat, animation, root, scenario, panel.simulation,
                                                   color, times=times, show_time=show_time)
        paths += drawn
    meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=PANELS_FOV, aspect=1.6))
    meshcat.SetCameraPose(*view)
    meshcat.SetAnimation(animation)
    return _info(times, paths, list(named), collisions)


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
    # One plan: green path, ghost crane. Several plans (e.g. by friction model): each in its
    # model's colour, translucent, next to the simulation of the same name.
    sim_colors = {name: sim_color(name, i) for i, name in enumerate(sims)}
    several = len(plans) > 1
    plan_colors = {name: (_with_alpha(sim_colors.get(name, sim_color(name, i)), 0.45) if several
                          else PLAN_COLOR) for i, name in enumerate(plans)}
    if side_by_side and len(sims) >= 2:
        only = next(iter(plans.values())) if len(plans) == 1 else None
        panels = [Panel(name, sim, plans.get(name) or only, color=sim_colors[name],
                        plan_color=plan_colors.get(name, PLAN_COLOR)) for name, sim in sims.items()]
        return replay_panels(meshcat, scenario, panels, columns=len(panels), fps=fps, autoplay=autoplay,
                             labels=labels, show_time=show_time)
    animation, times = _new_animation([p.duration for p in plans.values()] + _ends(sims.values()),
                                      fps, autoplay)
    collisions: dict[str, dict[str, list[tuple[float, float]]]] = {}
    paths: list[str] = []
    legend: dict[str, Rgba] = {}
    if several:
        legend.update(sim_colors)
        legend.update({n: _with_alpha(c, 1.0) for n, c in plan_colors.items() if n not in sims})
        if sims:  # the plans are the faint paths in their simulation's colour
            legend["faint: plan"] = Rgba(0.4, 0.4, 0.4, 1.0)
    else:
        legend.update({"plan": PLAN_COLOR} if plans else {})
        legend.update(sim_colors)
    paths += build_scene(meshcat, scenario, labels=labels, legend=legend)
    for name, p in plans.items():
        solid = _with_alpha(plan_colors[name], 1.0)  # the legend's colour
        paths += _draw_plan(meshcat, animation, f"/plan/{name}" if several else "/plan", scenario, p,
                            plan_colors[name] if sims else solid, ghost=bool(sims),
                            radius=0.0018 if several else 0.0025, times=times, show_time=show_time)
    for name, sim in sims.items():
        drawn, collisions[name] = _draw_simulation(meshcat, animation, f"/sim/{name}", scenario, sim,
                                                   sim_colors[name], times=times, show_time=show_time)
        paths += drawn
    meshcat.SetAnimation(animation)
    return _info(times, paths, list(sims), collisions)
