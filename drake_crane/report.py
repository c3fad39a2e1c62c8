"""``report.md`` of a study: tables, figures, versions, scenario, and the paper's claims.

Each claim of the paper is stated with a test computed from our numbers; the verdict is
"reproduced", "not reproduced" or "n/a" (not enough data, e.g. no sweep), with the
numbers that decide it. Nothing here tunes anything: it only reads the results.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .io import write_text_atomic

MODELS = ("CM", "SM", "NFM")
PAPER_NFM_ERROR = 0.0224  # the paper's largest NFM payload error in the nominal case [m]


def _fmt(value, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value * scale:.{digits}f}"


def nominal_rows(study) -> list[dict]:
    """Per model: the nominal-case numbers used by the table and the claims."""
    rows = []
    for model in MODELS:
        if model not in study.nominal:
            continue
        m = study.nominal[model].metrics
        sim = study.nominal[model]
        u_ff = np.asarray(sim.extras["u_ff"])
        plan_end = sim.t <= study.plans[model].duration + 1e-9
        deviation = np.abs(sim.forces - u_ff)[plan_end]
        col = m["collisions"]
        rows.append({
            "model": model, "T": study.plans[model].duration, "solve_time": study.plans[model].solve_time,
            "collision": col["any"], "payload_samples": col["payload"]["samples"],
            "rope_samples": col["rope"]["samples"],
            "depth": max(col["payload"]["max_depth"], col["rope"]["max_depth"]),
            "stop_time": m["stop_time"]["crane"], "residual": m["residual_oscillation"],
            "max_error": m["tracking"]["max"], "rms_error": m["tracking"]["rms"],
            "saturation": m["saturation_time"], "saturation_total": sum(m["saturation_time"].values()),
            "force_deviation_rms": float(np.sqrt(np.mean(deviation ** 2))),
            "force_deviation_max": float(deviation.max()),
            "iae": float(sum(m["iae"].values())),
        })
    return rows


def _nominal_table(rows: list[dict]) -> str:
    head = ("| model | T [s] | solve [s] | collision (payload/rope samples, depth mm) | stop time [s] | "
            "residual osc. [mm] | max / RMS error [mm] | saturation x/y/hoist [s] | "
            "RMS(u - u_ff) [N] | summed IAE [m s] |\n|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        col = "no" if not r["collision"] else f"YES ({r['payload_samples']}/{r['rope_samples']}, {_fmt(r['depth'], 1000, 1)})"
        sat = "/".join(_fmt(r["saturation"][a], 1, 2) for a in ("x", "y", "hoist"))
        lines.append(f"| {r['model']} | {_fmt(r['T'])} | {_fmt(r['solve_time'], 1, 1)} | {col} | "
                     f"{_fmt(r['stop_time'], 1, 2)} | {_fmt(r['residual'], 1000, 2)} | "
                     f"{_fmt(r['max_error'], 1000, 2)} / {_fmt(r['rms_error'], 1000, 2)} | {sat} | "
                     f"{_fmt(r['force_deviation_rms'], 1, 3)} | {_fmt(r['iae'], 1, 4)} |")
    return "\n".join(lines)


def sweep_summary(records: Sequence[dict], up_to: float = 1.0) -> dict[str, dict]:
    """Per model: collision rates and medians of stop time and residual oscillation."""
    out = {}
    for model in MODELS:
        rows = [r for r in records if r["model"] == model]
        if not rows:
            continue
        low = [r for r in rows if r["variation"] <= up_to + 1e-12]
        high = [r for r in rows if r["variation"] > up_to + 1e-12]

        def rate(rs):
            return float(np.mean([r["collision"] for r in rs])) if rs else None

        def median(rs, key):
            values = [r[key] for r in rs if r[key] is not None]
            return float(np.median(values)) if values else None

        first = [r["variation"] for r in sorted(rows, key=lambda r: r["variation"]) if r["collision"]]
        out[model] = {"runs": len(rows), "collision_rate": rate(rows), "collision_rate_low": rate(low),
                      "collision_rate_high": rate(high), "collisions_low": sum(r["collision"] for r in low), "runs_low": len(low),
                      "first_collision_variation": first[0] if first else None,
                      "median_stop_low": median(low, "stop_time"),
                      "median_residual_low": median(low, "residual_oscillation"),
                      "median_error_low": median(low, "max_tracking_error"),
                      "not_stopped": sum(r["stop_time"] is None for r in rows)}
    return out


def _sweep_table(summary: dict[str, dict]) -> str:
    lines = ["| model | runs | collision rate all / <=100% / >100% | first collision at | "
             "median stop time <=100% [s] | median residual osc. <=100% [mm] | "
             "median max error <=100% [mm] | runs not stopped |",
             "|---|---|---|---|---|---|---|---|"]
    for model, s in summary.items():
        rates = " / ".join(_fmt(s[k], 100, 0) + ("%" if s[k] is not None else "")
                           for k in ("collision_rate", "collision_rate_low", "collision_rate_high"))
        first = _fmt(s["first_collision_variation"], 100, 0) + ("%" if s["first_collision_variation"] else "")
        lines.append(f"| {model} | {s['runs']} | {rates} | {first} | {_fmt(s['median_stop_low'], 1, 2)} | "
                     f"{_fmt(s['median_residual_low'], 1000, 2)} | {_fmt(s['median_error_low'], 1000, 2)} | "
                     f"{s['not_stopped']} |")
    return "\n".join(lines)


def evaluate_claims(rows: list[dict], summary: dict[str, dict]) -> list[dict]:
    """The paper's five claims, each with a verdict and the numbers behind it."""
    by = {r["model"]: r for r in rows}
    claims = []
    # 1. CM/SM tracked closely, NFM saturates for long stretches.
    if all(m in by for m in MODELS):
        sat = {m: by[m]["saturation_total"] for m in MODELS}
        dev = {m: by[m]["force_deviation_rms"] for m in MODELS}
        ok = (sat["NFM"] > 0.1 and sat["NFM"] > 3 * max(sat["CM"], sat["SM"], 1e-3)
              and dev["NFM"] > max(dev["CM"], dev["SM"]))
        claims.append({"claim": "CM and SM plans are tracked closely (simulated forces match planned "
                                "ones); NFM saturates the actuators for long stretches.",
                       "verdict": ok,
                       "numbers": "saturation time (sum of axes) CM %.2f s, SM %.2f s, NFM %.2f s; RMS "
                                  "|u - u_ff| during the plan CM %.3f N, SM %.3f N, NFM %.3f N"
                                  % (sat["CM"], sat["SM"], sat["NFM"], dev["CM"], dev["SM"], dev["NFM"]),
                       "test": "NFM saturated > 0.1 s and > 3x CM and SM; NFM force deviation largest"})
        # 2. NFM collides in the nominal case.
        claims.append({"claim": "NFM's tracking error leads to collisions in the nominal case "
                                f"(paper: payload errors up to {PAPER_NFM_ERROR} m).",
                       "verdict": bool(by["NFM"]["collision"]) and not by["CM"]["collision"],
                       "numbers": "nominal max payload error CM %.1f mm, SM %.1f mm, NFM %.1f mm; "
                                  "collisions CM %s, SM %s, NFM %s"
                                  % (1000 * by["CM"]["max_error"], 1000 * by["SM"]["max_error"],
                                     1000 * by["NFM"]["max_error"], by["CM"]["collision"],
                                     by["SM"]["collision"], by["NFM"]["collision"]),
                       "test": "NFM nominal run collides and CM's does not"})
    if all(m in summary for m in MODELS):
        med = {m: summary[m]["median_residual_low"] for m in MODELS}
        if None not in med.values():
            claims.append({"claim": "Up to ~100% friction uncertainty, NFM's median residual oscillation "
                                    "is more than twice that of CM and SM.",
                           "verdict": med["NFM"] > 2 * med["CM"] and med["NFM"] > 2 * med["SM"],
                           "numbers": "median residual oscillation (<=100%%) CM %.2f mm, SM %.2f mm, NFM %.2f mm"
                                      " (NFM/CM %.2f, NFM/SM %.2f)"
                                      % (1000 * med["CM"], 1000 * med["SM"], 1000 * med["NFM"],
                                         med["NFM"] / max(med["CM"], 1e-12), med["NFM"] / max(med["SM"], 1e-12)),
                           "test": "median NFM > 2 x median CM and > 2 x median SM"})
        cm, sm = summary["CM"], summary["SM"]
        claims.append({"claim": "Collisions for CM appear only beyond ~100% uncertainty; SM collides "
                                "more often.",
                       "verdict": cm["collisions_low"] == 0 and sm["collision_rate"] > cm["collision_rate"],
                       "numbers": "CM collisions at <=100%%: %d of %d runs, first at %s; collision rate "
                                  "CM %.0f%%, SM %.0f%%, NFM %.0f%%"
                                  % (cm["collisions_low"], cm["runs_low"],
                                     "-" if cm["first_collision_variation"] is None
                                     else f"{100 * cm['first_collision_variation']:.0f}%",
                                     100 * cm["collision_rate"], 100 * sm["collision_rate"],
                                     100 * summary["NFM"]["collision_rate"]),
                       "test": "no CM collision at <=100% and SM's collision rate above CM's"})
        stops = {m: summary[m]["median_stop_low"] for m in MODELS}
        if None not in stops.values():
            spread = (max(stops.values()) - min(stops.values())) / max(min(stops.values()), 1e-9)
            claims.append({"claim": "Stop time shows no clear winner.",
                           "verdict": spread < 0.10,
                           "numbers": "median stop time (<=100%%) CM %.2f s, SM %.2f s, NFM %.2f s "
                                      "(spread %.0f%% of the smallest)"
                                      % (stops["CM"], stops["SM"], stops["NFM"], 100 * spread),
                           "test": "medians within 10% of each other"})
    return claims


