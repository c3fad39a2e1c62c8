"""``drake-crane simulate``: writes the FORMAT.md file, prints metrics, refuses bad input."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from drake_crane.cli import main
from drake_crane.io import load_simulation, save_plan
from drake_crane.scenario import load_scenario
from sim_plans import make_plan

SCENARIO = load_scenario("hoist_over")


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plans") / "plan.npz"
    save_plan(path, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3))
    return path


def test_simulate_writes_file_and_prints_metrics(plan_file, tmp_path, capsys):
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"x": {"kp": 150, "ki": 100}}))
    out = tmp_path / "sim.npz"
    code = main(["simulate", "hoist_over", str(plan_file), "-o", str(out), "--friction-variation", "0.3",
                 "--seed", "4", "--gains", str(gains)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "tracking error" in printed and "residual swing" in printed
    sim = load_simulation(out)
    assert json.loads(str(sim.extras["gains"]))["x"]["kp"] == 150.0
    assert float(sim.extras["friction_variation"]) == 0.3 and int(sim.extras["seed"]) == 4
    metrics_line = [line for line in printed.splitlines() if line.startswith("metrics JSON: ")][0]
    assert json.loads(metrics_line[len("metrics JSON: "):]) == sim.metrics


def test_failed_plan_needs_force(tmp_path, capsys):
    failed = tmp_path / "failed.npz"
    save_plan(failed, replace(make_plan(SCENARIO, duration=2.5, dt=0.05), success=False))
    assert main(["simulate", "hoist_over", str(failed), "-o", str(tmp_path / "s.npz")]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["simulate", "hoist_over", str(failed), "-o", str(tmp_path / "s.npz"), "--force"]) == 0


@pytest.mark.parametrize("extra, message", [
    (["--friction-variation", "1.7"], "--friction-variation"),
    (["--friction-variation", "nan"], "--friction-variation"),
    (["--gains", "/nonexistent/gains.json"], "no such gains file"),
])
def test_user_errors_exit_2(plan_file, tmp_path, capsys, extra, message):
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / "s.npz"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_missing_plan_and_scenario(tmp_path, capsys):
    assert main(["simulate", "hoist_over", str(tmp_path / "none.npz"), "-o", str(tmp_path / "s.npz")]) == 2
    assert main(["simulate", "no_such_scenario", str(tmp_path / "none.npz"), "-o", str(tmp_path / "s.npz")]) == 2
