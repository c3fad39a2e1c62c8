"""``drake-crane simulate``: writes the FORMAT.md file, prints metrics, refuses bad input."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from drake_crane.cli import main
from drake_crane.files import load_simulation, save_plan
from drake_crane.scenario import load_scenario
import meshcat_html as mh
from crane_test_data import make_plan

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
    metrics = tmp_path / "metrics.json"
    code = main(["simulate", "hoist_over", str(plan_file), "-o", str(out), "--friction-variation", "0.3",
                 "--seed", "4", "--gains", str(gains), "--json", str(metrics)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "tracking error" in printed and "residual swing" in printed
    sim = load_simulation(out)
    assert json.loads(str(sim.extras["gains"]))["x"]["kp"] == 150.0
    assert float(sim.extras["friction_variation"]) == 0.3 and int(sim.extras["seed"]) == 4
    assert json.loads(metrics.read_text()) == sim.metrics  # the full metrics: the file and --json
    assert "{" not in printed and len(printed) < 2000  # not on stdout
    assert printed.splitlines()[-1].startswith("verdict: ")


@pytest.fixture(scope="module")
def colliding_plan_file(tmp_path_factory):
    """A rest-to-rest plan straight through hoist_over's wall (no lift)."""
    path = tmp_path_factory.mktemp("plans") / "through_the_wall.npz"
    save_plan(path, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.0))
    return path


def test_check_exits_3_on_a_colliding_run_and_0_on_a_clean_one(colliding_plan_file, planned, tmp_path,
                                                               capsys):
    """One verdict line each, last; --check turns a failed verdict into exit 3, without
    --check the run exits 0 whatever its verdict. The clean run: the planner's CM plan."""
    clean = tmp_path / "plan.npz"
    save_plan(clean, planned("hoist_over", "CM"))
    assert main(["simulate", "hoist_over", str(colliding_plan_file), "-o", str(tmp_path / "a.npz"),
                 "--check"]) == 3
    bad = capsys.readouterr().out.splitlines()
    assert main(["simulate", "hoist_over", str(clean), "-o", str(tmp_path / "b.npz"), "--check"]) == 0
    good = capsys.readouterr().out.splitlines()
    assert main(["simulate", "hoist_over", str(colliding_plan_file), "-o", str(tmp_path / "c.npz")]) == 0
    assert [line for line in bad if line.startswith("verdict: ")] == [bad[-1]]
    assert bad[-1].startswith("verdict: FAIL: COLLIDES: payload in wall from ") and "mm" in bad[-1]
    assert good[-1].startswith("verdict: PASS: collision-free; at rest at the end; max tracking error ")
    assert "goal error" in good[-1]


def test_simulate_refuses_an_output_that_is_not_npz(plan_file, tmp_path, capsys):
    """``-o out.csv`` used to write a zip archive named .csv."""
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / "out.csv")]) == 2
    assert "--output" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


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
    (["--rest-hold", "-0.001"], "--rest-hold"),
    (["--rest-hold", "nan"], "--rest-hold"),
])
def test_user_errors_exit_2(plan_file, tmp_path, capsys, extra, message):
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / "s.npz"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_missing_plan_and_scenario(tmp_path, capsys):
    assert main(["simulate", "hoist_over", str(tmp_path / "none.npz"), "-o", str(tmp_path / "s.npz")]) == 2
    assert main(["simulate", "no_such_scenario", str(tmp_path / "none.npz"), "-o", str(tmp_path / "s.npz")]) == 2


