"""Sway damping (``simulate --sway-damping C``, on by default with ``--retime``): the
payload's velocity from a state against finite differences of its position; the damper's
shift is ``-C`` times the payload's velocity error and keeps within the force the plan and
the PI leave; on a crane without dry friction a pushed payload's swing decays at the
damping ratio the pendulum law predicts, and without the damper it does not; off by
default (the diagram unchanged); bad values exit 2 naming the flag and write nothing."""

from __future__ import annotations

import re

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.dynamics import payload_position_from_state, payload_velocity_from_state
from drake_crane.errors import OptionError
from drake_crane.files import save_plan
from drake_crane.scenario import load_scenario, scenario_from_text
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.closed_loop import build_closed_loop
from drake_crane.simulation.default_gains import default_gains
from drake_crane.simulation.diagram import rest_plan
from drake_crane.simulation.disturbances import Push
from drake_crane.simulation.options import SimulationOptions
from drake_crane.simulation.sway_damping import FORCE_SHARE, SwayDamping, shifted_force

SCENARIO = load_scenario("hoist_over")


def random_states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.3, size=(n, 10))
    x[:, 4] = rng.uniform(0.2, 0.7, n)
    x[:, 6] = np.pi / 2 + rng.uniform(-0.5, 0.5, n)
    x[:, 8] = rng.uniform(-0.5, 0.5, n)
    return x


def test_payload_velocity_is_the_derivative_of_the_payload_position():
    states = random_states(40)
    rates = states[:, 1::2]
    h = 1e-6
    for x, r in zip(states, rates):
        ahead, behind = x.copy(), x.copy()
        ahead[0::2] += h * r
        behind[0::2] -= h * r
        numeric = (payload_position_from_state(ahead) - payload_position_from_state(behind)) / (2 * h)
        np.testing.assert_allclose(payload_velocity_from_state(x), numeric, atol=1e-8)


def test_shifted_force_keeps_within_the_bounds_and_never_pushes_further_out():
    lower, upper = np.array([-6.4, -4.0]), np.array([6.4, 4.0])
    np.testing.assert_allclose(shifted_force(np.array([3.0, -1.0]), np.array([5.0, 0.0]), lower, upper), [1.4, -1.0])
    np.testing.assert_allclose(shifted_force(np.array([3.0, -9.0]), np.array([7.0, 0.0]), lower, upper), [0.0, -4.0])
    # Beyond a bound already: only a force back towards the range passes.
    np.testing.assert_allclose(shifted_force(np.array([-2.0, 0.0]), np.array([7.0, 0.0]), lower, upper), [-2.0, 0.0])


def damper_output(gain: float, state, feedforward=np.zeros(3), integral=np.zeros(3)):
    gains = default_gains(SCENARIO)
    lower, upper = SCENARIO.limits.force_bounds()
    damper = SwayDamping(gain, [a.kp for a in gains.axes], lower, upper, rest_plan(SCENARIO, 2.0))
    context = damper.CreateDefaultContext()
    context.SetTime(0.5)
    reference = np.array([0.1, 0.3, 0.6])
    damper.GetInputPort("reference").FixValue(context, reference)
    damper.GetInputPort("state").FixValue(context, np.asarray(state, float))
    damper.GetInputPort("feedforward").FixValue(context, np.asarray(feedforward, float))
    damper.GetInputPort("integral").FixValue(context, np.asarray(integral, float))
    return damper.GetOutputPort("reference").Eval(context) - reference, np.array([a.kp for a in gains.axes]), upper


def test_the_planned_velocity_is_the_plans_own():
    from crane_test_data import make_plan

    plan = make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3)
    gains = default_gains(SCENARIO)
    lower, upper = SCENARIO.limits.force_bounds()
    damper = SwayDamping(0.1, [a.kp for a in gains.axes], lower, upper, plan)
    times = np.concatenate([np.random.default_rng(2).uniform(-0.5, 3.0, 200), plan.t, [2.5, 2.5 + 1e-9]])
    for t in times:
        np.testing.assert_allclose(damper._planned_velocity(plan, float(t)), plan.derivatives_at(t)[:2, 1],
                                   atol=1e-12)


def test_the_shift_is_minus_the_gain_times_the_payload_velocity_error():
    # The plan holds the payload at rest, so the error is the payload's velocity.
    for state in random_states(10, seed=1) * [1, 0.1, 1, 0.1, 1, 0.1, 1, 0.1, 1, 0.1]:
        shift, kp, upper = damper_output(0.1, state)
        expected = -0.1 * payload_velocity_from_state(state)[:2]
        if np.all(np.abs(kp[:2] * expected) <= FORCE_SHARE * upper[:2]):
            np.testing.assert_allclose(shift[:2], expected, atol=1e-12)
        assert shift[2] == 0.0  # the hoist's reference is untouched


