"""``report.md`` of a study: tables, figures, versions, scenario, and the paper's claims.

Each claim of the paper is stated with a test computed from our numbers; the verdict is
"reproduced", "not reproduced" or "n/a" (not enough data, e.g. no sweep), with the
numbers that decide it. Nothing here tunes anything: it only reads the results.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..files import write_text_atomic
from .claims import (CLAIMS, claims_rows, collision_split, evaluate_claims, feedforward_modes, nominal_rows,
                     primary_records, sweep_summary)
from ..simulation.default_gains import RULE, default_gains
from .files import LOOPS
from .replanning import replan_section, replan_summary, summary_loop
from .tuning import describe_gains


def _fmt(value, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value * scale:.{digits}f}"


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


def _sweep_table(summary: dict[str, dict]) -> str:
    lines = ["| model | runs | collision rate all / <=100% / >100% | first collision at | "
             "median stop time <=100% [s] | median residual osc. <=100% [mm] | "
             "median max error <=100% [mm] | runs not stopped (creeping, hunting) |",
             "|---|---|---|---|---|---|---|---|"]
    for model, s in summary.items():
        rates = " / ".join(_fmt(s[k], 100, 0) + ("%" if s[k] is not None else "")
                           for k in ("collision_rate", "collision_rate_low", "collision_rate_high"))
        first = _fmt(s["first_collision_variation"], 100, 0) + ("%" if s["first_collision_variation"] else "")
        lines.append(f"| {model} | {s['runs']} | {rates} | {first} | {_fmt(s['median_stop_low'], 1, 2)} | "
                     f"{_fmt(s['median_residual_low'], 1000, 2)} | {_fmt(s['median_error_low'], 1000, 2)} | "
                     f"{s['not_stopped']} ({_fmt(s['creeping'], 1, 0)}, {_fmt(s['hunting'], 1, 0)}) |")
    return "\n".join(lines)


def _claims_map_section(studies: list, figure: list[Path], failed: list = ()) -> list[str]:
    """The claims map: each variant's verdicts, the figure, and each claim's test and why."""
    rows = claims_rows(studies, failed)
    lines = ["", "## The claims map", "",
             "Which of the paper's claims hold in which variant (`claims.csv` has the numbers of each). "
             "Verdicts: reproduced (R), not reproduced (-), n/a (not enough data).", "",
             "| scenario | variant | " + " | ".join(f"claim {c['id']}" for c in CLAIMS) + " |",
             "|---|---|" + "---|" * len(CLAIMS)]
    mark = {"reproduced": "R", "not reproduced": "-", "n/a": "n/a"}
    keys = list(dict.fromkeys((r["scenario"], r["variant"]) for r in rows))
    for scenario, variant in keys:
        verdicts = {r["claim"]: r["verdict"] for r in rows if (r["scenario"], r["variant"]) == (scenario, variant)}
        lines.append(f"| {scenario} | {variant} | " + " | ".join(mark[verdicts[c['id']]] for c in CLAIMS) + " |")
    png = [p for p in figure if p.suffix == ".png"]
    if png:
        lines += ["", f"![claims map]({png[0].name})"]
    if failed:
        lines += ["", "Variants without results (no verified plans; their claims are n/a):", ""]
        lines += [f"- `{v.folder}`: {reason}" for v, reason in failed]
    lines += ["", "How each claim is tested, and why that threshold (from the paper's wording, Sec. IV):", ""]
    for c in CLAIMS:
        lines.append(f"{c['id']}. *{c['claim']}* Test: {c['test']}. Why: {c['why']}")
    return lines


def _rate(hits: int, runs: int) -> str:
    return f"{100 * hits / runs:.0f}%" if runs else "-"


def _verdict(v) -> str:
    return {True: "**reproduced**", False: "**not reproduced**"}.get(v, "n/a")


def _random_load_section(records: Sequence[dict], modes: list[str]) -> list[str]:
    """The sweep split by feedforward mode: per model and mode, the same table's numbers."""
    masses = [r["payload_mass"] for r in records if r.get("payload_mass") is not None]
    out = [f"Random loads: each run's payload mass drawn uniformly in the plans' range "
           f"({min(masses):.3f}-{max(masses):.3f} kg drawn), simulated with both feedforward modes "
           "(lift: recomputed for the run's mass; plan: the plan's stored one, for the nominal mass). "
           "The table above is the lift's; by mode:", ""]
    for mode in modes:
        summary = sweep_summary([r for r in records if r.get("feedforward") == mode])
        out += [f"Feedforward `{mode}`:", "", _sweep_table(summary), ""]
    return out


