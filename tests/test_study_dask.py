"""The study at scale: ``--vary`` axes, the Dask engine, resume, the claims map.

Real parts throughout: real plans (IPOPT) of a small open-floor scenario, a real Dask
``LocalCluster`` of 2 worker processes, a real ``dask scheduler`` + ``dask worker`` on
127.0.0.1 for ``--scheduler``, real closed-loop runs. Each study is kept small (one
variant, a few sweep runs, a short tuning) so the default run stays fast.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drake_crane.files import load_simulation
from drake_crane.scenario import load_scenario, scenario_from_text
from drake_crane.simulation.default_gains import default_gains
from drake_crane.study import make_variants, parse_vary, variation_levels
from drake_crane.study.tuning import BOX_FACTOR, TuningResult, describe_gains, search_box

from test_reliability_cli import OPEN_FLOOR, files_in, run_cli

BIN = Path(sys.executable).parent
SMALL = OPEN_FLOOR.replace("name: three_obstacles", "name: open_floor")
CLAIM_COLUMNS = ["scenario", "variant", "axis", "value", "claim", "verdict", "numbers"]
RUN_FIELDS = ("scenario", "variant", "model", "run", "variation", "seed", "collision", "stop_time",
              "residual_oscillation", "max_tracking_error", "plan")


def _claims(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == CLAIM_COLUMNS
        return list(reader)


def _runs(path: Path) -> list[dict]:
    text = path.read_text()
    assert text.endswith("\n"), "a torn last line"
    return [json.loads(line) for line in text.splitlines()]


def _check_runs(out: Path, rows: list[dict], runs: int, variant: str) -> None:
    """Every (model, run) exactly once, self-describing, at the documented level and seed."""
    keys = [(r["scenario"], r["variant"], r["model"], r["run"]) for r in rows]
    assert len(keys) == len(set(keys)), "a run was repeated"
    assert set(keys) == {("open_floor", variant, m, i) for m in ("CM", "SM", "NFM") for i in range(runs)}
    levels = variation_levels(runs)
    for r in rows:
        assert all(k in r for k in RUN_FIELDS), r
        assert r["variation"] == pytest.approx(levels[r["run"]]) and r["seed"] == r["run"]
        assert (out / r["plan"]).exists() and r["plan"].endswith(f"plan_{r['model']}.npz")
        assert math.isfinite(r["max_tracking_error"])


def _check_claims_against_evidence(out: Path, folder: str, variant: str, axis: str, value: str,
                                   rows: list[dict]) -> None:
    """claims.csv: five rows for the variant; claims 2 and 4 re-derived from the files."""
    claims = {int(c["claim"]): c for c in _claims(out / "claims.csv")
              if (c["scenario"], c["variant"]) == ("open_floor", variant)}
    assert sorted(claims) == [1, 2, 3, 4, 5]
    assert all(c["verdict"] in ("reproduced", "not reproduced", "n/a") and c["numbers"] for c in claims.values())
    assert {(c["axis"], c["value"]) for c in claims.values()} == {(axis, value)}
    hit = {m: load_simulation(out / folder / f"sim_{m}.npz").metrics["collisions"]["any"] for m in ("CM", "SM", "NFM")}
    expect2 = hit["NFM"] and not hit["CM"] and not hit["SM"]
    assert claims[2]["verdict"] == ("reproduced" if expect2 else "not reproduced")
    rate = {m: np.mean([r["collision"] for r in rows if r["model"] == m]) for m in ("CM", "SM")}
    cm_low = sum(r["collision"] for r in rows if r["model"] == "CM" and r["variation"] <= 1.0)
    expect4 = cm_low == 0 and rate["SM"] > rate["CM"]
    assert claims[4]["verdict"] == ("reproduced" if expect4 else "not reproduced")
    assert (out / "fig_claims_map.png").stat().st_size > 5000
    report = (out / "report.md").read_text()
    assert "## The claims map" in report and "Why:" in report


# ----------------------------------------------------------------------------- axes (no planning)
def test_force_scale_widens_every_range_about_its_holding_force():
    base = load_scenario("hoist_over")
    (v,) = make_variants(base, "hoist_over", parse_vary(["force_scale=1.5"]), 0.0)
    h = -base.crane.mass_payload * base.crane.gravity
    lo, hi = base.limits.force_hoist
    assert v.scenario.limits.force_x == pytest.approx([1.5 * f for f in base.limits.force_x])
    assert v.scenario.limits.force_y == pytest.approx([1.5 * f for f in base.limits.force_y])
    assert v.scenario.limits.force_hoist == pytest.approx([h - 1.5 * (h - lo), h + 1.5 * (hi - h)])
    assert v.name == "force_scale_1.5" and v.folder == "hoist_over/force_scale_1.5"
    # the variant's text is a scenario file that loads to the same crane
    assert scenario_from_text(v.scenario.source_text).limits == v.scenario.limits


def test_cartesian_product_and_stable_names():
    base = load_scenario("hoist_over")
    axes = parse_vary(["safety_margin=0.01,0.02", "mass_payload=0.5,0.6", "friction_uncertainty=0.5"])
    variants = make_variants(base, "hoist_over", axes, 0.0)
    assert [v.name for v in variants] == [
        "safety_margin_0.01__mass_payload_0.5__friction_uncertainty_0.5",
        "safety_margin_0.01__mass_payload_0.6__friction_uncertainty_0.5",
        "safety_margin_0.02__mass_payload_0.5__friction_uncertainty_0.5",
        "safety_margin_0.02__mass_payload_0.6__friction_uncertainty_0.5"]
    assert [v.scenario.planner.safety_margin for v in variants] == [0.01, 0.01, 0.02, 0.02]
    assert [v.scenario.crane.mass_payload for v in variants] == [0.5, 0.6, 0.5, 0.6]
    assert all(v.friction_uncertainty == 0.5 for v in variants)
    assert make_variants(base, "x", parse_vary(["force_scale=1.0"]), 0)[0].name == "force_scale_1"  # 1 == 1.0


@pytest.mark.parametrize("vary, problem", [
    (["gravity=1,2"], "unknown axis 'gravity'"),
    (["force_scale"], "expected AXIS=V1,V2"),
    (["force_scale=1,abc"], "'abc' is not a number"),
    (["force_scale=0"], "values must be > 0"),
    (["friction_uncertainty=1.5"], "< 1.5"),
    (["force_scale=1,1.0"], "value 1 is given twice"),
    (["force_scale=1", "force_scale=2"], "given twice"),
    (["mass_payload=0.9"], "variant mass_payload_0.9 of scenario hoist_over"),  # F_l cannot hold it
])
def test_bad_vary_exits_2_and_writes_nothing(tmp_path, capsys, vary, problem):
    argv = ["study", "hoist_over", "-o", tmp_path / "out", "--runs", "1"]
    for item in vary:
        argv += ["--vary", item]
    rc, _, err = run_cli(argv, capsys)
    assert rc == 2 and "--vary" in err and problem in err, err
    assert files_in(tmp_path) == set()


@pytest.mark.parametrize("command", ["study", "run"])
@pytest.mark.parametrize("value", ["-0.1", "1.5", "nan"])
def test_bad_friction_uncertainty_exits_2_and_writes_nothing(tmp_path, capsys, command, value):
    rc, _, err = run_cli([command, "hoist_over", "-o", tmp_path / "out", "--friction-uncertainty", value], capsys)
    assert rc == 2 and "--friction-uncertainty" in err and "[0, 1.5)" in err, err
    assert files_in(tmp_path) == set()


def test_tuning_reports_gains_at_a_bound_with_4_digits():
    from drake_crane.simulation.controller import AxisGains, PIGains

    box = search_box(load_scenario("hoist_over"))
    top = box["hoist"]["kp"][1]  # BOX_FACTOR x the rule's hoist kp
    assert top == pytest.approx(BOX_FACTOR * default_gains(load_scenario("hoist_over")).hoist.kp, rel=1e-12)
    gains = PIGains(x=AxisGains(kp=1234.5678, ki=56.789), hoist=AxisGains(kp=top * (1 + 1e-12), ki=500.0))
    result = TuningResult(gains=gains, iae=0.1, initial_iae=0.2, evaluations=121, wall_time=1.0, history=[],
                          bounds=box)
    assert describe_gains(gains).startswith(f"x kp 1235 ki 56.79, y kp 100 ki 100, hoist kp {top:.4g} ki 500")
    assert result.at_bounds == [f"hoist kp at its upper bound {top:.4g}"]
    assert f"ended at a search bound: hoist kp at its upper bound {top:.4g}" in result.describe()
    inside = TuningResult(gains=default_gains(load_scenario("hoist_over")), iae=0.1, initial_iae=0.2,
                          evaluations=5, wall_time=1.0, history=[], bounds=box)
    assert inside.at_bounds == [] and "bound" not in inside.describe()
    assert TuningResult.from_dict(result.to_dict()).at_bounds == result.at_bounds


# ----------------------------------------------------------------------------- real studies
def _study_command(scenario: Path, out: Path, runs: int, *extra: str) -> list[str]:
    return [str(BIN / "drake-crane"), "study", str(scenario), "-o", str(out), "--runs", str(runs),
            "--tuning-evaluations", "3", *extra]


@pytest.fixture(scope="module")
def resumed_study(tmp_path_factory):
    """A LocalCluster study of 2 workers, Ctrl-C'd after a few sweep runs, then run again."""
    folder = tmp_path_factory.mktemp("dask_study")
    scenario = folder / "open_floor.yaml"
    scenario.write_text(SMALL)
    out = folder / "study"
    runs = 10
    command = _study_command(scenario, out, runs, "--jobs", "2", "--vary", "force_scale=1.5")
    log = out / "runs.jsonl"
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        began = time.monotonic()
        # interrupt once all three plans are on disk and a few sweep runs are logged: sweep runs of
        # one model may finish while another model's plan is still being made
        while not (log.exists() and log.read_text().count("\n") >= 3
                   and len(list((out / "open_floor" / "force_scale_1.5").glob("plan_*.npz"))) == 3):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - began < 600, "no sweep runs in time"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
        _, first_err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    first_rc = proc.returncode
    first_rows = _runs(log)
    folder_v = out / "open_floor" / "force_scale_1.5"
    plan_times = {p.name: p.stat().st_mtime_ns for p in folder_v.glob("plan_*.npz")}
    second = subprocess.run(command, capture_output=True, text=True, timeout=900)
    return {"out": out, "runs": runs, "first_rc": first_rc, "first_err": first_err, "first_rows": first_rows,
            "plan_times": plan_times, "second": second, "folder": folder_v}


