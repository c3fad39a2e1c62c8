"""The closed loop: a CM plan on the nominal CM crane is tracked and ends at rest at the goal;
results do not change when the accuracy is tightened 10x; perturbed friction is seeded."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_crane.files import load_simulation, save_simulation
from drake_crane.scenario import load_scenario
from drake_crane.simulation import ACCURACY, PIGains, simulate_plan
from drake_crane.simulation.stick_slip import STUCK
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")


@pytest.fixture(scope="module")
def cm_plan():
    """5 s rest-to-rest over the wall: within every force limit (checked below)."""
    return make_plan(SCENARIO, duration=5.0, dt=0.01, model="CM", lift=0.3)


# The runs of this file use the fixed PIGains() values, not the crane's
# default gains: their slow integrators (ki 100-200) leave the axes stuck at the goal for the
# whole settling window, which the stop-time comparisons below need. The default gains
# (ki 1200-2000) break a stuck axis away within it and creep: tests/test_simulation_rest.py.
GAINS = PIGains()


@pytest.fixture(scope="module")
def cm_sim(cm_plan):
    return simulate_plan(SCENARIO, cm_plan, GAINS)


def test_plan_is_feasible(cm_plan):
    lower, upper = SCENARIO.limits.force_bounds()
    assert np.all(cm_plan.forces >= lower) and np.all(cm_plan.forces <= upper)


def test_cm_plan_on_cm_crane_tracks_and_stops_at_the_goal(cm_plan, cm_sim):
    m = cm_sim.metrics
    assert m["max_tracking_error"] < 3e-3  # [m]
    assert m["tracking"]["rms"] < 1e-3
    assert m["stopped"] and m["stop_time"]["crane"] <= cm_plan.duration + 0.5
    assert m["final"]["goal_error"] < 2e-3  # rest point below the trolley vs the goal
    assert m["residual_oscillation"] < 3e-3
    assert not m["collisions"]["any"]
    assert all(v == 0.0 for v in m["saturation_time"].values())
    # Consistency of the hybrid state along the run: a stuck axis has exactly zero velocity
    # and a slipping one never moves against its mode.
    modes = cm_sim.extras["modes"]
    velocities = cm_sim.states[:, [1, 3, 5]]
    assert np.all(velocities[modes == STUCK] == 0.0)
    assert np.all(modes * velocities >= 0.0)
    assert np.all(modes[-1] == STUCK)


def test_simulation_file_content(cm_sim, tmp_path):
    path = save_simulation(tmp_path / "sim.npz", cm_sim)
    sim = load_simulation(path)
    m = len(sim.t)
    assert sim.states.shape == (m, 10) and sim.forces.shape == (m, 3) and sim.payload.shape == (m, 3)
    np.testing.assert_allclose(np.diff(sim.t), 0.01, atol=1e-12)  # 100 Hz
    for key, shape in (("reference", (m, 3)), ("u_ff", (m, 3)), ("u_fb", (m, 3)), ("planned_payload", (m, 3))):
        assert sim.extras[key].shape == shape
    for key in ("scenario", "plan_model", "friction_variation", "seed", "versions", "gains"):
        assert key in sim.extras
    assert str(sim.extras["plan_model"]) == "CM"
    assert "drake" in json.loads(str(sim.extras["versions"]))
    # Applied force = saturated (u_ff + u_fb).
    lower, upper = SCENARIO.limits.force_bounds()
    np.testing.assert_allclose(sim.forces, np.clip(sim.extras["u_ff"] + sim.extras["u_fb"], lower, upper),
                               atol=1e-12)
    assert sim.metrics["max_tracking_error"] == pytest.approx(
        np.linalg.norm(sim.payload - sim.extras["planned_payload"], axis=1).max())


def test_accuracy_tightened_10x_does_not_change_results(cm_plan, cm_sim):
    tight = simulate_plan(SCENARIO, cm_plan, GAINS, accuracy=ACCURACY / 10, witness_isolation=1e-6)
    a, b = cm_sim.metrics, tight.metrics
    # Measured with the switch forecast (without it: 2e-12, 1.1e-7, 5e-6 s, 1.2e-7 m).
    assert abs(a["max_tracking_error"] - b["max_tracking_error"]) < 1e-6  # measured 3e-12
    assert abs(a["residual_oscillation"] - b["residual_oscillation"]) < 1e-6  # measured 5e-9
    assert abs(a["stop_time"]["crane"] - b["stop_time"]["crane"]) < 1e-4  # measured 7e-8 s
    assert abs(a["final"]["goal_error"] - b["final"]["goal_error"]) < 1e-6
    for k in a["iae"]:
        assert abs(a["iae"][k] - b["iae"][k]) < 1e-7
    np.testing.assert_allclose(cm_sim.payload, tight.payload, atol=1e-6)  # measured 3.8e-8 m


def test_switch_forecast_only_moves_the_integrator_stops(cm_plan, cm_sim):
    """The runner's forecast stops (just short of predicted mode switches, so that Drake
    isolates them from a short bracket) change where the integrator stops, nothing else:
    the same switches at the same times (to the isolation window), the same payload path to
    integration accuracy, far fewer steps."""
    plain = simulate_plan(SCENARIO, cm_plan, GAINS, switch_forecast=False)
    fast, slow = cm_sim.metrics["solver"], plain.metrics["solver"]
    assert fast["switch_forecast"] and fast["forecast_stops"] > 0 and slow["forecast_stops"] == 0
    assert fast["steps"] < 0.9 * slow["steps"]  # measured 870 vs 1017
    a, b = cm_sim.extras["switch_events"], plain.extras["switch_events"]
    np.testing.assert_array_equal(a[:, 1:], b[:, 1:])
    np.testing.assert_allclose(a[:, 0], b[:, 0], rtol=0, atol=2e-5)  # measured 5e-6 s
    np.testing.assert_allclose(cm_sim.payload, plain.payload, rtol=0, atol=1e-6)  # measured 1.2e-7 m
    assert abs(cm_sim.metrics["max_tracking_error"] - plain.metrics["max_tracking_error"]) < 1e-6


def test_friction_variation_is_seeded_and_matters(cm_plan, cm_sim):
    a = simulate_plan(SCENARIO, cm_plan, GAINS, friction_variation=0.5, seed=11)
    b = simulate_plan(SCENARIO, cm_plan, GAINS, friction_variation=0.5, seed=11)
    np.testing.assert_array_equal(a.states, b.states)
    assert float(a.extras["friction_variation"]) == 0.5 and int(a.extras["seed"]) == 11
    assert np.abs(a.states - cm_sim.states).max() > 1e-5


def test_feedforward_jump_on_a_publish_time_does_not_abort(tmp_path):
    """Regression: a 10 ms-knot plan makes u_ff jump on publish times; a break-away caused by
    such a jump once sent Drake's witness isolation into an endless bisection and a C++ abort
    (run in a subprocess so a regression fails this test instead of killing pytest)."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from drake_crane.scenario import load_scenario\n"
        "from drake_crane.simulation import simulate_plan\n"
        "from crane_test_data import make_plan\n"
        "s = load_scenario('three_obstacles')\n"
        "sim = simulate_plan(s, make_plan(s, duration=3.0, model='NFM'), friction_variation=0.5, seed=1)\n"
        "print(sim.metrics['solver']['mode_switches'])\n" % str(Path(__file__).parent))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert int(result.stdout.split()[-1]) > 3


