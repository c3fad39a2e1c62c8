"""Replans that leave the PI its force (``ReplanOptions.force_bias``): the clipped bias, the
shifted limits a replan plans and re-checks with, the ``integral`` port of the replanning
system (only when on) and the bias handed over before each replan in a closed-loop run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning.force_bias import clipped_bias, shifted_limits
from drake_crane.planning.replanner import Replanner, ReplanOptions, knot_state
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.closed_loop import build_closed_loop
from drake_crane.simulation.controller import PIGains
from drake_crane.simulation.options import SimulationOptions
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
HZ = 10.0


@pytest.fixture(scope="module")
def plan():
    # Knots every 10 ms: the ticks (every 0.1 s) fall on knots, where the loop is sampled.
    return make_plan(SCENARIO, duration=2.0, dt=0.01, model="CM", lift=0.3)


class KeepAndRecord:
    """A replan callable that keeps the plan in effect and records, in call order, the force
    biases it is handed and the replans it is asked for."""

    uses_force_bias = True

    def __init__(self):
        self.calls: list[tuple[str, float, np.ndarray | None]] = []

    def __call__(self, state, t):
        self.calls.append(("replan", t, None))
        return None

    def set_force_bias(self, bias, t):
        self.calls.append(("bias", t, np.array(bias, float)))


def test_the_bias_is_clipped_to_keep_part_of_the_room_on_each_side_of_the_holding_force():
    lower, upper = np.array([-8.0, -5.0, -7.5]), np.array([8.0, 5.0, -2.0])
    hold = np.array([0.0, 0.0, -4.5])
    # Half the room kept: x within +-4, y within +-2.5, the hoist within [-1.5, 1.25].
    got = clipped_bias([10.0, -1.0, 3.0], lower, upper, hold, keep=0.5)
    np.testing.assert_allclose(got, [4.0, -1.0, 1.25])
    np.testing.assert_allclose(clipped_bias([-10.0, 9.0, -3.0], lower, upper, hold, 0.5), [-4.0, 2.5, -1.5])
    np.testing.assert_allclose(clipped_bias([3.0, 1.0, 1.0], lower, upper, hold, keep=1.0), 0.0)
    assert np.all(clipped_bias([np.nan, 0.0, 0.0], lower, upper, hold, 0.5) == 0.0)


def test_shifted_limits_shift_each_axis_by_minus_the_bias():
    shifted = shifted_limits(SCENARIO, [1.5, -0.5, 0.25])
    lower, upper = SCENARIO.limits.force_bounds()
    new_lower, new_upper = shifted.limits.force_bounds()
    np.testing.assert_allclose(new_lower, lower - [1.5, -0.5, 0.25])
    np.testing.assert_allclose(new_upper, upper - [1.5, -0.5, 0.25])
    assert shifted.crane is SCENARIO.crane and shifted.obstacles == SCENARIO.obstacles


def test_off_the_replanner_ignores_a_bias(plan):
    off = Replanner(SCENARIO, plan, prepare=False)
    off.set_force_bias([3.0, 1.0, 0.5], 0.0)
    assert not off.uses_force_bias and off.limited_scenario() is SCENARIO
    on = Replanner(SCENARIO, plan, ReplanOptions(force_bias=True), prepare=False)
    assert on.uses_force_bias and on.limited_scenario() is SCENARIO  # no bias handed yet
    on.set_force_bias([3.0, 1.0, 0.5], 0.0)
    np.testing.assert_allclose(on.limited_scenario().limits.force_x, [-11.0, 5.0])


def test_a_replan_with_a_bias_keeps_the_planned_force_plus_the_bias_within_the_limits(planned):
    """From the state the time-optimal plan passes at 1.5 s, with a bias of 1 N on x, -0.5 N on y
    and 0.25 N on the hoist: the replan succeeds, and its forces plus the bias, evaluated densely
    by the flat map, stay within the scenario's limits (to the tolerance of the force rows
    between their samples), while x reaches one of its shifted limits (a time-optimal replan)."""
    plan = planned("hoist_over", "CM")
    bias = np.array([1.0, -0.5, 0.25])
    replanner = Replanner(SCENARIO, plan, ReplanOptions(budget=60.0, max_iter=500, force_bias=True), prepare=False)
    replanner.set_force_bias(bias, 1.5)
    np.testing.assert_allclose(replanner.force_bias, bias)  # within the clip
    laws = friction_laws(SCENARIO, plan.model)
    t = 1.5
    result = replanner.replan(knot_state(SCENARIO, laws, plan, t), t)
    assert result.replanned, result.reason
    new = result.plan
    np.testing.assert_allclose(new.extras["force_bias"], bias)
    tau = np.linspace(0.0, new.duration, 2000)
    forces = flat_map(SCENARIO.crane, laws, new.derivatives_at(tau)).forces
    lower, upper = SCENARIO.limits.force_bounds()
    total = forces + bias
    assert np.all(total <= upper + 0.05) and np.all(total >= lower - 0.05), (total.min(0), total.max(0))
    reach = max(total[:, 0].max() - upper[0], lower[0] - total[:, 0].min())
    assert reach > -0.3, reach


def test_the_integral_port_exists_only_when_the_bias_is_on(plan):
    def keep(state, t):
        return None

    options = SimulationOptions(replan_hz=HZ)
    off = build_closed_loop(SCENARIO, plan, options=options, replan=keep)
    assert off.replanning.num_input_ports() == 1 and not off.replanning.replanning.force_bias
    on = build_closed_loop(SCENARIO, plan, options=options, replan=KeepAndRecord())
    assert on.replanning.num_input_ports() == 2 and on.replanning.replanning.force_bias
    assert on.replanning.GetInputPort("integral").size() == 3


def test_the_pi_integrator_force_is_handed_over_before_each_replan(plan):
    """A real closed-loop run on a crane with 40 % friction variation: before each tick's replan
    the replanner gets the PI's integrator force at that tick (the logged u_fb - kp e at the same
    instant), and the records keep what was handed over."""
    recorder = KeepAndRecord()
    sim = simulate_plan(SCENARIO, plan, friction_variation=0.4, seed=3, replan=recorder, replan_hz=HZ, settle=0.2)
    calls = recorder.calls
    replans = [c for c in calls if c[0] == "replan"]
    assert len(replans) >= 10
    for k, call in enumerate(calls):
        if call[0] == "replan":  # the call before it handed over the bias of the same tick
            kind, tick, _ = calls[k - 1]
            assert kind == "bias" and abs(call[1] - (tick + 1.0 / HZ)) < 1e-9
    gains = PIGains.from_dict(json.loads(str(sim.extras["gains"])))
    kp = np.array([axis.kp for axis in gains.axes])
    error = sim.extras["reference"] - sim.states[:, [0, 2, 4]]
    integral = sim.extras["u_fb"] - kp * error  # u_fb = kp e + I
    handed = [(t, b) for kind, t, b in calls if kind == "bias"]
    assert any(np.abs(b).max() > 0.1 for _, b in handed)  # the PI works against the varied friction
    for t, bias in handed:
        i = int(np.argmin(np.abs(sim.t - t)))
        assert abs(sim.t[i] - t) < 1e-9
        np.testing.assert_allclose(bias, integral[i], atol=1e-6)


@pytest.mark.slow
def test_the_planner_replans_with_the_pi_force_in_the_loop(planned):
    """The planner's replanner with the bias in the loop, on a crane with 30 % more dry friction
    on x than the model: every plan that took effect was planned with the feedback handed over
    at its tick (clipped), and its forces plus that bias stay within the limits."""
    from drake_crane.friction import scaled_dry_friction
    from drake_crane.planning.force_bias import clipped_bias
    from drake_crane.planning.loop_replanner import loop_replanner
    from drake_crane.simulation.friction_law import SimFrictionLaws
    from drake_crane.simulation.runner import run_closed_loop

    plan = planned("hoist_over", "CM")
    crane = SimFrictionLaws.from_laws(friction_laws(scaled_dry_friction(SCENARIO, (1.3, 1.0, 1.0)), "CM"))
    replanner = loop_replanner(SCENARIO, plan, HZ, force_bias=True)
    loop = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=HZ), friction=crane,
                             replan=replanner)
    run_closed_loop(loop, plan.duration + 0.5)
    system = loop.replanning
    handed = dict((round(t, 6), b) for t, b in system.force_biases)
    switched = system.switches[1:]
    assert switched, "no replan took effect"
    lower, upper = SCENARIO.limits.force_bounds()
    laws = friction_laws(SCENARIO, plan.model)
    for scheduled in switched:
        new = scheduled.plan
        tick = round(scheduled.start - 1.0 / HZ, 6)
        bias = new.extras["force_bias"]
        # The bias in use is the last one taken (in steps of bias_step) at or before the tick.
        assert np.max(np.abs(bias - clipped_bias(handed[tick], lower, upper, plan.forces[-1], 0.5))) \
            <= replanner.options.bias_step + 0.01  # the holding force of the plan in use, nearly the same
        tau = np.linspace(0.0, new.duration, 1000)
        total = flat_map(SCENARIO.crane, laws, new.derivatives_at(tau)).forces + bias
        assert np.all(total <= upper + 0.05) and np.all(total >= lower - 0.05)