def test_interrupted_study_keeps_finished_runs(resumed_study):
    s = resumed_study
    assert s["first_rc"] == 130, s["first_err"][-3000:]
    assert s["first_err"].strip().splitlines()[-1] == "drake-crane study: interrupted; finished results are kept"
    assert "Traceback" not in s["first_err"]
    assert 3 <= len(s["first_rows"]) < 3 * s["runs"]


def test_resumed_study_finishes_without_repeating_runs(resumed_study):
    s = resumed_study
    assert s["second"].returncode == 0, s["second"].stderr[-3000:]
    rows = _runs(s["out"] / "runs.jsonl")
    assert rows[:len(s["first_rows"])] == s["first_rows"]  # the finished runs kept, not redone
    _check_runs(s["out"], rows, s["runs"], "force_scale_1.5")
    # the plans were reused, not made again
    assert len(s["plan_times"]) == 3
    assert {p.name: p.stat().st_mtime_ns for p in s["folder"].glob("plan_*.npz")} == s["plan_times"]
    assert "T = " not in s["second"].stderr


def test_local_cluster_study_outputs(resumed_study):
    s = resumed_study
    out = s["out"]
    rows = _runs(out / "runs.jsonl")
    _check_claims_against_evidence(out, "open_floor/force_scale_1.5", "force_scale_1.5", "force_scale", "1.5", rows)
    assert "Dask LocalCluster of 2 workers" in (out / "report.md").read_text()
    variant = load_scenario(s["folder"] / "scenario.yaml")
    assert variant.limits.force_x == pytest.approx([-12.0, 12.0])  # 1.5 x [-8, 8]
    assert len(json.loads((out / "runs.json").read_text())) == 3 * s["runs"]