def test_the_shift_takes_only_the_force_left_within_the_share_of_the_limits():
    state = np.array([0.1, 0.0, 0.3, 0.0, 0.6, 0.0, np.pi / 2, 0.0, 0.0, -0.01])  # swinging along -x
    free, kp, upper = damper_output(0.1, state)
    assert free[0] > 0 and free[0] == pytest.approx(0.1 * 0.01 * 0.6, rel=1e-9)
    ff = np.array([FORCE_SHARE * upper[0] - 1.0, 0.0, -5.0])  # the plan leaves 1 N below the share
    shift, _, _ = damper_output(0.1, state, feedforward=ff, integral=np.zeros(3))
    assert shift[0] == pytest.approx(1.0 / kp[0], rel=1e-9)
    shift, _, _ = damper_output(0.1, state, feedforward=ff, integral=np.array([2.0, 0.0, 0.0]))
    assert shift[0] == 0.0  # the PI's integrator already takes the rest


def frictionless() -> object:
    text = re.sub(r"dry_(pos|neg): \[.*\]", r"dry_\1: [0.0, 0.0, 0.0, 0.0, 0.0]", SCENARIO.source_text)
    return scenario_from_text(text.replace("dry: 1.0", "dry: 0.0"), source="frictionless hoist_over")


def swing_decay_ratio(scenario, gain) -> float:
    """The measured damping ratio of the payload's swing after a push at rest: the decay
    rate of its envelope (the largest distance from rest in each second, a line through
    their logs) over the pendulum's frequency sqrt(g / L)."""
    sim = simulate_plan(scenario, rest_plan(scenario, 1.0), pushes=[Push(0.5, (0.01, 0.0, 0.0))],
                        sway_damping=gain, settle=6.0)
    offset = np.abs(sim.payload[:, 0] - scenario.start[0])
    seconds = np.arange(1.0, 7.0)
    envelope = [offset[(sim.t >= a) & (sim.t < a + 1.0)].max() for a in seconds]
    rate = -np.polyfit(seconds, np.log(envelope), 1)[0]
    return rate / np.sqrt(scenario.crane.gravity / -scenario.start[2])


def test_a_pushed_payload_swings_down_at_the_predicted_damping_ratio():
    """On a crane without dry friction (the trolley follows its shifted reference) the
    envelope decays at zeta = C sqrt(g / L) / 2; without the damper it does not decay."""
    scenario = frictionless()
    omega = np.sqrt(scenario.crane.gravity / -scenario.start[2])
    assert abs(swing_decay_ratio(scenario, None)) < 0.01
    for gain in (0.05, 0.1):
        assert swing_decay_ratio(scenario, gain) == pytest.approx(gain * omega / 2, rel=0.25)


def test_off_unless_asked_for():
    plan = rest_plan(SCENARIO, 1.0)
    assert build_closed_loop(SCENARIO, plan).sway_damping is None
    assert build_closed_loop(SCENARIO, plan, options=SimulationOptions(sway_damping=0.0)).sway_damping is None
    loop = build_closed_loop(SCENARIO, plan, options=SimulationOptions(sway_damping=0.1))
    assert loop.sway_damping is not None and loop.sway_damping.gain == 0.1
    for bad in (-0.1, float("nan"), float("inf"), "x"):
        with pytest.raises(OptionError, match="sway_damping"):
            SimulationOptions(sway_damping=bad)


def test_the_command_names_the_flag_and_records_the_gain(tmp_path, capsys):
    from crane_test_data import make_plan

    from drake_crane.files import load_simulation

    path, out = tmp_path / "plan.npz", tmp_path / "s.npz"
    save_plan(path, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3))
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--sway-damping", "-1"]) == 2
    assert "--sway-damping" in capsys.readouterr().err and not out.exists()
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--sway-damping", "0.1"]) == 0
    assert "sway damping    trolley references shifted by -0.1 s" in capsys.readouterr().out
    sim = load_simulation(out)
    assert float(sim.extras["sway_damping"]) == 0.1
    assert sim.metrics["controller"]["sway_damping"]["gain"] == 0.1


@pytest.mark.slow
def test_a_retimed_run_whose_rate_drops_at_once_stays_clear_with_the_default_damping(tmp_path):
    """three_obstacles, the CM plan, dry friction off by up to 138 % (the study's sweep run
    68): the retimer drops the rate at once and the payload swings about its path at a tenth
    of the speed; with ``--retime``'s default damping the run stays clear of every obstacle."""
    import json

    from plan_cache import solved_plan

    path, out, metrics = tmp_path / "plan.npz", tmp_path / "sim.npz", tmp_path / "m.json"
    save_plan(path, solved_plan("three_obstacles", "CM"))
    assert main(["simulate", "three_obstacles", str(path), "-o", str(out), "--retime", "10",
                 "--friction-variation", "1.38", "--seed", "68", "--json", str(metrics)]) == 0
    m = json.loads(metrics.read_text())
    assert m["controller"]["sway_damping"]["gain"] == pytest.approx(0.1)
    assert not m["collisions"]["any"]
    assert m["retime"]["slowest_rate"] <= 0.1 + 1e-9  # the rate did drop to the slowest
