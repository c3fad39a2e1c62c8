"""The one-line verdict of a closed-loop run, and the ``simulate --check`` test (exit 3).

A run *passes* when neither the payload nor the rope enters an obstacle and the run
*settles* in crane terms: from some time on, to the end of the simulated window, the
payload stays within the tolerance of the goal and its swing within the same band
(``metrics["settling"]``, :mod:`.settling`; ``simulate --settle-tol``). How the run ends in
the paper's terms (``at rest``, ``creeping``, ``hunting``, ``moving``: ``metrics["rest"]``)
is said beside it: a run creeping its last half millimetre inside the band passes, one at
rest outside it does not. Metrics without a ``settling`` block (files from before it) pass
on the paper's rule, at rest at the end. An axis that ends held by dry friction with its
actuator at the force limit (``metrics["force_limited"]``, :mod:`.force_limited`) is named
after how the run ends: it is why such a run stops short; files without that block say
nothing of it.
"""

from __future__ import annotations

CHECK_FAILED = 3  # exit status of ``simulate --check`` for a run that fails the check


def settled(metrics: dict) -> bool:
    """True when the run settles within its tolerance by the end of the window (files
    without the ``settling`` metrics: when it is at rest at the end)."""
    s = metrics.get("settling")
    return metrics["rest"]["state"] == "at rest" if s is None else bool(s["settled"])


def passes(metrics: dict) -> bool:
    """True when the run is collision-free and settles (see the module docstring)."""
    return not metrics["collisions"]["any"] and settled(metrics)


def _collision_text(collisions: dict) -> str:
    if not collisions["any"]:
        return "collision-free"
    hits = []
    for box, parts in sorted(collisions["boxes"].items(), key=lambda kv: _first(kv[1])):
        for part in ("payload", "rope"):
            c = parts[part]
            if c["samples"]:
                hits.append(f"{part} in {box} from {c['first_time']:.3f} s (max depth {c['max_depth'] * 1000:.1f} mm)")
    return "COLLIDES: " + ", ".join(hits)


def _first(parts: dict) -> float:
    times = [parts[p]["first_time"] for p in ("payload", "rope") if parts[p]["first_time"] is not None]
    return min(times, default=float("inf"))


def settling_text(metrics: dict) -> str:
    """``settled within +-2 mm from 5.41 s (T + 0.23 s)`` or why not (empty for metrics
    without the ``settling`` block)."""
    s = metrics.get("settling")
    if s is None:
        return ""
    band = f"+-{s['tolerance'] * 1000:g} mm"
    if s["settled"]:
        d = s["after_plan"]
        when = f"T + {d:.2f} s" if d >= 0 else f"{-d:.2f} s before the plan's end T"
        return f"settled within {band} from {s['time']:.2f} s ({when})"
    parts = []
    if s["position_time"] is None:
        parts.append(f"{s['final_goal_distance'] * 1000:.2f} mm from the goal")
    if s["swing_time"] is None:
        parts.append(f"swinging {s['final_swing'] * 1000:.2f} mm")
    return f"not settled within {band} by the end ({s['window_end']:.2f} s: {' and '.join(parts)})"


def force_limited_text(metrics: dict) -> str:
    """``x held by dry friction at its 8 N limit, 24.2 mm short of its reference`` per axis
    held at the end, joined by ``; `` (empty when none is, or for metrics without the
    ``force_limited`` block)."""
    block = metrics.get("force_limited")
    if block is None:
        return ""
    return "; ".join(f"{name} held by dry friction at its {a['limit']:g} N limit, "
                     f"{abs(a['error']) * 1000:.1f} mm short of its reference"
                     for name, a in block["axes"].items() if a["held_at_end"])


def verdict_line(metrics: dict) -> str:
    """``verdict: PASS|FAIL: collision-free|COLLIDES: ...; at rest|creeping|... at the end[; x
    held by dry friction at its 8 N limit, 24.2 mm short of its reference]; max tracking
    error E mm; goal error G mm; settled within +-tol from t_s (T + d)`` (lengths in mm)."""
    state = metrics["rest"]["state"]
    settling = settling_text(metrics)
    held = force_limited_text(metrics)
    return (f"verdict: {'PASS' if passes(metrics) else 'FAIL'}: {_collision_text(metrics['collisions'])}; "
            f"{state} at the end{'; ' + held if held else ''}; "
            f"max tracking error {metrics['tracking']['max'] * 1000:.2f} mm; "
            f"goal error {metrics['final']['goal_error'] * 1000:.2f} mm" + (f"; {settling}" if settling else ""))
