"""Metrics of a closed-loop run (JSON-ready dict, stored in the simulation file).

Definitions (times in s, lengths in m, forces in N; samples at the logger period):

* ``collisions``: per obstacle and in total, for the payload (a point) and for the rope
  (``ROPE_SAMPLES = 50`` equidistant points from trolley to payload, both ends included),
  over the whole run: ``samples`` = number of logged samples with a point strictly inside
  the obstacle; ``max_depth`` = largest penetration depth (minus the signed distance),
  ``first_time`` = first time a point is inside (null if none; the zero crossing of the
  signed distance, linear between the two dense samples around it) and ``min_clearance`` =
  smallest signed distance (negative inside), all three also *between* the logged samples:
  each sample interval is cut into ``DENSE_SUBSTEPS`` and the coordinates (x_t, y_t, L,
  alpha, beta) are interpolated there by the cubic Hermite polynomial of their values and
  velocities at its ends (:func:`dense_states`; the velocities are the simulator's own, so
  the interpolant is as accurate as the state to O(h^4) on a smooth stretch); ``any`` is
  true when a point is inside anywhere, so a contact shorter than a sample interval counts.
  The distances are the obstacle's shape's (:mod:`drake_crane.shapes`); the rope's exact
  distances are computed on the chunks of dense samples whose bounds can hold an obstacle's
  minimum or a collision (the broad phase of ``shapes.broad``); the summaries are those of
  the exact values.
* ``stop_time``: per axis (x, y, hoist), the time of the last switch into *stuck* after
  which the axis stays stuck to the end (from the plant's exact switch record; null if the
  axis is moving at the end). ``trolley`` = max of x and y, ``rope`` = hoist, ``crane`` =
  max of all three (null if any is null).
* ``residual_oscillation``: max over samples at or after the crane's stop time (the plan's
  end if the crane never stops) of the distance from the payload to its final rest point
  ``[x_t, y_t, -L]`` (the point below the trolley at the final trolley position and rope
  length). This is the paper's "maximum payload displacement after the trolley stops".
* ``tracking``: Euclidean distance between the planned payload (held at the goal after the
  plan's end) and the simulated one: ``max`` and ``rms`` over the whole run, ``max_during_plan``
  over [0, T].
* ``saturation_time``: per axis, the total length of the sample intervals that start with
  the command beyond a force limit (left Riemann sum over the samples).
* ``iae``: per axis, the integral of |q_ref - q| over the run [m s] (trapezoidal rule on the
  samples).
* ``final``: final payload rest point, its distance to the goal, final payload speed.
* ``rest``: how the run ends (the plan's end T to the end of the run). Per axis:
  ``final_speed`` [m/s], ``final_error`` q_ref - q [m], ``error_sign_changes`` of q_ref - q
  after T (ignoring |e| < 1e-7 m), ``moved_after_first_stop`` = how far the axis moved after
  the first instant at or after T at which every axis was stuck (null if never) [m]; and
  ``state``: ``at rest`` (every axis stuck at the end), ``creeping`` (an axis slipping at
  the end, every axis slower than ``CREEP_SPEED`` and none hunting: the integral action
  pushing a stuck axis's last millimetre against stiction, see docs/SIMULATION.md),
  ``hunting`` (a slipping axis whose error changed sign ``HUNTING_SIGN_CHANGES`` times or
  more after T), ``moving`` otherwise.
* ``settling``: settling in crane terms, the time from which the payload stays within
  ``settle_tolerance`` of the goal and its swing within the same band, to the end of the run
  (:mod:`.settling`).
* ``replan`` (runs with replanning only, ``replanning.py``): ``count`` of replanning calls,
  their CPU time [s] (``solve_time_median``, ``solve_time_p99``; null without calls),
  ``misses`` (calls over the ``budget`` [s], counted, not enforced), ``failures`` (calls that
  kept the plan in effect), ``switches`` (new plans that took effect), ``hz``, ``budget``.
* ``force_limited``: per axis, whether the run ends with the axis stuck against its
  reference with the actuator at its force limit (held by more static dry friction than the
  actuator can give), when that began, and the longest such stall of the run
  (:mod:`.force_limited`).
* ``travel_excess``: per coordinate (x_t, y_t, L), the largest excursion beyond the
  scenario's travel limits (0 if it stays inside) [m]. The simulated crane has no end
  stops, so a run that leaves the rails is flagged here rather than stopped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from ..dynamics import payload_position_from_state
from ..scenario import Scenario
from ..shapes import obstacle_table, signed_distance
from ..shapes.broad import CHUNK, aabbs, rope_boxes
from .force_limited import force_limited
from .settling import DEFAULT_SETTLE_TOL, settling

ROPE_SAMPLES = 50
DENSE_SUBSTEPS = 16  # collision checks per logged sample interval (cubic Hermite in between)
AXES = ("x", "y", "hoist")
CREEP_SPEED = 1e-3  # [m/s] an axis slipping slower than this at the end is creeping
HUNTING_SIGN_CHANGES = 2  # error sign changes after the plan's end that make a moving axis hunt


@njit(cache=True)
def _rope_min_signed_distance(trolley: np.ndarray, payload: np.ndarray, w: np.ndarray, kind: int,
                              prm: np.ndarray, signed) -> np.ndarray:
    """Per sample, the smallest signed distance of the rope points
    ``(1 - w_j) trolley + w_j payload`` (``geometry.rope_points``) to one obstacle (its shape
    ``signed[kind]`` kernel, parameters ``prm``), without the (M, R, 3) temporaries
    (compiled; the rope check was half of the metrics' time). A sample with a NaN
    coordinate gives NaN."""
    out = np.empty(trolley.shape[0])
    distance = signed[kind]
    for i in range(trolley.shape[0]):
        if np.isnan(trolley[i]).any() or np.isnan(payload[i]).any():
            out[i] = np.nan  # as numpy: every rope point of the sample has a NaN coordinate
            continue
        best = np.inf
        for j in range(w.shape[0]):
            a, b = 1.0 - w[j], w[j]
            x = a * trolley[i, 0] + b * payload[i, 0]
            y = a * trolley[i, 1] + b * payload[i, 1]
            z = a * trolley[i, 2] + b * payload[i, 2]
            best = min(best, distance(x, y, z, prm))
        out[i] = best
    return out


def _collision_summary(t: np.ndarray, signed: np.ndarray, logged: np.ndarray | None = None) -> dict:
    """``signed``: (M,) smallest signed distance per (dense) sample; ``logged``: the indices of
    the logged samples among them (``samples`` counts those; default all)."""
    inside = signed < 0.0
    counted = inside if logged is None else inside[logged]
    first = None
    if np.any(inside):
        i = int(np.argmax(inside))
        first = float(t[i])
        if i > 0 and signed[i - 1] >= 0.0:  # the zero crossing, linear between the two samples
            first = float(t[i - 1] + (t[i] - t[i - 1]) * signed[i - 1] / (signed[i - 1] - signed[i]))
    return {"samples": int(np.count_nonzero(counted)),
            "max_depth": float(max(0.0, -float(np.min(signed)))) if len(signed) else 0.0,
            "first_time": first,
            "min_clearance": float(np.min(signed)) if len(signed) else None}


def box_clearances(scenario: Scenario, states: np.ndarray, payload: np.ndarray,
                   rope_samples: int = ROPE_SAMPLES):
    """Per obstacle: (name, payload signed distance (M,), smallest rope signed distance (M,))
    [m], the rope sampled at ``rope_samples`` points from trolley to payload (both included)."""
    trolley = np.stack([states[:, 0], states[:, 2], np.zeros(len(states))], axis=-1)
    payload = np.ascontiguousarray(payload, dtype=float)
    w = np.linspace(0.0, 1.0, rope_samples)  # the rope_points weights
    table = obstacle_table(scenario.obstacles)
    box_lo, box_hi = rope_boxes(trolley, payload)
    obs_lo, obs_hi = aabbs(scenario.obstacles)
    for i, obstacle in enumerate(scenario.obstacles):
        gap = np.maximum(0.0, np.maximum(obs_lo[i] - box_hi, box_lo - obs_hi[i]))
        gap = np.sqrt(np.sum(gap * gap, axis=-1))  # (C,) a lower bound per chunk of samples
        if not np.any(gap > 0.0):
            rope = _rope_min_signed_distance(trolley, payload, w, int(table.kind[i]), table.prm[i], table.signed)
        else:
            rope = _pruned_rope(trolley, payload, w, int(table.kind[i]), table.prm[i], table.signed, gap)
        yield obstacle.name or f"box_{i}", signed_distance(obstacle, payload), rope


def _pruned_rope(trolley, payload, w, kind, prm, signed, gap) -> np.ndarray:
    """The rope's smallest signed distance per sample on the chunks of samples that can hold
    the minimum or a collision (nearest bound first, until a chunk's bound is positive and at
    least the minimum so far); the other samples get their chunk's bound (a positive lower
    bound). The minimum over the samples and the samples inside are the exact ones."""
    m = len(trolley)
    out = np.empty(m)
    done = np.zeros(m, dtype=bool)
    best = np.inf
    for c in np.argsort(gap, kind="stable"):  # a NaN bound (a NaN sample) sorts last, evaluated
        a, b = c * CHUNK, min(m, c * CHUNK + CHUNK + 1)
        if gap[c] > 0.0 and gap[c] >= best:  # so are all later chunks: bounds only
            out[a:b] = np.where(done[a:b], out[a:b], gap[c])
            done[a:b] = True
            continue
        a = max(0, a - 1)  # and the sample before, exact: a zero crossing's first_time needs it
        part = _rope_min_signed_distance(trolley[a:b], payload[a:b], w, kind, prm, signed)
        out[a:b], done[a:b] = part, True
        best = min(best, float(np.nanmin(part))) if not np.all(np.isnan(part)) else best
    return out


def dense_states(t: np.ndarray, states: np.ndarray, substeps: int = DENSE_SUBSTEPS
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Times and plant states (positions and velocities) at ``substeps`` points per sample
    interval, the samples included: per coordinate q (x_t, y_t, L, alpha, beta) the cubic
    Hermite polynomial of (q, q') at the interval's ends, and its derivative."""
    t = np.asarray(t, float)
    states = np.asarray(states, float)
    if len(t) < 2 or substeps <= 1:
        return t, states
    s = np.arange(substeps) / substeps
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    d00, d10, d01, d11 = 6 * s ** 2 - 6 * s, 3 * s ** 2 - 4 * s + 1, -6 * s ** 2 + 6 * s, 3 * s ** 2 - 2 * s
    h = np.diff(t)[:, None, None]
    q0, q1 = states[:-1, None, 0::2], states[1:, None, 0::2]
    v0, v1 = states[:-1, None, 1::2], states[1:, None, 1::2]
    out = np.empty((len(t) - 1, substeps, states.shape[1]))
    out[..., 0::2] = (h00[:, None] * q0 + h10[:, None] * h * v0 + h01[:, None] * q1 + h11[:, None] * h * v1)
    out[..., 1::2] = (d00[:, None] * q0 / h + d10[:, None] * v0 + d01[:, None] * q1 / h + d11[:, None] * v1)
    times = (t[:-1, None] + np.diff(t)[:, None] * s[None, :]).ravel()
    return np.append(times, t[-1]), np.concatenate([out.reshape(-1, states.shape[1]), states[-1:]])


