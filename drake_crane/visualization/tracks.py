"""What is replayed, sampled from the files: plan and simulation states at given times [s],
and the collision intervals [s] a simulation reports (see the package docstring)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..dynamics import STATE_SIZE
from ..flatness import trolley_coordinates
from ..geometry import rope_points
from ..shapes import signed_distance
from ..files import Plan, Simulation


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
    """Intervals [s] in which the simulation's payload or rope is inside the obstacle ``box``.

    Computed from the samples (payload point and ``rope_points_count`` rope points), each
    interval lasting at least ``min_length``; used to refine what the metrics report.
    """
    if len(sim.t) == 0:
        return []
    trolley = np.column_stack([sim.states[:, 0], sim.states[:, 2], np.zeros(len(sim.t))])
    points = rope_points(trolley, sim.payload, rope_points_count)  # (M, R, 3)
    inside = np.any(signed_distance(box, points) < 0.0, axis=1)
    if not inside.any():
        return []
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    t = np.asarray(sim.t, float)
    return _merge([(float(t[a]), max(float(t[b]), float(t[a]) + min_length))
                   for a, b in zip(starts, ends)])


def event_marks(sim: Simulation) -> dict[str, np.ndarray]:
    """Where the simulated payload was when a new plan took effect (``"replans"``, from
    ``extras["replan_switches"]``) and when it was pushed (``"pushes"``, from
    ``extras["pushes"]``): per kind the positions (n, 3) [m], interpolated in the finite
    samples. Kinds the file does not record are left out."""
    times = {}
    if "replan_switches" in sim.extras:
        times["replans"] = np.asarray(sim.extras["replan_switches"], float).reshape(-1)
    if "pushes" in sim.extras:
        times["pushes"] = np.asarray(sim.extras["pushes"], float).reshape(-1, 4)[:, 0]
    t, payload = np.asarray(sim.t, float), np.asarray(sim.payload, float)
    good = np.isfinite(t) & np.all(np.isfinite(payload), axis=1)
    t, payload = t[good], payload[good]
    return {kind: np.stack([np.interp(when, t, payload[:, i]) for i in range(3)], axis=-1)
            for kind, when in times.items() if when.size and t.size}
