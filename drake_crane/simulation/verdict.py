"""The one-line verdict of a closed-loop run, and the ``simulate --check`` test (exit 3).

A run *passes* when neither the payload nor the rope enters an obstacle and every axis is
stuck at the end (``metrics["rest"]["state"] == "at rest"``, docs/SIMULATION.md); a run
that ends creeping, hunting or moving fails, as does one that collides.
"""

from __future__ import annotations

CHECK_FAILED = 3  # exit status of ``simulate --check`` for a run that fails the check


def passes(metrics: dict) -> bool:
    """True when the run is collision-free and comes to rest (see the module docstring)."""
    return not metrics["collisions"]["any"] and metrics["rest"]["state"] == "at rest"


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


def verdict_line(metrics: dict) -> str:
    """``verdict: PASS|FAIL: collision-free|COLLIDES: ...; at rest|creeping|...; max tracking
    error E mm; goal error G mm`` (lengths in mm)."""
    state = metrics["rest"]["state"]
    return (f"verdict: {'PASS' if passes(metrics) else 'FAIL'}: {_collision_text(metrics['collisions'])}; "
            f"{state} at the end; max tracking error {metrics['tracking']['max'] * 1000:.2f} mm; "
            f"goal error {metrics['final']['goal_error'] * 1000:.2f} mm")