def collisions(scenario: Scenario, t: np.ndarray, states: np.ndarray, payload: np.ndarray,
               rope_samples: int = ROPE_SAMPLES, substeps: int = DENSE_SUBSTEPS) -> dict:
    """Payload and rope collisions with every obstacle (see the module docstring): ``samples``
    on the logged samples, the rest on :func:`dense_states` (``substeps`` per interval).
    ``payload`` holds the logged payload positions; the dense ones come from the states by the
    same map (``dynamics.payload_position_from_state``)."""
    if not scenario.obstacles:
        empty = {"samples": 0, "max_depth": 0.0, "first_time": None, "min_clearance": None}
        return {"payload": dict(empty), "rope": dict(empty), "any": False, "boxes": {},
                "rope_samples": rope_samples, "substeps": substeps}
    td, sd = dense_states(t, states, substeps)
    logged = np.arange(0, len(td), max(1, substeps) if len(t) > 1 else 1)  # the logged samples in td
    pd = payload_position_from_state(sd)
    boxes = {}
    payload_min = np.full(len(td), np.inf)
    rope_min = np.full(len(td), np.inf)
    for name, sd_payload, sd_rope in box_clearances(scenario, sd, pd, rope_samples):
        payload_min = np.minimum(payload_min, sd_payload)
        rope_min = np.minimum(rope_min, sd_rope)
        boxes[name] = {"payload": _collision_summary(td, sd_payload, logged),
                       "rope": _collision_summary(td, sd_rope, logged)}
    total_payload = _collision_summary(td, payload_min, logged)
    total_rope = _collision_summary(td, rope_min, logged)
    return {"payload": total_payload, "rope": total_rope,
            "any": bool(total_payload["first_time"] is not None or total_rope["first_time"] is not None),
            "boxes": boxes, "rope_samples": rope_samples, "substeps": substeps}