def write_study_report(out: Path, studies: list, *, total_wall_time: float, versions: dict,
                       html_replay: Path | None = None, flat: bool = False,
                       claims_map: list[Path] | None = None, engine: str = "", failed: list = ()) -> Path:
    """Write ``out/report.md`` (figures referenced relative to it) and ``summary.json``."""
    out = Path(out)
    lines = ["# drake-crane study report", ""]
    lines.append(f"Total wall time: {total_wall_time:.0f} s on {versions.get('python', '?')} / drake "
                 f"{versions.get('drake', '?')}" + (f"; {engine}." if engine else "."))
    if html_replay:
        lines.append(f"\nInteractive replay (opens offline): [{Path(html_replay).name}]({Path(html_replay).name})")
    if claims_map is not None:
        lines += _claims_map_section(studies, claims_map, failed)
    summary_json = {"versions": versions, "total_wall_time": total_wall_time, "scenarios": {}}
    for study in studies:
        section, summary = _scenario_section(study, Path(".") if flat else Path(study.folder or study.scenario.name))
        lines += section
        summary_json["scenarios"][study.folder or study.scenario.name] = summary
    lines += ["", "## Software versions", "", "```json", json.dumps(versions, indent=1), "```", ""]
    write_text_atomic(out / "summary.json", json.dumps(summary_json, indent=1, default=str))
    return write_text_atomic(out / "report.md", "\n".join(lines))


def _scenario_section(study, folder: Path) -> tuple[list[str], dict]:
    """One variant's part of the report (its figures under ``folder``) and of ``summary.json``."""
    s = study.scenario
    rows = nominal_rows(study)
    modes = feedforward_modes(study.records)
    records = primary_records(study.records)
    sweep = sweep_summary(records)
    claims = evaluate_claims(rows, sweep)
    replanned = replan_summary(records, getattr(study, "replan_records", []))
    variant = getattr(study, "variant", None)
    p = variant.friction_uncertainty if variant else 0.0
    title = f"## Scenario `{s.name}`" + (f", variant `{variant.name}`" if variant and variant.values else "")
    lines = ["", title, "", "Wall time: " + ", ".join(f"{k} {v:.0f} s" for k, v in study.wall_time.items()), ""]
    lines += _gains_lines(study) + _plan_lines(study.force_headroom, p)
    lines += ["", "### Nominal case (CM simulator, no friction perturbation)", "", _nominal_table(rows)]
    if sweep:
        lines += _sweep_section(study.records, records, sweep, modes, p)
    figures = dict(study.figures)
    comparison = next((figures.pop(name) for name in LOOPS.values() if name in figures), None)
    png = [q for q in comparison or [] if q.suffix == ".png"]
    lines += replan_section(replanned, (folder / png[0].name).as_posix() if png else None)
    if claims:
        lines += ["", "### The paper's claims", ""]
        for c in claims:
            lines.append(f"{c['id']}. {c['claim']} {_verdict(c['verdict'])}. {c['numbers']}. (Test: {c['test']}.)")
    lines += ["", "### Figures", ""]
    for name, paths in figures.items():
        png = [q for q in paths if q.suffix == ".png"][0]
        lines += [f"![{name}]({(folder / png.name).as_posix()})", ""]
    lines += ["### Scenario", "", "```yaml", s.source_text.rstrip(), "```"]
    summary = {"nominal": rows, "sweep": sweep, "claims": claims, "wall_time": study.wall_time,
               "gains": (study.gains or default_gains(s)).to_dict(), "force_headroom": study.force_headroom,
               "friction_uncertainty": p,
               "sweep_by_feedforward": {m: sweep_summary([r for r in study.records if r.get("feedforward") == m])
                                        for m in modes},
               "variant": variant.name if variant else "base", "values": variant.values if variant else {},
               "tuning_at_bounds": study.tuning.at_bounds if study.tuning else []}
    if replanned:  # "replanning" or "retiming"
        summary[LOOPS[summary_loop(replanned)]] = replanned
    return lines, summary