def _verdict(v) -> str:
    return {True: "**reproduced**", False: "**not reproduced**"}.get(v, "n/a")


def write_study_report(out: Path, studies: list, *, total_wall_time: float, versions: dict,
                       html_replay: Path | None = None, flat: bool = False) -> Path:
    """Write ``out/report.md`` (figures referenced relative to it) and ``summary.json``."""
    out = Path(out)
    lines = ["# drake-crane study report", ""]
    lines.append(f"Total wall time: {total_wall_time:.0f} s on {versions.get('python', '?')} / drake "
                 f"{versions.get('drake', '?')}.")
    if html_replay:
        lines.append(f"\nInteractive replay (opens offline): [{Path(html_replay).name}]({Path(html_replay).name})")
    summary_json = {"versions": versions, "total_wall_time": total_wall_time, "scenarios": {}}
    for study in studies:
        s = study.scenario
        folder = Path(".") if flat else Path(study.folder or s.name)
        rows = nominal_rows(study)
        sweep = sweep_summary(study.records)
        claims = evaluate_claims(rows, sweep)
        lines += ["", f"## Scenario `{s.name}`", "",
                  "Wall time: " + ", ".join(f"{k} {v:.0f} s" for k, v in study.wall_time.items()), ""]
        if study.tuning:
            t = study.tuning
            lines.append(f"PI gains tuned by summed IAE on the NFM plan ({t.evaluations} closed-loop runs, "
                         f"{t.wall_time:.0f} s): summed IAE {t.initial_iae:.4f} -> {t.iae:.4f} m s. "
                         f"Gains: `{json.dumps(study.gains.to_dict())}` (also in `gains.json`).")
        else:
            lines.append(f"PI gains (defaults): `{json.dumps(study.gains.to_dict())}`.")
        headroom = study.force_headroom
        lines.append("")
        lines.append(f"Plans with {headroom:g} N of force headroom: every actuator-force limit tightened by "
                     "that much when planning (`--force-headroom`)." if headroom > 0 else
                     "Plans are time-optimal at the actuator-force limits (no `--force-headroom`).")
        lines += ["", "### Nominal case (CM simulator, no friction perturbation)", "", _nominal_table(rows)]
        if sweep:
            lines += ["", f"### Robustness sweep ({sweep['CM']['runs']} runs per model, 2%..150%)", "",
                      _sweep_table(sweep)]
        if claims:
            lines += ["", "### The paper's claims", ""]
            for i, c in enumerate(claims, 1):
                lines.append(f"{i}. {c['claim']} {_verdict(c['verdict'])}. {c['numbers']}. "
                             f"(Test: {c['test']}.)")
        lines += ["", "### Figures", ""]
        for name, paths in study.figures.items():
            png = [p for p in paths if p.suffix == ".png"][0]
            lines.append(f"![{name}]({(folder / png.name).as_posix()})")
            lines.append("")
        lines += ["### Scenario", "", "```yaml", s.source_text.rstrip(), "```"]
        summary_json["scenarios"][s.name] = {"nominal": rows, "sweep": sweep, "claims": claims,
                                             "wall_time": study.wall_time,
                                             "gains": study.gains.to_dict(),
                                             "force_headroom": headroom}
    lines += ["", "## Software versions", "", "```json", json.dumps(versions, indent=1), "```", ""]
    write_text_atomic(out / "summary.json", json.dumps(summary_json, indent=1, default=str))
    return write_text_atomic(out / "report.md", "\n".join(lines))