def stop_times(events: Sequence[tuple], end_time: float, final_modes: Sequence[int]) -> dict:
    """Per-axis stop times from the plant's switch record (see the module docstring)."""
    out = {}
    for k, name in enumerate(AXES):
        if final_modes[k] != 0:
            out[name] = None
            continue
        last = 0.0
        for time_, old, new in events:
            if new[k] == 0 and old[k] != 0:
                last = time_
        out[name] = float(last)
    trolley = None if out["x"] is None or out["y"] is None else max(out["x"], out["y"])
    out["trolley"] = trolley
    out["rope"] = out["hoist"]
    out["crane"] = None if trolley is None or out["hoist"] is None else max(trolley, out["hoist"])
    return out


def rest_summary(t: np.ndarray, states: np.ndarray, axis_error: np.ndarray, modes: np.ndarray | None,
                 plan_duration: float) -> dict:
    """How the run ends (see the module docstring); ``modes`` (M, 3) per sample (None: the
    end's velocities decide which axes move)."""
    after = t >= plan_duration - 1e-12
    positions, velocities = states[:, [0, 2, 4]], states[:, [1, 3, 5]]
    moving_end = (modes[-1] != 0) if modes is not None else (velocities[-1] != 0.0)
    first_stop = None
    if modes is not None:
        all_stuck = np.all(modes == 0, axis=1) & after
        first_stop = int(np.argmax(all_stuck)) if np.any(all_stuck) else None
    axes = {}
    hunting = False
    for k, name in enumerate(AXES):
        e = axis_error[after, k]
        signs = np.sign(e[np.abs(e) > 1e-7])
        changes = int(np.count_nonzero(np.diff(signs) != 0)) if signs.size else 0
        moved = (None if first_stop is None else
                 float(np.max(np.abs(positions[first_stop:, k] - positions[first_stop, k]))))
        axes[name] = {"final_speed": float(abs(velocities[-1, k])), "final_error": float(axis_error[-1, k]),
                      "error_sign_changes": changes, "moved_after_first_stop": moved}
        hunting |= bool(moving_end[k]) and changes >= HUNTING_SIGN_CHANGES
    if not np.any(moving_end):
        state = "at rest"
    elif hunting:
        state = "hunting"
    elif max(a["final_speed"] for a in axes.values()) < CREEP_SPEED:
        state = "creeping"
    else:
        state = "moving"
    return {"state": state, "first_stop": None if first_stop is None else float(t[first_stop]),
            "axes": axes}