def _gains_lines(study) -> list[str]:
    """How the PI gains were chosen: tuned (with the tuning's numbers) or the defaults."""
    s = study.scenario
    if not study.tuning:
        return [f"PI gains: the simulator's defaults, derived from the crane ({RULE}) for the payload "
                f"mass each run's controller knows; at the scenario's {s.crane.mass_payload:g} kg "
                f"[N/m, N/(m s)]: {describe_gains(default_gains(s))}."]
    t = study.tuning
    objective = ("" if t.objective is None else "objective (summed IAE + feedback effort) "
                 f"{t.initial_objective:.4g} -> {t.objective:.4g} m s, ")
    kept = f" Kept at the start (the plan does not move them): {', '.join(t.untuned)}." if t.untuned else ""
    kept += (f" On the decay floor (half the default rule's decay rate): {', '.join(t.at_decay_floor)}."
             if t.at_decay_floor else "")
    lines = [f"PI gains tuned on the NFM plan ({t.evaluations} closed-loop runs, {t.wall_time:.0f} s): "
             f"{objective}summed IAE {t.initial_iae:.4g} -> {t.iae:.4g} m s. "
             f"Gains [N/m, N/(m s)]: {describe_gains(study.gains)} (also in `gains.json`).{kept}"]
    if t.at_bounds:
        lines += ["", "**The tuning ended at a search bound** (" + ", ".join(t.at_bounds) +
                  "): the objective may fall further outside the search box "
                  "(`drake_crane.study.tuning.search_box`, `BOX_FACTOR`)."]
    return lines


def _plan_lines(headroom: float, p: float) -> list[str]:
    """What the plans were made for: force headroom and dry-friction band."""
    return ["", f"Plans with {headroom:g} N of force headroom: every actuator-force limit tightened by "
            "that much when planning (`--force-headroom`)." if headroom > 0 else
            "Plans are time-optimal at the actuator-force limits (no `--force-headroom`).", "",
            f"Plans robust to a dry-friction uncertainty P = {p:g} (`--friction-uncertainty`): "
            f"their force limits hold for any real dry friction within +-{p:.0%} of the model's." if p > 0
            else "Plans made for the model's nominal friction (friction uncertainty P = 0)."]


def _sweep_section(all_records: list[dict], records: list[dict], sweep: dict, modes: list[str], p: float) -> list[str]:
    """The robustness sweep's table, by feedforward mode with random loads, and split at P."""
    lines = ["", f"### Robustness sweep ({sweep['CM']['runs']} runs per model, 2%..150%)", "",
             _sweep_table(sweep), "",
             "Runs not stopped: some axis still slipping at the end of the run (3 s after the plan). "
             "Creeping: slower than 1 mm/s with the error keeping its sign (the PI's integrator "
             "pushing a stuck axis's last millimetre against stiction; it comes to rest later); "
             "hunting: an axis still moving whose error changed sign twice or more after the plan "
             "(docs/SIMULATION.md, \"Coming to rest\")."]
    if modes:
        lines += ["", *_random_load_section(all_records, modes)]
    if p > 0:
        split = collision_split(records, p)
        lines += ["", f"Collision rate split at the planned-for uncertainty P = {100 * p:.0f}%:", "",
                  "| model | collisions, variation <= P | collisions, variation > P |", "|---|---|---|"]
        for model, (cl, nl, ch, nh) in split.items():
            lines.append(f"| {model} | {cl} of {nl} ({_rate(cl, nl)}) | {ch} of {nh} ({_rate(ch, nh)}) |")
    return lines