def test_simulate_live_in_meshcat_paces_records_and_does_not_change_the_run(plan_file, tmp_path, capsys,
                                                                            monkeypatch):
    """--meshcat: URL printed, the crane drawn live from the plant state into a recording
    (a replay afterwards), the run paced to --realtime-rate, the same file as without it."""
    from drake_crane import visualization as viz

    started = []
    real_start = viz.start_meshcat

    def start(port=None):  # the real Meshcat, kept for the assertions
        started.append(real_start(port))
        return started[-1]

    def leave():
        raise KeyboardInterrupt  # what the user does after watching the replay

    from drake_crane.commands import simulate as sim_command

    rates = []
    real_simulate = sim_command.simulate_plan

    def simulate_recording_the_rate(scenario, plan, gains, options, **kwargs):  # the real simulation, its rate noted
        rates.append(options.realtime_rate)
        return real_simulate(scenario, plan, gains, options, **kwargs)

    monkeypatch.setattr(sim_command, "simulate_plan", simulate_recording_the_rate)
    monkeypatch.setattr(viz, "start_meshcat", start)
    monkeypatch.setattr(viz, "wait_for_browser", lambda meshcat, timeout=None: True)  # no browser here
    monkeypatch.setattr(viz.serve, "_wait_forever", leave)
    plain, live = tmp_path / "plain.npz", tmp_path / "live.npz"
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(plain)]) == 0
    capsys.readouterr()
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(live), "--meshcat",
                 "--realtime-rate", "10"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("http://localhost:") == 2 and "replay" in printed
    a, b = load_simulation(plain), load_simulation(live)
    # The live run is paced at the rate asked for, the plain one not at all (that pacing paces
    # is test_realtime_rate_paces_the_run: the live run's drawing alone keeps it near real time).
    assert rates == [0.0, 10.0]
    # Watching does not change the run beyond the integration accuracy (the visualizer's
    # publish events only add integrator stops; measured 4.7e-7 m).
    assert (a.t == b.t).all() and abs(a.payload - b.payload).max() < 1e-5
    meshcat = started[0]
    assert meshcat.HasPath("/live/crane/payload") and meshcat.HasPath("/workspace/floor")
    # The recording became a replay: an animation of the live crane over the whole run.
    msgs = mh.messages(meshcat.StaticHtml())
    assert mh.animation_duration(msgs) == pytest.approx(a.t[-1], abs=1.0 / 30.0)
    times, _ = mh.track(msgs, "/live/crane/payload", ".position")
    assert len(times) > 100


def test_realtime_rate_paces_the_run():
    """``realtime_rate`` R: the run takes at least (simulated time) / R of wall time and its
    real-time factor is held at R, while the same run unpaced, side by side, goes faster;
    pacing does not change the trajectory."""
    import time

    from drake_crane.simulation import simulate_plan

    plan = make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3)
    rate = 2.0
    began = time.perf_counter()
    paced = simulate_plan(SCENARIO, plan, realtime_rate=rate)
    wall = time.perf_counter() - began
    fast = simulate_plan(SCENARIO, plan)  # second: a first run may pay for compiling the plant's kernels
    assert wall >= paced.t[-1] / rate  # a lower bound: load only adds to it
    assert paced.metrics["solver"]["real_time_factor"] <= 1.02 * rate
    assert fast.metrics["solver"]["real_time_factor"] > 1.5 * paced.metrics["solver"]["real_time_factor"]
    assert (fast.t == paced.t).all() and abs(fast.payload - paced.payload).max() < 1e-9


@pytest.mark.parametrize("rate", ["0", "-1", "nan"])
def test_live_view_needs_a_positive_rate(plan_file, tmp_path, capsys, rate):
    code = main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / "s.npz"), "--meshcat",
                 "--realtime-rate", rate])
    assert code == 2 and "--realtime-rate" in capsys.readouterr().err
    assert not (tmp_path / "s.npz").exists()


def test_simulate_prints_the_gains_it_used_and_their_source(plan_file, tmp_path, capsys):
    """Without --gains: the crane's rule gains (not PIGains()'s fixed start values), named as
    such in the output and the file; with a partial file: its entries, the rest from the rule."""
    from drake_crane.simulation.controller import PIGains
    from drake_crane.simulation.default_gains import default_gains, describe
    rule = default_gains(SCENARIO)
    assert rule.to_dict() != PIGains().to_dict()
    out = tmp_path / "sim.npz"
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"PI gains        {describe(rule)}" in printed
    assert "from: default for this crane carrying 0.5 kg, the scenario's payload (pole placement" in printed
    sim = load_simulation(out)
    assert json.loads(str(sim.extras["gains"])) == rule.to_dict()
    assert str(sim.extras["gains_source"]).startswith("default for this crane")
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"y": {"kp": 300, "ki": 20}}))
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(out), "--gains", str(gains)]) == 0
    printed = capsys.readouterr().out
    used = json.loads(str(load_simulation(out).extras["gains"]))
    assert used["y"]["kp"] == 300.0 and used["y"]["ki"] == 20.0 and used["x"] == rule.to_dict()["x"]
    assert f"from: file {gains}" in printed and "y kp 300 N/m, ki 20 N/(m s)" in printed
