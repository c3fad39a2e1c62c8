"""A study's files beyond the tasks' own: per-variant figures, ``runs.csv``/``runs.json``,
``claims.csv``, the claims-map figure and ``report.md``."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from . import figures
from ..files import write_text_atomic
from .claims import claims_rows, write_claims_csv
from .report import write_study_report
from .claims import primary_records
from .files import LOOPS, loop_of
from ..simulation.uncertainty import dry_profiles, simulator_friction


def scenario_figures(study, out: Path) -> dict[str, list[Path]]:
    """The paper's figures of one variant, into its folder ``out``."""
    s = study.scenario
    figs = {
        "guess_vs_optimized": figures.guess_vs_optimized(s, study.plans["CM"], out / "fig_guess_vs_optimized"),
        "forces": figures.forces(s, study.nominal, out / "fig_forces"),
        "trajectories": figures.trajectories(s, study.plans, study.nominal, out / "fig_trajectories"),
    }
    records = primary_records(study.records)  # random loads: the lift feedforward's runs
    if records:
        levels = sorted({(r["variation"], r["seed"]) for r in records})
        profiles = []
        for variation, seed in levels:
            prof = dry_profiles(simulator_friction(s, variation, seed), s)
            prof["variation"] = variation
            profiles.append(prof)
        figs["friction_profiles"] = figures.friction_profiles(s, profiles, out / "fig_friction_profiles")
        figs["sweep"] = figures.sweep(s.name, records, out / "fig_sweep")
        figs["collision_rate"] = figures.collision_rate(s.name, records, out / "fig_collision_rate")
    looped = primary_records(getattr(study, "replan_records", []))
    if looped:  # "replanning" or "retiming"
        name = LOOPS[loop_of(looped[0])]
        figs[name] = figures.replanning(s.name, records, looped, out / f"fig_{name}", loop=name)
    return figs


def write_runs_csv(path: Path, records: list[dict]) -> None:
    """Every sweep run, one row each (columns: the union of the records' keys, in order)."""
    if not records:
        return
    keys = list(dict.fromkeys(k for r in records for k in r))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, lineterminator="\n", restval="")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in records)
    write_text_atomic(path, buffer.getvalue())


def write_study_outputs(out: Path, studies: list, *, total_wall_time: float, versions: dict,
                        engine: str, failed: list | None = None) -> Path:
    """runs.csv, runs.json, claims.csv, fig_claims_map and report.md of a finished study;
    ``failed``: (variant, reason) of the variants that could not be planned (claims n/a)."""
    records = [r for s in studies for r in (*s.records, *s.replan_records)]  # loop_of marks the latter
    write_runs_csv(out / "runs.csv", records)
    write_text_atomic(out / "runs.json", json.dumps(records, indent=1))
    rows = claims_rows(studies, failed or [])
    write_claims_csv(out / "claims.csv", rows)
    fig = figures.claims_map(rows, out / "fig_claims_map")
    return write_study_report(out, studies, total_wall_time=total_wall_time, versions=versions,
                              claims_map=fig, engine=engine, failed=failed or [])