def travel_excess(scenario: Scenario, states: np.ndarray) -> dict:
    """Largest excursion [m] of x_t, y_t and L beyond their limits (0 inside)."""
    lim = scenario.limits
    out = {}
    for name, column, (lo, hi) in (("x_t", 0, lim.trolley_x), ("y_t", 2, lim.trolley_y),
                                   ("L", 4, lim.rope_length)):
        q = states[:, column]
        out[name] = float(max(0.0, lo - q.min(), q.max() - hi)) if len(q) else 0.0
    return out


@dataclass(frozen=True)
class RunSignals:
    """The sampled signals of one closed-loop run that :func:`compute_metrics` reads (M samples)."""

    t: np.ndarray  # (M,) sample times [s]
    states: np.ndarray  # (M, 10) plant states
    payload: np.ndarray  # (M, 3) payload position [m]
    planned_payload: np.ndarray  # (M, 3) the plan's payload position [m]
    applied: np.ndarray  # (M, 3) forces the actuators applied [N]
    command: np.ndarray  # (M, 3) forces commanded (before saturation) [N]
    axis_error: np.ndarray  # (M, 3) q_ref - q of x_t, y_t, L [m]
    events: Sequence[tuple]  # the plant's stick/slip events (time, modes before, modes after)
    final_modes: Sequence[int] | None = None  # the modes at the end (default: the last event's)
    modes: np.ndarray | None = None  # (M, 3) stick/slip modes per sample (for ``rest``)
    friction: np.ndarray | None = None  # (M, 3) dry friction the plant applied [N]


