"""The online dry-friction estimate of the replanning (``Replanning.learn_friction``): on a
crane whose dry friction differs from the model by a known factor the estimated scale
converges to it; the replanner plans with the scaled friction only when asked to; off, the
replanning system has no extra port or event."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drake_crane.friction import friction_laws, scaled_dry_friction
from drake_crane.planning.replanner import ReplanOptions, Replanner
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.closed_loop import build_closed_loop
from drake_crane.simulation.friction_estimate import SCALE_RANGE, FrictionEstimate
from drake_crane.simulation.friction_law import SimFrictionLaws
from drake_crane.simulation.options import SimulationOptions
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
HZ = 10.0


@pytest.fixture(scope="module")
def plan():
    return make_plan(SCENARIO, duration=5.004, dt=0.012, model="CM", lift=0.3)


class KeepAndLearn:
    """A replan callable that keeps the plan in effect and records the friction scales it is
    handed before each tick's replan."""

    learns_friction = True

    def __init__(self):
        self.scales: list[tuple[float, np.ndarray]] = []

    def __call__(self, state, t):
        return None

    def set_friction_scale(self, scales, t):
        self.scales.append((t, np.array(scales, float)))


def test_the_estimate_converges_to_a_known_dry_friction_factor(plan):
    # x 30 % and the hoist 60 % more dry friction than the model (y does not move in this
    # plan: it never slips and keeps the model's scale).
    truth = (1.3, 1.0, 1.6)
    crane_friction = SimFrictionLaws.from_laws(friction_laws(scaled_dry_friction(SCENARIO, truth), "CM"))
    learner = KeepAndLearn()
    sim = simulate_plan(SCENARIO, plan, friction=crane_friction, replan=learner, replan_hz=HZ)
    assert sim.metrics["replan"]["count"] == len(learner.scales) > 0
    t, first = learner.scales[0]
    np.testing.assert_array_equal(first, np.ones(3))  # nothing measured yet: the model's
    late = np.array([s for t, s in learner.scales if t >= 0.5 * plan.duration])
    assert late.size
    # x and the hoist slip for most of the move: their scales are the crane's factors (the
    # viscous part is the model's, so the fit in the one scale is exact up to the finite
    # differences of the sampled velocities).
    np.testing.assert_allclose(late, np.broadcast_to(truth, late.shape), atol=0.02)


def test_the_estimate_waits_for_slip_and_clips():
    estimate = FrictionEstimate()
    assert np.array_equal(estimate.scales(), np.ones(3))
    big = FrictionEstimate(rd=(10.0, 1.0, 0.0), dd=(1.0, 10.0, 0.0), count=(100, 100, 100))
    np.testing.assert_allclose(big.scales(), [SCALE_RANGE[1], SCALE_RANGE[0], 1.0])  # no d: the model's
    few = FrictionEstimate(rd=(2.0, 2.0, 2.0), dd=(1.0, 1.0, 1.0), count=(1, 1, 1))
    assert np.array_equal(few.scales(), np.ones(3))


def test_the_replanner_plans_with_the_scaled_friction_only_when_asked(plan):
    off = Replanner(SCENARIO, plan, prepare=False)
    off.set_friction_scale([2.0, 1.0, 1.0], 0.0)
    assert off.scenario is SCENARIO and not off.learns_friction
    on = Replanner(SCENARIO, plan, ReplanOptions(learn_friction=True), prepare=False)
    on.set_friction_scale([2.0, 0.5, 1.5], 0.0)
    assert on.learns_friction
    nominal = friction_laws(SCENARIO, "CM")
    for law, base, s in zip(on.laws.axes, nominal.axes, (2.0, 0.5, 1.5)):
        np.testing.assert_allclose(law.dry_pos, s * np.asarray(base.dry_pos))
        np.testing.assert_allclose(law.dry_neg, s * np.asarray(base.dry_neg))
        assert (law.viscous_pos, law.viscous_neg) == (base.viscous_pos, base.viscous_neg)
    assert on.evaluator.laws is on.laws
    on.set_friction_scale([1.0, 1.0, 1.0], 0.0)  # back to the scenario's
    np.testing.assert_allclose(on.laws.x.dry_pos, nominal.x.dry_pos)
    stepped = Replanner(SCENARIO, plan, ReplanOptions(learn_friction=True, friction_step=0.1), prepare=False)
    stepped.set_friction_scale([1.05, 0.95, 1.08], 0.0)  # within the step of the scales in use
    assert stepped.scenario is SCENARIO and np.array_equal(stepped.friction_scale, np.ones(3))
    stepped.set_friction_scale([1.15, 1.0, 1.0], 0.0)
    np.testing.assert_allclose(stepped.laws.x.dry_pos, 1.15 * np.asarray(nominal.x.dry_pos))


