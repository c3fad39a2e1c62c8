"""The sweep with and without a loop, side by side: replanning (``study --replan HZ``) or
path-velocity retiming (``study --retime HZ``). Per model the collision rate, stop time and
rest of the same runs (same plan, friction draw, seed and mass) without and with the loop,
and the loop's calls and their CPU times."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..models import MODELS
from .files import LOOPS, loop_of


def _median(values) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else None


# Where the side-by-side table splits the sweep [fraction of the friction]: up to 30 % off, a
# time-optimal plan is tracked without collisions in most runs (and a plan robust to a 30 %
# band in all); beyond it the runs that collide are the ones replanning and retiming are for.
SPLIT = 0.3
# A run "ends at the goal" when it comes to rest or its final rest point is this close [m].
GOAL_TOLERANCE = 1e-3


def _ends_at_goal(row: dict) -> bool:
    error = row.get("goal_error")
    return row.get("rest_state") == "at rest" or (error is not None and error <= GOAL_TOLERANCE)


def _held(rows: Sequence[dict]) -> int | None:
    """The runs that end with an axis held by dry friction at its force limit (None if a
    row was written before the ``force_limited`` field existed)."""
    if any(r.get("force_limited") is None for r in rows):
        return None
    return int(sum(bool(r["force_limited"]) for r in rows))


def _side(rows: Sequence[dict], up_to: float) -> dict:
    """Collision rates (all, variation <= ``up_to``, above), stop time and how some runs end
    (``at_goal``: at rest, or within :data:`GOAL_TOLERANCE` of the goal; rows without a
    ``goal_error`` count only when at rest; ``force_limited``: :func:`_held`)."""
    low = [r for r in rows if r["variation"] <= up_to + 1e-12]
    high = [r for r in rows if r["variation"] > up_to + 1e-12]

    def rate(rs):
        return float(np.mean([r["collision"] for r in rs])) if rs else None

    return {"runs": len(rows), "collisions": int(sum(r["collision"] for r in rows)),
            "collision_rate": rate(rows), "collision_rate_low": rate(low), "collision_rate_high": rate(high),
            "median_stop_time": _median(r["stop_time"] for r in rows),
            "not_stopped": int(sum(r["stop_time"] is None for r in rows)),
            "at_rest": int(sum(r.get("rest_state") == "at rest" for r in rows)),
            "at_goal": int(sum(_ends_at_goal(r) for r in rows)), "force_limited": _held(rows)}


def replan_summary(records: Sequence[dict], replan_records: Sequence[dict], up_to: float = SPLIT) -> dict[str, dict]:
    """Per model: ``without`` and ``with`` (:func:`_side`) over the runs that have both, the
    ``split``, and the loop's block under its name (``"replan"`` or ``"retime"``, from the rows,
    :func:`~.files.loop_of`): :func:`_replan_block` or :func:`_retime_block`."""
    out = {}
    for model in MODELS:
        key = lambda r: (r["run"], r.get("feedforward"))  # noqa: E731
        replanned = {key(r): r for r in replan_records if r["model"] == model}
        plain = [r for r in records if r["model"] == model and key(r) in replanned]
        if not plain:
            continue
        paired = [replanned[key(r)] for r in plain]
        loop = loop_of(paired[0])
        block = _retime_block(paired) if loop == "retime" else _replan_block(paired)
        out[model] = {"without": _side(plain, up_to), "with": _side(paired, up_to), loop: block,
                      "split": float(up_to)}
    return out


def summary_loop(summary: dict[str, dict]) -> str:
    """The loop of a non-empty :func:`replan_summary`: ``"replan"`` or ``"retime"``."""
    return "retime" if "retime" in next(iter(summary.values())) else "replan"


def _cpu(rows: Sequence[dict]) -> dict:
    """CPU per call [s] over the runs: the median of the runs' medians, the largest p99 of a run."""
    p99 = [r["replan_solve_time_p99"] for r in rows if r["replan_solve_time_p99"] is not None]
    return {"solve_time_median": _median(r["replan_solve_time_median"] for r in rows),
            "solve_time_p99": max(p99) if p99 else None}


def _replan_block(rows: Sequence[dict]) -> dict:
    """The replans: per run (median), CPU per replan [s] (:func:`_cpu`), misses and failures
    summed over the runs, the rate [1/s] and the budget [s]."""
    return {"hz": rows[0]["replan_hz"], "budget": rows[0]["replan_budget"],
            "replans_per_run": _median(r["replan_count"] for r in rows), **_cpu(rows),
            "count": int(sum(r["replan_count"] for r in rows)),
            "misses": int(sum(r["replan_misses"] for r in rows)),
            "failures": int(sum(r["replan_failures"] for r in rows)),
            "switches": int(sum(r["replan_switches"] for r in rows))}