def test_other_settings_in_the_same_folder_are_refused(resumed_study, capsys):
    out = resumed_study["out"]
    before = sorted(p.name for p in out.iterdir())
    rc, _, err = run_cli(["study", str(out / "open_floor" / "force_scale_1.5" / "scenario.yaml"), "-o", out,
                          "--runs", "4", "--tuning-evaluations", "3"], capsys)
    assert rc == 2 and "other settings: runs 10 (now 4)" in err, err
    assert sorted(p.name for p in out.iterdir()) == before


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_study_on_an_existing_dask_cluster(tmp_path):
    """``--scheduler``: a real ``dask scheduler`` and ``dask worker`` on 127.0.0.1 do the work.
    The second variant plans for a friction band P = 1.2 the crane's forces cannot carry: it
    fails at the planner's pre-check, its claims are n/a, and the other variant still finishes."""
    import distributed

    scenario = tmp_path / "open_floor.yaml"
    scenario.write_text(SMALL)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []
    try:
        procs.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], stdout=open(logs / "scheduler.log", "w"),
                                      stderr=subprocess.STDOUT))
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1",
                                       "--no-dashboard", "--memory-limit", "0", "--host", "127.0.0.1"],
                                      stdout=open(logs / "worker.log", "w"), stderr=subprocess.STDOUT))
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        out = tmp_path / "study"
        result = subprocess.run(_study_command(scenario, out, 2, "--scheduler", address,
                                               "--vary", "friction_uncertainty=0,1.2"),
                                capture_output=True, text=True, timeout=900)
        assert result.returncode == 0, result.stderr[-3000:]
        with distributed.Client(address, timeout="60s") as client:  # the scheduler ran them
            done = client.run_on_scheduler(
                lambda dask_scheduler: {p: dict(tp.state_counts) for p, tp in dask_scheduler.task_prefixes.items()})
    finally:
        for proc in reversed(procs):
            _stop(proc)
    # state_counts: how many tasks of each kind reached each state; "memory" = finished there
    assert done["plan_task"]["memory"] == 3 and done["sweep_task"]["memory"] == 6, done
    rows = _runs(out / "runs.jsonl")
    _check_runs(out, rows, 2, "friction_uncertainty_0")
    assert all(r["friction_uncertainty"] == 0.0 for r in rows)
    _check_claims_against_evidence(out, "open_floor/friction_uncertainty_0", "friction_uncertainty_0",
                                   "friction_uncertainty", "0", rows)
    failed = [c for c in _claims(out / "claims.csv") if c["variant"] == "friction_uncertainty_1.2"]
    assert [c["verdict"] for c in failed] == ["n/a"] * 5 and all("no plans" in c["numbers"] for c in failed)
    report = (out / "report.md").read_text()
    assert f"Dask scheduler {address}" in report
    assert "Variants without results" in report and "`open_floor/friction_uncertainty_1.2`" in report
    assert not list((out / "open_floor" / "friction_uncertainty_1.2").glob("*.npz"))
