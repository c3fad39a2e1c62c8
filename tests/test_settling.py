"""Settling in crane terms (simulation/settling.py, the verdict, ``simulate --settle-tol``):
the time from which the payload stays within the tolerance of the goal and its swing within
the same band; ``--check`` passes a collision-free run that settles and fails one that does
not, the paper's stop time and the rest diagnosis beside it.

Independent evidence: an analytic decay (the band entered at t = ln(A / tol) / k), the
samples of real closed-loop runs checked against the band one by one, and runs whose
tolerance is below what they reach.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.files import load_simulation, save_plan
from drake_crane.scenario import load_scenario
from drake_crane.simulation.settling import DEFAULT_SETTLE_TOL, settle_time, settling
from drake_crane.simulation.verdict import passes, verdict_line

SCENARIO = load_scenario("hoist_over")


def test_an_exponential_decay_enters_the_band_at_its_analytic_time():
    t = np.linspace(0.0, 5.0, 5001)  # 1 ms samples
    distance = 0.01 * np.exp(-t)  # 10 mm decaying at 1/s
    entered = math.log(0.01 / 0.002)  # 1.609 s
    assert settle_time(t, distance, 0.002) == pytest.approx(entered, abs=1e-3)
    assert settle_time(t, distance, 0.002) >= entered
    assert settle_time(t, distance, 1e-6) is None  # still 67 um off at the end
    assert settle_time(t, np.zeros_like(t), 0.002) == 0.0


def test_leaving_the_band_again_moves_the_settling_time_after_the_last_exit():
    t = np.arange(0.0, 3.0, 0.01)
    distance = np.where(t < 1.0, 0.005, 0.001)
    distance[(t > 1.5) & (t < 1.8)] = 0.003  # out again for 0.3 s
    assert settle_time(t, distance, 0.002) == pytest.approx(1.8, abs=1e-9)


def test_position_and_swing_both_count():
    t = np.linspace(0.0, 2.0, 201)
    goal = np.array([0.45, 0.30, -0.60])
    states = np.zeros((len(t), 10))
    states[:, 0], states[:, 2], states[:, 4] = goal[0], goal[1], 0.60  # trolley over the goal
    payload = np.tile(goal, (len(t), 1))
    payload[:, 0] += 0.004 * np.cos(2 * np.pi * t) * np.exp(-2 * t)  # a decaying 4 mm swing in x
    s = settling(t, states, payload, goal, plan_duration=1.0, tolerance=0.002)
    assert s["settled"] and s["time"] == max(s["position_time"], s["swing_time"])
    assert s["after_plan"] == pytest.approx(s["time"] - 1.0)
    late = np.flatnonzero(t >= s["time"])
    assert np.all(np.abs(payload[late, 0] - goal[0]) <= 0.002)
    assert np.abs(payload[late[0] - 1, 0] - goal[0]) > 0.002
    states[:, 0] += 0.003  # the trolley stays 3 mm off: the payload neither at the goal nor below it
    s = settling(t, states, payload, goal, plan_duration=1.0, tolerance=0.002)
    assert not s["settled"] and s["swing_time"] is None


@pytest.fixture(scope="module")
def clean_plan(tmp_path_factory, planned):
    path = tmp_path_factory.mktemp("settling") / "cm.npz"
    save_plan(path, planned("hoist_over", "CM"))
    return path


def test_check_passes_a_run_that_settles_and_fails_one_whose_band_it_never_reaches(clean_plan, tmp_path, capsys):
    out, metrics = tmp_path / "s.npz", tmp_path / "m.json"
    assert main(["simulate", "hoist_over", str(clean_plan), "-o", str(out), "--check", "--json", str(metrics)]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    m = json.loads(metrics.read_text())
    s = m["settling"]
    assert s["tolerance"] == DEFAULT_SETTLE_TOL and s["settled"] and passes(m)
    assert "settled within +-2 mm from" in line and line.startswith("verdict: PASS")
    assert m["stop_time"] and "rest" in m  # the paper's stop time and the diagnosis beside it
    # The samples themselves: in the band from the settling time on, out of it just before.
    sim = load_simulation(out)
    position = np.linalg.norm(sim.payload - np.asarray(SCENARIO.goal), axis=1)
    swing = np.linalg.norm(sim.payload - sim.states[:, [0, 2, 4]] * [1, 1, -1], axis=1)
    after = sim.t >= s["time"]
    assert np.all(position[after] <= DEFAULT_SETTLE_TOL) and np.all(swing[after] <= DEFAULT_SETTLE_TOL)
    k = np.flatnonzero(after)[0]
    assert k == 0 or max(position[k - 1], swing[k - 1]) > DEFAULT_SETTLE_TOL
    # A band tighter than what the run reaches by its end: not settled, --check exits 3.
    reached = max(position[-1], swing[-1])
    tight = f"{reached / 2:.3e}"
    assert main(["simulate", "hoist_over", str(clean_plan), "-o", str(tmp_path / "t.npz"), "--check",
                 "--settle-tol", tight]) == 3
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith("verdict: FAIL") and "not settled within" in line, line


@pytest.mark.parametrize("value", ["0", "-0.001", "nan"])
def test_a_bad_settle_tol_exits_2(clean_plan, tmp_path, capsys, value):
    assert main(["simulate", "hoist_over", str(clean_plan), "-o", str(tmp_path / "s.npz"),
                 "--settle-tol", value]) == 2
    assert "--settle-tol" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_creeping_run_inside_the_band_passes_and_one_at_rest_outside_fails():
    base = {"collisions": {"any": False, "boxes": {}}, "tracking": {"max": 0.002}, "final": {"goal_error": 5e-4}}
    creeping = {**base, "rest": {"state": "creeping"},
                "settling": {"tolerance": 0.002, "settled": True, "time": 17.2, "after_plan": 0.3,
                             "position_time": 17.2, "swing_time": 16.9, "final_goal_distance": 5e-4,
                             "final_swing": 1e-4, "window_end": 19.9}}
    assert passes(creeping) and "creeping at the end" in verdict_line(creeping)
    stuck = {**base, "rest": {"state": "at rest"},
             "settling": {**creeping["settling"], "settled": False, "time": None, "after_plan": None,
                          "position_time": None, "final_goal_distance": 0.012}}
    assert not passes(stuck)
    assert "not settled within +-2 mm by the end (19.90 s: 12.00 mm from the goal)" in verdict_line(stuck)
    old = {**base, "rest": {"state": "at rest"}}  # a file from before the settling metrics
    assert passes(old) and "settled" not in verdict_line(old)


@pytest.mark.slow
def test_the_hoist_over_range_plan_settles_at_a_light_load_and_check_says_so(tmp_path, capsys):
    """The range plan (0.35-0.65 kg) at 0.36 kg: the PI creeps its last half millimetre
    against stiction, which the paper's rest rule failed; it settles within the band, and
    --check passes it, saying so."""
    from drake_crane.planning import plan_trajectory

    result = plan_trajectory(SCENARIO, "CM", progress=None, payload_mass=[0.35, 0.65])
    assert result.success, result.summary()
    plan = save_plan(tmp_path / "range.npz", result.plan)
    metrics = tmp_path / "m.json"
    assert main(["simulate", "hoist_over", str(plan), "-o", str(tmp_path / "s.npz"), "--payload-mass", "0.36",
                 "--check", "--json", str(metrics)]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    m = json.loads(metrics.read_text())
    assert m["settling"]["settled"] and "settled within +-2 mm from" in line
    assert f"{m['rest']['state']} at the end" in line  # the paper's diagnosis beside it
    assert m["settling"]["final_goal_distance"] <= DEFAULT_SETTLE_TOL
