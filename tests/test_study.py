"""The comparative study end to end on real plans, reduced (3 sweep runs per model).

Checks that every output exists and is consistent: every run is present once, metrics are
finite, figures are written as PNG and SVG, the report has its tables, claims and
versions, and the gains file is the tuned one and loads in ``simulate``.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from drake_crane.study.claims import evaluate_claims, nominal_rows, sweep_summary
from drake_crane.scenario import load_scenario
from drake_crane.simulation.controller import PIGains
from drake_crane.study import MODELS, study_scenario, variation_levels, write_runs_csv

RUNS = 3


@pytest.fixture(scope="module")
def reduced_study(tmp_path_factory, planned):
    scenario = load_scenario("hoist_over")
    plans = {m: planned("hoist_over", m) for m in MODELS}
    out = tmp_path_factory.mktemp("study")
    study = study_scenario(scenario, out, runs=RUNS, seed=7, jobs=2, tuning_evaluations=12,
                           plans=plans, progress=lambda m: None)
    return study, out


def test_variation_levels_span_the_paper_range():
    levels = variation_levels(75)
    assert len(levels) == 75
    assert levels[0] == pytest.approx(0.02) and levels[-1] == pytest.approx(1.5)
    assert np.allclose(np.diff(levels), np.diff(levels)[0])


def test_every_run_present_once_with_finite_metrics(reduced_study):
    study, out = reduced_study
    keys = {(r["model"], r["run"]) for r in study.records}
    assert keys == {(m, i) for m in MODELS for i in range(RUNS)}
    assert len(study.records) == 3 * RUNS
    for r in study.records:
        for name in ("max_tracking_error", "rms_tracking_error", "iae_sum", "max_penetration",
                     "saturation_x", "saturation_y", "saturation_hoist"):
            assert math.isfinite(r[name]), (name, r)
        assert r["residual_oscillation"] is None or math.isfinite(r["residual_oscillation"])
    # Same run index -> same perturbation seed and level for every model (a fair comparison).
    for i in range(RUNS):
        rows = [r for r in study.records if r["run"] == i]
        assert len({(r["seed"], r["variation"]) for r in rows}) == 1
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 3 * RUNS and all(json.loads(line)["scenario"] == "hoist_over" for line in lines)


def test_files_figures_and_gains(reduced_study):
    study, out = reduced_study
    for model in MODELS:
        assert (out / f"plan_{model}.npz").exists() and (out / f"sim_{model}.npz").exists()
    for name in ("guess_vs_optimized", "forces", "trajectories", "friction_profiles", "sweep",
                 "collision_rate"):
        for ext in ("png", "svg"):
            path = out / f"fig_{name}.{ext}"
            assert path.exists() and path.stat().st_size > 5000, path
    gains = PIGains.load(out / "gains.json")
    assert gains.to_dict() == study.gains.to_dict()
    # The tuned gains reproduce the reported IAE on the NFM plan (a real re-simulation).
    nfm_iae = sum(study.nominal["NFM"].metrics["iae"].values())
    assert nfm_iae == pytest.approx(study.tuning.iae, rel=1e-6)


def test_report_tables_claims_and_versions(reduced_study, tmp_path):
    from drake_crane.files import versions
    from drake_crane.study.report import write_study_report

    study, out = reduced_study
    report = write_study_report(tmp_path, [study], total_wall_time=1.0, versions=versions()).read_text()
    assert "### Nominal case" in report and "### Robustness sweep" in report
    assert "### The paper's claims" in report
    assert '"drake": "1.51' in report
    assert "name: hoist_over" in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["scenarios"]["hoist_over"]["sweep"]) == set(MODELS)
    write_runs_csv(tmp_path / "runs.csv", study.records)
    assert len((tmp_path / "runs.csv").read_text().splitlines()) == 1 + 3 * RUNS


def test_claims_follow_the_numbers():
    """The verdicts are computed from the numbers: flip the numbers, flip the verdict."""
    def row(model, sat, dev, collision, error):
        return {"model": model, "saturation_total": sat, "force_deviation_rms": dev,
                "collision": collision, "max_error": error, "T": 1.5}

    good = [row("CM", 0.0, 0.1, False, 0.001), row("SM", 0.0, 0.2, False, 0.002),
            row("NFM", 1.5, 1.0, True, 0.03)]
    records = []
    for i, p in enumerate(variation_levels(10)):
        for m, osc, stop, hit in (("CM", 0.001, 3.0, p > 1.0), ("SM", 0.0012, 3.05, p > 0.5),
                                  ("NFM", 0.004, 3.1, True)):
            records.append({"model": m, "variation": p, "collision": hit, "stop_time": stop,
                            "residual_oscillation": osc, "max_tracking_error": 0.01})
    claims = evaluate_claims(good, sweep_summary(records))
    assert [c["verdict"] for c in claims] == [True] * 5
    bad = [row("CM", 2.0, 1.0, True, 0.05), row("SM", 0.0, 0.2, False, 0.002),
           row("NFM", 0.0, 0.1, False, 0.001)]
    for r in records:
        if r["model"] == "NFM":
            r["residual_oscillation"] = 0.001
            r["stop_time"] = 1.0  # a clear winner: 67 % below the runner-up
        if r["model"] == "CM":
            r["collision"] = True
    claims = evaluate_claims(bad, sweep_summary(records))
    assert [c["verdict"] for c in claims] == [False] * 5


def test_nominal_rows_come_from_the_simulations(reduced_study):
    study, _ = reduced_study
    rows = {r["model"]: r for r in nominal_rows(study)}
    for m in MODELS:
        metrics = study.nominal[m].metrics
        assert rows[m]["max_error"] == metrics["tracking"]["max"]
        assert rows[m]["T"] == study.plans[m].duration


def test_report_verdicts_are_the_claims_of_the_records(reduced_study, tmp_path):
    """Each claim line of the report carries the verdict of ``evaluate_claims`` computed here
    from the study's own simulations and sweep records (not a count of a word that
    "not reproduced" also contains)."""
    from drake_crane.files import versions
    from drake_crane.study.report import write_study_report

    study, _ = reduced_study
    expected = evaluate_claims(nominal_rows(study), sweep_summary(study.records))
    assert len(expected) == 5  # nominal rows for three models and a sweep: every claim evaluated
    report = write_study_report(tmp_path, [study], total_wall_time=1.0, versions=versions()).read_text()
    section = report.split("### The paper's claims", 1)[1].split("###", 1)[0]
    lines = [line for line in section.splitlines() if re.match(r"\d+\. ", line)]
    assert len(lines) == len(expected)
    words = {True: "**reproduced**", False: "**not reproduced**", None: "n/a"}  # n/a: e.g. no model stops
    for i, (line, claim) in enumerate(zip(lines, expected), 1):
        assert line.startswith(f"{i}. {claim['claim']} {words[claim['verdict']]}. "), line
        assert claim["numbers"] in line


def test_tuned_gains_beat_the_default_gains(reduced_study):
    """Tuning improves on the default gains: a fresh simulation with the defaults gives a
    larger objective (summed IAE + feedback effort) on the NFM plan than the tuned gains (the
    start is in the history, so ``objective <= initial_objective`` alone could never fail)."""
    from drake_crane.simulation.default_gains import default_gains
    from drake_crane.study.tuning import objective_parts

    study, _ = reduced_study
    rule = default_gains(study.scenario)  # the tuning's start
    default = objective_parts(study.scenario, study.plans["NFM"], rule)
    assert study.tuning.initial_objective == pytest.approx(default.total, rel=1e-9)
    assert study.tuning.initial_iae == pytest.approx(default.summed_iae, rel=1e-9)
    assert study.gains.to_dict() != rule.to_dict()
    assert study.tuning.objective < 0.99 * default.total, (study.tuning.objective, default.total)


def test_sweep_levels_and_seeds_are_the_documented_ones(reduced_study):
    """Run i of the sweep: friction variation = the i-th of ``runs`` levels spread evenly over
    2 %..150 % and seed = study seed + i (7 here), the same for every model."""
    study, _ = reduced_study
    levels = np.linspace(0.02, 1.5, RUNS)
    np.testing.assert_allclose(variation_levels(RUNS), levels, rtol=0, atol=1e-12)
    for r in study.records:
        assert r["variation"] == pytest.approx(levels[r["run"]], abs=1e-12), r
        assert r["seed"] == 7 + r["run"], r


@pytest.mark.slow
def test_cli_study_end_to_end(tmp_path):
    """``drake-crane study`` from the scenario name: planning included."""
    from drake_crane.cli import main

    assert main(["study", "hoist_over", "--runs", "3", "--jobs", "2", "-o", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "runs.json").read_text())
    assert len(rows) == 9 and {r["model"] for r in rows} == set(MODELS)
    report = (tmp_path / "report.md").read_text()
    assert "hoist_over/fig_sweep.png" in report and (tmp_path / "hoist_over" / "fig_sweep.png").exists()


@pytest.mark.slow
def test_cli_main_job(tmp_path, capsys):
    """``drake-crane run``: three plans, simulations, report and the HTML replay."""
    from drake_crane.cli import main

    assert main(["run", "hoist_over", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "report.md") in out
    for name in ("report.md", "replay.html", "gains.json", "fig_forces.png", "plan_NFM.npz", "sim_CM.npz"):
        assert (tmp_path / name).exists(), name
    assert (tmp_path / "replay.html").stat().st_size > 1_000_000


def test_trajectory_figure_marks_the_metrics_collisions():
    """The collision markers of the trajectory figure are the samples the metrics count."""
    from crane_test_data import make_plan

    from drake_crane.study.figures import colliding_samples
    from drake_crane.simulation import simulate_plan

    scenario = load_scenario("hoist_over")
    sim = simulate_plan(scenario, make_plan(scenario, duration=2.0), settle=0.2)  # straight through the wall
    hit = colliding_samples(scenario, sim.states, sim.payload)
    assert hit.sum() == sim.metrics["collisions"]["rope"]["samples"] > 0


def test_report_splits_collisions_at_the_planned_friction_band(reduced_study, tmp_path):
    """With plans made for a band P > 0 the report records P and splits each model's
    collisions into runs with variation <= P and > P (counted here from the records)."""
    import dataclasses

    from drake_crane.files import versions
    from drake_crane.study.report import write_study_report
    from drake_crane.study import Variant

    study, _ = reduced_study
    p = 0.9
    variant = Variant("hoist_over", "friction_uncertainty_0.9", {"friction_uncertainty": p}, study.scenario, p)
    report = write_study_report(tmp_path, [dataclasses.replace(study, variant=variant)], total_wall_time=1.0,
                                versions=versions()).read_text()
    assert "friction uncertainty P = 0.9" in report and "Collision rate split at" in report
    for m in MODELS:
        rows = [r for r in study.records if r["model"] == m]
        low = [r["collision"] for r in rows if r["variation"] <= p]
        high = [r["collision"] for r in rows if r["variation"] > p]
        assert f"| {m} | {sum(low)} of {len(low)} (" in report and f"| {sum(high)} of {len(high)} (" in report
    plain = write_study_report(tmp_path, [study], total_wall_time=1.0, versions=versions()).read_text()
    assert "Collision rate split" not in plain and "friction uncertainty P = 0)" in plain