def compute_metrics(scenario: Scenario, run: RunSignals, plan_duration: float, *,
                    settle_tolerance: float = DEFAULT_SETTLE_TOL) -> dict:
    """All metrics of one run as a JSON-ready dict; ``plan_duration`` [s] the end of the move,
    ``settle_tolerance`` [m] the band of ``settling``."""
    t, states, payload, planned_payload = run.t, run.states, run.payload, run.planned_payload
    command, axis_error, events, final_modes, modes = run.command, run.axis_error, run.events, run.final_modes, run.modes
    t = np.asarray(t, float)
    end_time = float(t[-1])
    if final_modes is None:
        final_modes = events[-1][2] if events else (0, 0, 0)
    stops = stop_times(events, end_time, final_modes)
    rest = np.array([states[-1, 0], states[-1, 2], -states[-1, 4]])
    since = stops["crane"] if stops["crane"] is not None else plan_duration
    after = t >= since - 1e-12
    displacement = np.linalg.norm(payload[after] - rest, axis=1)
    error = np.linalg.norm(payload - planned_payload, axis=1)
    during = t <= plan_duration + 1e-12
    lower, upper = scenario.limits.force_bounds()
    saturated = (command < lower - 1e-12) | (command > upper + 1e-12)
    goal = np.asarray(scenario.goal, float)
    velocity = float(np.linalg.norm(payload[-1] - payload[-2]) / (t[-1] - t[-2])) if len(t) > 1 else 0.0
    hold = np.diff(t, append=t[-1])  # each sample stands for the interval up to the next one
    # stuck per sample: the plant's modes (none given: the axis speeds alone decide, force_limited.STILL_SPEED)
    stuck = np.asarray(modes) == 0 if modes is not None else np.zeros((len(t), 3), bool)
    return {
        "collisions": collisions(scenario, t, states, payload),
        "stop_time": stops,
        "stopped": stops["crane"] is not None,
        "residual_oscillation": float(displacement.max()) if displacement.size else None,
        "residual_oscillation_since": float(since),
        "tracking": {"max": float(error.max()), "rms": float(np.sqrt(np.mean(error ** 2))),
                     "max_during_plan": float(error[during].max()),
                     "time_of_max": float(t[np.argmax(error)])},
        "max_tracking_error": float(error.max()),
        "saturation_time": {name: float(np.sum(hold[saturated[:, k]])) for k, name in enumerate(AXES)},
        "iae": {name: float(np.trapezoid(np.abs(axis_error[:, k]), t)) if len(t) > 1 else 0.0
                for k, name in enumerate(("x_t", "y_t", "L"))},
        "final": {"rest_point": rest.tolist(), "goal_error": float(np.linalg.norm(rest - goal)),
                  "payload_goal_error": float(np.linalg.norm(payload[-1] - goal)),
                  "payload_speed": float(velocity)},
        "rest": rest_summary(t, states, axis_error, None if modes is None else np.asarray(modes),
                             plan_duration),
        "settling": settling(t, states, payload, goal, plan_duration, settle_tolerance),
        "force_limited": force_limited(t, states, run.applied, axis_error, stuck, lower, upper, run.friction),
        "travel_excess": travel_excess(scenario, states),
        "plan_duration": float(plan_duration),
        "end_time": end_time,
        "samples": int(len(t)),
    }


def replan_metrics(solve_times: Sequence[float], replanned: Sequence[bool], switches: int, hz: float,
                   budget: float) -> dict:
    """The ``replan`` block (see the module docstring) from each call's CPU time [s] and
    outcome, the number of new plans that took effect, the rate [1/s] and the budget [s]."""
    times = np.asarray(solve_times, float)
    return {"count": int(len(times)),
            "solve_time_median": float(np.median(times)) if len(times) else None,
            "solve_time_p99": float(np.percentile(times, 99)) if len(times) else None,
            "misses": int(np.count_nonzero(times > budget)),
            "failures": int(len(times) - np.count_nonzero(replanned)),
            "switches": int(switches), "hz": float(hz), "budget": float(budget)}