def test_off_the_replanning_system_has_no_force_input_and_one_event(plan):
    def keep(state, t):
        return None

    options = SimulationOptions(replan_hz=HZ)
    loop = build_closed_loop(SCENARIO, plan, options=options, replan=keep)
    assert loop.replanning.num_input_ports() == 1 and not loop.replanning.replanning.learn_friction
    learning = build_closed_loop(SCENARIO, plan, options=options, replan=KeepAndLearn())
    assert learning.replanning.num_input_ports() == 2 and learning.replanning.replanning.learn_friction


def test_a_plan_planned_with_scaled_friction_gets_its_feedforward_with_it(plan):
    loop = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=HZ), replan=KeepAndLearn())
    system = loop.replanning
    assert system._feedforward_model(plan) is SCENARIO  # no scales recorded: the plan's scenario
    scaled = dataclasses.replace(plan, extras={**plan.extras, "friction_scale": np.array([1.3, 1.0, 0.5])})
    model = system._feedforward_model(scaled)
    np.testing.assert_allclose(model.crane.friction.x.dry_neg, 1.3 * np.asarray(SCENARIO.crane.friction.x.dry_neg))
    assert model.crane.friction.hoist.dry == 0.5 * SCENARIO.crane.friction.hoist.dry
    assert model.crane.friction.y == SCENARIO.crane.friction.y


@pytest.mark.slow
def test_the_planner_replans_with_the_learned_friction(planned):
    """The planner's replanner in the loop on a crane with 30 % more dry friction on x than the
    model: the plans that took effect after the estimate settled were planned with it, and
    each one's recorded scales are the ones its feedforward was computed with."""
    from drake_crane.planning.loop_replanner import loop_replanner

    plan = planned("hoist_over", "CM")
    truth = (1.3, 1.0, 1.0)
    crane_friction = SimFrictionLaws.from_laws(friction_laws(scaled_dry_friction(SCENARIO, truth), "CM"))
    replanner = loop_replanner(SCENARIO, plan, HZ, learn_friction=True)
    loop = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=HZ), friction=crane_friction,
                             replan=replanner)
    from drake_crane.simulation.runner import run_closed_loop

    run_closed_loop(loop, plan.duration + 1.0)
    learned = [s.plan.extras["friction_scale"] for s in loop.replanning.switches[1:]]
    assert learned, "no replan took effect"
    assert abs(learned[-1][0] - 1.3) < 0.1 and np.allclose(learned[-1][1:], 1.0, atol=0.1)
    from drake_crane.simulation.feedforward import FeedforwardTable

    last = loop.replanning.switches[-1]
    times = 0.5 * (last.plan.t[1:] + last.plan.t[:-1])
    values = np.array([last.table.values(t) for t in times])
    scaled = FeedforwardTable.of(last.plan, scaled_dry_friction(SCENARIO, learned[-1]), False)
    nominal = FeedforwardTable.of(last.plan, SCENARIO, False)
    np.testing.assert_array_equal(values, [scaled.values(t) for t in times])
    assert np.max(np.abs(values[:, 3] - [nominal.values(t)[3] for t in times])) > 0.5  # F_x [N]