def _retime_block(rows: Sequence[dict]) -> dict:
    """The retimer's calls: per run (median), CPU per call [s] (:func:`_cpu`), the calls, the
    retimed plans that took effect and the holds summed over the runs, the runs whose move was
    stopped on its path, the rate [1/s]."""
    return {"hz": rows[0]["replan_hz"], "calls_per_run": _median(r["replan_count"] for r in rows), **_cpu(rows),
            "count": int(sum(r["replan_count"] for r in rows)),
            "switches": int(sum(r["replan_switches"] for r in rows)),
            "holds": int(sum(r["retime_holds"] for r in rows)),
            "stopped": int(sum(bool(r["retime_stopped"]) for r in rows))}


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.0f}%"


def _sec(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _ms(value, digits: int = 0) -> str:
    return "-" if value is None else f"{1000 * value:.{digits}f}"


def _count(value) -> str:
    return "-" if value is None else str(value)


def _sides(s: dict) -> str:
    """A table row's cells of the runs without -> with the loop, from its runs to its runs not stopped."""
    a, b = s["without"], s["with"]
    rates = " / ".join(f"{_pct(a[k])} -> {_pct(b[k])}"
                       for k in ("collision_rate", "collision_rate_low", "collision_rate_high"))
    ends = " | ".join(f"{_count(a.get(k))} -> {_count(b.get(k))}"
                      for k in ("at_rest", "at_goal", "not_stopped", "force_limited"))
    return f"{a['runs']} | {rates} | {_sec(a['median_stop_time'])} -> {_sec(b['median_stop_time'])} | {ends}"


def _header(row: str) -> list[str]:
    """A markdown table's header ``row`` and the rule under it, one ``---`` per column."""
    return [row, "|" + "---|" * (row.count("|") - 1)]


def replan_section(summary: dict[str, dict], figure: str | None = None) -> list[str]:
    """The report's lines of :func:`replan_summary` (empty without replanning or retimed runs)."""
    if not summary:
        return []
    head, loop = next(iter(summary.values())), summary_loop(summary)
    first, split = head[loop], f"{100 * head.get('split', SPLIT):.0f}%"
    name = LOOPS[loop]
    lines = ["", f"### With and without {name} ({first['hz']:g} Hz)", ""]
    sides = (f"| model | runs | collision rate all / <={split} / >{split} | median stop time [s] | "
             "runs at rest at the end | runs at rest or within 1 mm of the goal | runs not stopped | "
             "runs held at a force limit | ")
    if loop == "replan":
        lines += ["The same sweep runs (plan, friction draw, seed, payload) simulated without and with replanning "
                  "(`--replan`: the planner's replanner, each new plan in effect one period after the state it "
                  f"starts from; CPU budget {first['budget'] * 1000:.0f} ms per replan, counted, not enforced). "
                  "Each cell: without -> with.", "",
                  *_header(sides + "replans per run | CPU per replan median / p99 [ms] | misses / failures |")]
        lines += [f"| {model} | {_sides(s)} | {_sec(r['replans_per_run'], 0)} | {_ms(r['solve_time_median'])} / "
                  f"{_ms(r['solve_time_p99'])} | {r['misses']} / {r['failures']} of {r['count']} |"
                  for model, s in summary.items() for r in [s[loop]]]
        notes = ("Misses: replans over the budget; failures: replans that kept the plan in effect (not solved, "
                 "re-check failed, or no safe plan from the state).")
    else:
        lines += ["The same sweep runs (plan, friction draw, seed, payload) simulated without and with path-velocity "
                  "retiming (`--retime`: the plan's own path run slower where the PI needs the force or the crane "
                  "is behind, each retimed plan dense re-checked, the payload's sway damped; each run lasts the "
                  "settling time after the slowest retimed move would end). Each cell: without -> with.", "",
                  *_header(sides + "calls per run | retimed plans | holds | runs stopped | "
                                   "CPU per call median / p99 [ms] |")]
        lines += [f"| {model} | {_sides(s)} | {_sec(r['calls_per_run'], 0)} | {r['switches']} | {r['holds']} | "
                  f"{r['stopped']} | {_ms(r['solve_time_median'], 1)} / {_ms(r['solve_time_p99'], 1)} |"
                  for model, s in summary.items() for r in [s[loop]]]
        notes = ("Retimed plans: the calls' plans that took effect; holds: calls that stopped the path clock "
                 "for an axis far behind its reference; runs stopped: runs whose move was abandoned on its "
                 "path for an axis stuck too long.")
    lines += ["", "Stop time: when every axis came to rest for good (runs not stopped have none). Held at a "
              "force limit: the run ends with an axis stuck short of its reference, its actuator at the limit "
              "toward it (`force_limited` in runs.jsonl names the axes). " + notes
              + " The CPU times are this machine's (`time.process_time`)."]
    if figure:
        lines += ["", f"![with and without {name}]({figure})"]
    return lines