def test_sample_schedule_has_every_knot():
    from drake_crane.simulation.runner import sample_schedule
    knots = [0.0, 0.01, 0.02, 0.05, 0.06]
    schedule = sample_schedule(knots, 0.1, 0.01)
    times = [t for t, _, _ in schedule]
    assert all(k in times for k in knots[1:])
    assert [k for _, k, _ in schedule if k is not None] == [1, 2, 3, 4]
    assert np.all(np.diff(times) > 0) and max(np.diff([0.0] + times)) <= 0.0125 + 1e-12
    assert times[-1] == pytest.approx(0.1) and all(p for _, _, p in schedule)
    # Dense knots (1 ms): every knot is a stop, every 5th is recorded, the end always.
    dense = list(np.linspace(0.0, 0.1, 101))
    schedule = sample_schedule(dense, 0.1, 0.01)
    recorded = [t for t, _, p in schedule if p]
    assert len(schedule) == 100 and len(recorded) == 20 and recorded[-1] == pytest.approx(0.1)
    # Knots a little closer than the period (planner plans: T / N): all recorded.
    near = list(np.arange(0, 27) * 0.00987)
    assert all(p for _, _, p in sample_schedule(near, near[-1], 0.01))


def test_break_away_caused_by_a_feedforward_jump_at_a_knot():
    """Coarse knots (0.25 s) make u_ff jump enough at a knot to break a stuck axis away
    there: the runner re-checks the modes at the knot and re-initializes the Simulator."""
    plan = make_plan(SCENARIO, duration=4.0, dt=0.25, model="CM", lift=0.3)
    sim = simulate_plan(SCENARIO, plan, GAINS)
    assert sim.metrics["solver"]["reinitializations"] >= 1
    knots = set(np.round(plan.t, 12))
    assert any(round(e[0], 12) in knots for e in sim.extras["switch_events"])  # a switch on a knot
    modes, v = sim.extras["modes"], sim.states[:, [1, 3, 5]]
    assert np.all(v[modes == STUCK] == 0.0) and np.all(modes * v >= -1e-12)
