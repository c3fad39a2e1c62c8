"""Replanning in the closed loop (``simulate_plan(..., replan=..., replan_hz=...)``): a new plan
handed over at a tick takes effect one period later and the references then follow it; a
replanner that keeps the plan reproduces the plan's own run; the state a replan starts
from is the one predicted for the instant its plan takes effect; the metrics' replan block."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation import ACCURACY, SETTLE, Push, simulate_plan
from drake_crane.simulation.feedforward import FeedforwardTable
from drake_crane.simulation.metrics import replan_metrics
from drake_crane.simulation.runner import sample_schedule, with_event_stops
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
HZ = 10.0


@pytest.fixture(scope="module")
def plan():
    """5 s rest-to-rest over the wall, within every force limit (test_simulation_closed_loop.py);
    knots every 12 ms, so that most ticks fall between knots."""
    return make_plan(SCENARIO, duration=5.004, dt=0.012, model="CM", lift=0.3)


@pytest.fixture(scope="module")
def plain(plan):
    return simulate_plan(SCENARIO, plan)


class Keep:
    """A replanner that always keeps the plan in effect, recording what it was asked."""

    def __init__(self):
        self.calls: list[tuple[float, np.ndarray]] = []

    def __call__(self, state, t):
        self.calls.append((t, np.array(state)))
        return None


def test_keeping_the_plan_reproduces_the_plan_run_and_counts_the_calls(plan, plain):
    keep = Keep()
    sim = simulate_plan(SCENARIO, plan, replan=keep, replan_hz=HZ)
    # The ticks k / HZ whose plan would take effect before the plan's end, each asked about
    # the instant one period later.
    ticks = [k / HZ for k in range(100) if (k + 1) / HZ < plan.duration - 1e-9]
    np.testing.assert_allclose([t for t, _ in keep.calls], np.array(ticks) + 1 / HZ, atol=1e-12)
    block = sim.metrics["replan"]
    assert (block["count"], block["failures"], block["switches"], block["misses"]) == (len(ticks), len(ticks), 0, 0)
    assert 0.0 <= block["solve_time_median"] <= block["solve_time_p99"] < block["budget"] == 1 / HZ
    assert sim.extras["replan_calls"].shape == (len(ticks), 4) and sim.extras["replan_switches"].size == 0
    # The same run: the ticks add samples and integrator stops, so it differs within the
    # integration's accuracy (by less than the plain run from itself at a 10x tighter one),
    # and the scheduled feedforward evaluates the same tables.
    # (A knot a rounding away from a tick is stopped at on the tick.)
    j = np.clip(np.searchsorted(sim.t, plain.t - 1e-9), 0, len(sim.t) - 1)
    assert np.abs(sim.t[j] - plain.t).max() < 1e-9
    tight = simulate_plan(SCENARIO, plan, accuracy=ACCURACY / 10)
    assert np.array_equal(tight.t, plain.t)
    scale = np.abs(tight.states - plain.states).max(axis=0)
    assert np.all(np.abs(sim.states[j] - plain.states).max(axis=0) <= scale + 1e-12)
    assert np.abs(sim.payload[j] - plain.payload).max() <= np.abs(tight.payload - plain.payload).max()
    np.testing.assert_allclose(sim.extras["u_ff"][j], plain.extras["u_ff"], rtol=0, atol=1e-9)
    assert sim.metrics["plan_duration"] == plain.metrics["plan_duration"]
    assert sim.metrics["collisions"]["any"] == plain.metrics["collisions"]["any"]


def test_event_stops_are_added_or_merged_onto_close_knots():
    schedule = sample_schedule([0.0, 0.13, 0.26, 0.39], 0.6, 0.01)
    stops = with_event_stops(schedule, [0.1, 0.26 + 1e-12, 0.3, 0.5, 0.7])
    times = [t for t, _, _ in stops]
    assert times == sorted(times) and times[-1] == schedule[-1][0]
    for e in (0.1, 0.26 + 1e-12, 0.3, 0.5):  # every event up to the end is a recorded stop
        assert (e, None, True) in stops or any(t == e and sample for t, _, sample in stops)
    assert (0.26 + 1e-12, 2, True) in stops and 0.26 not in times  # the knot moved onto the tick
    apart = [e for e in (0.1, 0.3, 0.5) if min(abs(t - e) for t, _, _ in schedule) > 1e-9]
    assert len(stops) == len(schedule) + len(apart) and 0.7 not in times


@pytest.mark.parametrize("dt", [0.02, 0.013])  # knots on the ticks, and off them
def test_a_new_plan_takes_effect_one_period_later_and_the_references_follow_it(plan, dt):
    t_eff = 1.1  # planned at the tick 1.0
    position = plan.derivatives_at(t_eff)[:, 0]
    new = make_plan(SCENARIO, duration=4.0, dt=dt, model="CM", start=position)  # on to the goal, from rest

    def replan(state, t):
        return new if abs(t - t_eff) < 1e-9 else None

    sim = simulate_plan(SCENARIO, plan, replan=replan, replan_hz=HZ)
    switches = sim.extras["replan_switches"]
    assert switches.shape == (1,) and switches[0] == pytest.approx(t_eff, abs=1e-12)
    calls = sim.extras["replan_calls"]
    took = calls[calls[:, 3] == 1.0]
    np.testing.assert_allclose(took[:, :2], [[1.0, t_eff]], atol=1e-12)
    start = switches[0]
    old, fresh = FeedforwardTable.of(plan, SCENARIO), FeedforwardTable.of(new, SCENARIO)
    t, ref = sim.t, sim.extras["reference"]
    before, after = t < start, (t >= start) & (t <= start + new.duration)
    assert before.sum() > 50 and after.sum() > 100
    np.testing.assert_allclose(ref[before], [old.values(s)[:3] for s in t[before]], atol=1e-9)
    # (Its knots at start + t_k: the piece of a sample at a knot, right-continuous, whatever
    # the rounding of (start + t_k) - start.)
    local = t[after] - start
    np.testing.assert_allclose(ref[after], [fresh.values(s, fresh.segment_at(s + 1e-9))[:3] for s in local],
                               atol=1e-9)
    # The old plan alone would still be moving at 1.5 s; the reference is the new plan's.
    assert np.abs(old.values(1.5)[:3] - fresh.values(1.5 - start)[:3]).max() > 1e-3
    # The move now ends with the new plan, and the run a settling time after it.
    assert sim.metrics["plan_duration"] == pytest.approx(start + new.duration)
    assert sim.t[-1] == pytest.approx(start + new.duration + SETTLE)
    np.testing.assert_allclose(sim.extras["planned_payload"][after], new.derivatives_at(t[after] - start)[:, :, 0],
                               atol=1e-12)


def test_a_replan_starts_from_the_state_predicted_for_when_it_takes_effect(plan):
    # A push between two ticks: the state measured at a tick is a period old when its plan
    # takes effect; the prediction (reference plus the measured error, carried over the
    # period) is far closer to the state the crane is then in.
    keep = Keep()
    push = 2.45
    sim = simulate_plan(SCENARIO, plan, replan=keep, replan_hz=HZ, pushes=[Push(push, (0.1, 0.0, 0.0))])
    predicted, measured, actual = [], [], []
    for t, state in keep.calls:
        if t - 1 / HZ < push < t:
            continue  # the push falls inside this prediction's period: nothing could foresee it
        actual.append(sim.states[np.argmin(np.abs(sim.t - t))])
        measured.append(sim.states[np.argmin(np.abs(sim.t - (t - 1 / HZ)))])
        predicted.append(state)
    predicted, measured, actual = map(np.array, (predicted, measured, actual))
    assert len(actual) > 30
    ours = np.abs(predicted - actual).max(axis=0)
    stale = np.abs(measured - actual).max(axis=0)
    for i in (0, 4, 8):  # x_t, L, beta: the coordinates this plan moves
        assert ours[i] < 0.1 * stale[i], (i, ours[i], stale[i])
    assert ours[8] < 2e-3 and ours[0] < 1e-3  # [rad], [m] after a push of 0.1 m/s


def test_replan_metrics_block():
    times = [0.01 * k for k in range(1, 101)]  # 10 ms .. 1 s
    block = replan_metrics(times, [k % 4 != 0 for k in range(100)], switches=70, hz=10.0, budget=0.25)
    assert block == {"count": 100, "solve_time_median": pytest.approx(0.505), "solve_time_p99": pytest.approx(0.9901),
                     "misses": 75, "failures": 25, "switches": 70, "hz": 10.0, "budget": 0.25}
    empty = replan_metrics([], [], switches=0, hz=5.0, budget=0.2)
    assert empty["count"] == 0 and empty["solve_time_median"] is None and empty["misses"] == 0


def test_replanning_needs_a_rate_and_a_callable(plan):
    with pytest.raises(ValueError, match="replan_hz"):
        simulate_plan(SCENARIO, plan, replan=Keep())
    with pytest.raises(ValueError, match="Hz"):
        simulate_plan(SCENARIO, plan, replan=Keep(), replan_hz=0.0)


def test_simulate_command_replans_with_the_planner_and_stays_close_to_the_plan_run(planned, tmp_path, capsys):
    """``simulate --replan HZ`` with the planner's Replanner on a real plan, no disturbance: the
    rest of an optimal move, replanned (on the replanner's coarser mesh), is about the same
    move, so the run keeps near the plan's own run, collision-free, to the goal; the metrics
    carry the replan block."""
    import json

    from drake_crane.cli import main
    from drake_crane.files import load_simulation, save_plan

    plan = planned("hoist_over", "CM")
    path, out, metrics = tmp_path / "plan.npz", tmp_path / "sim.npz", tmp_path / "m.json"
    save_plan(path, plan)
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--replan", "4", "--json", str(metrics)]) == 0
    printed = capsys.readouterr().out
    assert "replanning      4 Hz:" in printed and "not enforced" in printed
    block = json.loads(metrics.read_text())["replan"]
    assert set(block) >= {"count", "solve_time_median", "solve_time_p99", "misses", "failures"}
    assert block["count"] == sum(1 for k in range(100) if (k + 1) / 4 < plan.duration) and block["hz"] == 4.0
    assert 0.0 < block["solve_time_median"] <= block["solve_time_p99"]
    sim = load_simulation(out)
    assert len(sim.extras["replan_switches"]) == block["switches"]
    plain = simulate_plan(load_scenario("hoist_over"), plan)
    # The path: each simulated payload position within 2 cm of the plain run's path.
    nearest = np.linalg.norm(sim.payload[:, None, :] - plain.payload[None, ::2, :], axis=-1).min(axis=1)
    assert nearest.max() < 0.02
    assert abs(sim.metrics["plan_duration"] - plan.duration) < 0.1 * plan.duration
    assert not sim.metrics["collisions"]["any"] and sim.metrics["final"]["goal_error"] < 1e-3


@pytest.mark.parametrize("extra, flag", [
    (["--replan", "0"], "--replan"),
    (["--replan", "nan"], "--replan"),
    (["--replan-budget", "0.1"], "--replan-budget"),
    (["--replan-enforce-budget"], "--replan-enforce-budget"),
    (["--replan-learn-friction"], "--replan-learn-friction"),
    (["--replan-force-bias"], "--replan-force-bias"),
    (["--replan", "10", "--replan-budget", "-1"], "--replan-budget"),
])
def test_bad_replanning_options_exit_2(plan, tmp_path, capsys, extra, flag):
    from drake_crane.cli import main
    from drake_crane.files import save_plan

    path, out = tmp_path / "plan.npz", tmp_path / "s.npz"
    save_plan(path, plan)
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), *extra]) == 2
    assert flag in capsys.readouterr().err and not out.exists()


def test_the_rest_hold_starts_at_the_end_of_the_plan_in_effect(plan):
    """With replanning the hold starts where the replanned move ends, not at the first plan's
    end. A band of 1 m holds every integrator from its start on: the integral
    I = u_fb - kp e (e = reference - position) is then constant, and before it still moves."""
    from drake_crane.simulation.default_gains import default_gains

    t_eff = 1.1
    new = make_plan(SCENARIO, duration=4.5, dt=0.012, model="CM", start=plan.derivatives_at(t_eff)[:, 0])
    end = t_eff + new.duration
    assert end > plan.duration + 0.5

    def replan(state, t):
        return new if abs(t - t_eff) < 1e-9 else None

    gains = default_gains(SCENARIO)
    sim = simulate_plan(SCENARIO, plan, gains, replan=replan, replan_hz=HZ, rest_hold=1.0)
    kp = np.array([a.kp for a in gains.axes])
    q = sim.states[:, [0, 2, 4]]
    integral = sim.extras["u_fb"] - kp * (sim.extras["reference"] - q)
    held = sim.t >= end + 1e-9
    moving = (sim.t > plan.duration + 1e-9) & (sim.t < end - 1e-9)
    assert held.sum() > 100 and moving.sum() > 20
    assert np.abs(integral[held] - integral[held][0]).max() < 1e-9
    assert np.abs(np.diff(integral[moving], axis=0)).max() > 1e-6  # not held after the first plan's end


class ToNewGoal:
    """A replanner that keeps the plan until it is told of a new goal, then hands over a plan
    from rest at the plan's position then to rest at that goal."""

    def __init__(self, plan):
        self.plan, self.goals, self.new = plan, [], None

    def set_goal(self, goal, t):
        self.goals.append((t, list(goal)))
        self.new = make_plan(SCENARIO, duration=3.0, dt=0.012, model="CM", start=self.plan.derivatives_at(t + 0.1)[:, 0],
                             goal=list(goal))

    def __call__(self, state, t):
        new, self.new = self.new, None
        return new


def test_a_moved_goal_is_handed_to_the_replanner_at_the_next_tick_and_judged_against(plan):
    from drake_crane.simulation import GoalMove

    goal = [0.40, 0.35, -0.55]
    replanner = ToNewGoal(plan)
    sim = simulate_plan(SCENARIO, plan, replan=replanner, replan_hz=HZ, new_goal=GoalMove(1.45, goal))
    assert replanner.goals == [(pytest.approx(1.5, abs=1e-12), goal)]  # once, at the first tick after 1.45 s
    assert sim.extras["replan_switches"].tolist() == [pytest.approx(1.6, abs=1e-12)]
    assert sim.metrics["plan_duration"] == pytest.approx(1.6 + 3.0)
    np.testing.assert_allclose(sim.extras["new_goal"], [1.45, *goal])
    final = np.array(sim.metrics["final"]["rest_point"])
    assert np.linalg.norm(final - goal) == pytest.approx(sim.metrics["final"]["goal_error"])
    assert sim.metrics["final"]["goal_error"] < 2e-3  # at the new goal, not the scenario's
    assert np.linalg.norm(final - np.array(SCENARIO.goal)) > 0.05


def test_a_goal_moved_after_the_move_ended_is_still_replanned_to(plan):
    from drake_crane.simulation import GoalMove

    goal = [0.40, 0.35, -0.55]
    replanner = ToNewGoal(plan)
    sim = simulate_plan(SCENARIO, plan, replan=replanner, replan_hz=HZ, new_goal=GoalMove(plan.duration + 1.0, goal))
    assert len(replanner.goals) == 1 and len(sim.extras["replan_switches"]) == 1
    assert sim.metrics["final"]["goal_error"] < 2e-3


def test_a_moved_goal_needs_replanning_and_a_replanner_that_takes_goals(plan):
    from drake_crane.simulation import GoalMove

    with pytest.raises(Exception, match="needs replanning"):
        simulate_plan(SCENARIO, plan, new_goal=GoalMove(1.0, [0.4, 0.3, -0.6]))
    with pytest.raises(ValueError, match="set_goal"):
        simulate_plan(SCENARIO, plan, replan=Keep(), replan_hz=HZ, new_goal=GoalMove(1.0, [0.4, 0.3, -0.6]))


@pytest.mark.parametrize("extra, problem", [
    (["--new-goal", "1:0.4:0.3:-0.6"], "needs --replan HZ"),
    (["--replan", "10", "--new-goal", "1:0.4:0.3"], "must be T:X:Y:Z"),
    (["--replan", "10", "--new-goal", "1:0.24:0.3:-0.6"], "inside box 'wall'"),
    (["--replan", "10", "--new-goal", "1:0.285:0.3:-0.6"], "mm from box 'wall'"),  # within the margin
    (["--replan", "10", "--new-goal", "1:0.6:0.3:-0.6"], "outside the trolley travel"),
    (["--replan", "10", "--new-goal", "99:0.4:0.3:-0.6"], "after the end of the run"),
])
def test_bad_new_goals_exit_2_naming_the_flag(plan, tmp_path, capsys, extra, problem):
    from drake_crane.cli import main
    from drake_crane.files import save_plan

    path, out = tmp_path / "plan.npz", tmp_path / "s.npz"
    save_plan(path, plan)
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert "--new-goal" in err and problem in err, err
    assert not out.exists()


@pytest.mark.slow
def test_simulate_with_the_planner_follows_a_moved_goal(planned, tmp_path, capsys):
    """``simulate --replan 10 --new-goal``: the planner's replanner takes the crane to rest at the
    new goal (behind the wall, elsewhere than the scenario's), collision-free."""
    from drake_crane.cli import main
    from drake_crane.files import load_simulation, save_plan

    plan = planned("hoist_over", "CM")
    path, out = tmp_path / "plan.npz", tmp_path / "sim.npz"
    save_plan(path, plan)
    goal = [0.40, 0.35, -0.55]
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--replan", "10",
                 "--new-goal", "1.5:" + ":".join(map(str, goal))]) == 0
    assert "new goal        at 1.5 s" in capsys.readouterr().out
    sim = load_simulation(out)
    assert not sim.metrics["collisions"]["any"]
    assert np.linalg.norm(np.array(sim.metrics["final"]["rest_point"]) - goal) < 1e-3
    assert sim.metrics["final"]["goal_error"] < 1e-3 and sim.extras["replan_switches"].size >= 1
