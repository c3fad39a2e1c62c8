"""The Replanner (drake_crane/planning/replanner.py): replanning from a state on the current
plan reproduces the rest of it; a replan that cannot succeed keeps the current plan and is
counted; the callable shape the closed loop uses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_crane.files import Plan
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning.replanner import Replanner, ReplanOptions, knot_state
from drake_crane.scenario import load_scenario


def plan_state(scenario, plan: Plan, t: float) -> np.ndarray:
    laws = friction_laws(scenario, plan.model)
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]


@pytest.fixture(scope="module")
def hoist_over(planned):
    scenario = load_scenario("hoist_over")
    return scenario, planned("hoist_over", "CM")


def test_a_replan_on_the_plan_reproduces_its_rest(hoist_over):
    """From the state the plan passes at 1.5 s (no disturbance): the new plan starts there (1e-6),
    its time axis starts at 0, it passes its re-check, and it is the plan's rest: payload within
    a few mm of the plan at the same time, T within a few %."""
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(budget=30.0, max_iter=200))
    t = 1.5
    state = plan_state(scenario, plan, t)
    result = replanner.replan(state, t)
    assert result.replanned and result.status == "replanned", result.reason
    new = result.plan
    assert new.t[0] == 0.0 and replanner.plan is new and replanner.plan_start == t
    np.testing.assert_allclose(plan_state(scenario, new, 0.0), state, atol=1e-6)
    np.testing.assert_allclose(new.extras["initial_state"], state)
    remaining = plan.duration - t
    assert abs(new.duration - remaining) <= 0.03 * remaining, (new.duration, remaining)
    # The payload along the new plan against the old one's at the same times (the new one's
    # time stretched to the old one's rest, so that a slightly other T is not counted twice).
    tau = np.linspace(0.0, new.duration, 200)
    mine = new.derivatives_at(tau)[:, :, 0]
    theirs = plan.derivatives_at(t + tau * remaining / new.duration)[:, :, 0]
    assert np.max(np.abs(mine - theirs)) < 0.005
    assert replanner.count == 1 and replanner.kept == 0 and replanner.failures == 0


def test_a_replan_that_cannot_succeed_keeps_the_plan_and_is_counted(hoist_over):
    """One IPOPT iteration from a disturbed state cannot converge: the current plan stays (the
    same object, its time axis unchanged) and the failure is counted; a state inside the wall
    is refused by the pre-check; the callable returns None for both."""
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(max_iter=1, budget=30.0))
    state = plan_state(scenario, plan, 1.0)
    state[1] += 0.1  # a push on the trolley
    state[7] += 0.3  # and on the swing
    result = replanner.replan(state, 1.0)
    assert not result.replanned and result.status == "failed" and result.reason.startswith("not solved"), result
    assert result.plan is plan and replanner.plan is plan and replanner.plan_start == 0.0
    inside = np.array([0.23, 0.0, 0.3, 0.0, 0.4, 0.0, math.pi / 2, 0.0, 0.0, 0.0])
    assert replanner(inside, 1.1) is None
    assert replanner.results[-1].reason.startswith("no safe plan from this state")
    assert replanner.count == 2 and replanner.kept == 2 and replanner.failures == 2 and replanner.misses == 0
    assert replanner.plan is plan


def test_a_replan_over_its_budget_keeps_the_plan(hoist_over):
    """A CPU budget no solve can meet: the replan is a miss (or fails), never a new plan."""
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(budget=1e-4), prepare=False)
    result = replanner.replan(plan_state(scenario, plan, 1.0), 1.0)
    assert not result.replanned and result.status in ("miss", "failed") and replanner.plan is plan
    assert "budget" in result.reason, result.reason


def test_a_bad_state_is_a_value_error(hoist_over):
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, prepare=False)
    with pytest.raises(ValueError, match="10 finite values"):
        replanner.replan(np.full(10, np.nan), 0.5)
    with pytest.raises(ValueError, match="10 finite values"):
        replanner.replan(np.zeros(9), 0.5)


def test_near_the_plans_end_a_state_near_the_plan_keeps_it(hoist_over):
    """The end-of-move rule: within ``end_window`` of the plan's end a state within
    ``end_tolerance`` of the plan keeps the plan (settled, not a failure, no solve); farther off
    the plan, or before the window, it replans."""
    scenario, plan = hoist_over
    options = ReplanOptions(end_window=0.5, end_tolerance=0.05, budget=30.0, max_iter=200)
    replanner = Replanner(scenario, plan, options, prepare=False)
    t = plan.duration - 0.3
    state = plan_state(scenario, plan, t)
    state[1] += 0.02  # trolley 20 mm/s off the plan
    result = replanner.replan(state, t)
    assert result.status == "settled" and not result.replanned and result.plan is plan, result.reason
    assert result.iterations == 0 and replanner.failures == 0 and replanner.plan is plan
    far = plan_state(scenario, plan, t)
    far[7] += 0.2  # a swing 0.2 rad/s off the plan: beyond the tolerance
    solving = Replanner(scenario, plan, options, prepare=False)
    solved = solving.replan(far, t)
    assert solved.status != "settled" and solved.iterations > 0
    # A settled call after a solve reports no iterations of its own (not the last solve's).
    later = solving.plan_start + solving.plan.duration - 0.2
    near = knot_state(solving.scenario, solving.laws, solving.plan, later - solving.plan_start)
    kept = solving.replan(near, later)
    assert kept.status == "settled" and kept.iterations == 0, kept.reason
    before = plan_state(scenario, plan, plan.duration - 0.8)
    before[1] += 0.02
    assert Replanner(scenario, plan, options, prepare=False).replan(before, plan.duration - 0.8).status != "settled"


def test_a_plan_retargeted_to_a_new_goal_rests_there_and_keeps_its_past():
    """``retargeted``: from the first knot at or after t the plan is bent onto rest at the new
    goal (its pieces still continuous: each quartic piece ends at the next knot's values); before
    that knot it is unchanged. A goal moved after the plan's end extends it first."""
    from crane_test_data import make_plan

    from drake_crane.planning.replanner import retargeted

    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=3.0, dt=0.012, lift=0.3)
    goal = [0.40, 0.35, -0.55]
    for t in (1.0, 2.9, 4.0):
        new = retargeted(plan, t, goal)
        j = int(np.searchsorted(new.t, t - 1e-12))
        assert new.duration >= t + 1.0 - 1e-9 if t > plan.duration - 1.0 else new.duration == plan.duration
        end = new.flat[-1].reshape(3, 4)  # the last knot: position, velocity, acceleration, jerk
        np.testing.assert_allclose(end[:, 0], goal, atol=1e-12)
        np.testing.assert_allclose(end[:, 1:], 0.0, atol=1e-12)
        k = np.arange(len(new.snap))
        ends = new.piece_derivatives(k, np.diff(new.t))[..., :4].reshape(len(k), 12)
        gaps = np.abs(ends - new.flat[1:]).max(axis=1)
        own = np.abs(plan.piece_derivatives(np.arange(len(plan.snap)), np.diff(plan.t))[..., :4].reshape(-1, 12)
                     - plan.flat[1:]).max()  # make_plan's pieces, to their rounding
        assert np.delete(gaps, j - 1).max() <= own + 1e-9  # the piece into knot j is where the bend starts
        before = np.linspace(0.0, min(t, plan.duration) - 0.02, 50)
        np.testing.assert_allclose(new.derivatives_at(before), plan.derivatives_at(before), atol=1e-12)


def test_set_goal_checks_the_goal_as_the_scenarios(hoist_over):
    from drake_crane.errors import UserInputError

    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, prepare=False)
    with pytest.raises(UserInputError, match="inside box 'wall'"):
        replanner.set_goal([0.24, 0.3, -0.6], 1.0)
    assert replanner.scenario.goal == scenario.goal


@pytest.mark.slow
def test_replans_after_set_goal_end_at_rest_at_the_new_goal_and_pass_the_recheck(hoist_over):
    """After ``set_goal`` the replans plan to the new goal (the re-check checks it), even near
    the old plan's end."""
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(period=0.1, budget=math.inf))
    goal = [0.40, 0.35, -0.55]
    replanner.set_goal(goal, 1.5)
    assert replanner.scenario.goal == goal
    result = replanner.replan(plan_state(scenario, plan, 1.6), 1.6)
    assert result.replanned, result.reason
    end = result.plan.derivatives_at(np.array([result.plan.duration]))[0]
    np.testing.assert_allclose(end[:, 0], goal, atol=1e-6)
    from drake_crane.planning.mesh import Trajectory

    new = result.plan
    report = replanner.check(Trajectory(new.t, new.flat, new.snap), plan_state(scenario, plan, 1.6), len(new.snap))
    assert report.passed and report.worst("rest_goal").ok


def test_a_replan_with_headroom_leaves_the_pi_force_after_its_ramp(hoist_over):
    """``ReplanOptions.headroom``: from a state on the time-optimal plan (at a force limit) the
    replan still succeeds (no headroom at its start), and from the end of the ramp on its
    forces, evaluated densely by the flat map, stay ``headroom`` inside the limits (to the
    tolerance of the force rows between their samples)."""
    scenario, plan = hoist_over
    headroom, ramp = 0.5, 0.3
    replanner = Replanner(scenario, plan, ReplanOptions(budget=30.0, max_iter=300, headroom=headroom,
                                                        headroom_ramp=ramp), prepare=False)
    t = 0.5
    result = replanner.replan(plan_state(scenario, plan, t), t)
    assert result.replanned, result.reason
    new = result.plan
    laws = friction_laws(scenario, new.model)
    tau = np.linspace(ramp + 0.05, new.duration, 400)
    forces = flat_map(scenario.crane, laws, new.derivatives_at(tau)).forces
    lower, upper = scenario.limits.force_bounds()
    slack = np.minimum(upper - forces, forces - lower)
    assert slack.min() > headroom - 0.05, slack.min()


def rope_tension(scenario, plan: Plan, times) -> np.ndarray:
    """The rope tension [N] of ``plan`` at ``times`` [s] (its flat map)."""
    laws = friction_laws(scenario, plan.model)
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.asarray(times, float))).tension


@pytest.mark.parametrize("continuity", ["tension", "force"])
def test_a_replan_with_continuity_starts_with_the_tension_of_the_plan_in_effect(hoist_over, continuity):
    """``ReplanOptions.continuity``: from a moving state off the plan (swinging faster than
    planned) the new plan starts at that state (1e-6), with the rope tension (1e-6 N) and its
    rate of the plan in effect at that instant, and passes its re-check (it is used)."""
    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(budget=30.0, max_iter=300, continuity=continuity),
                          prepare=False)
    t = 0.5
    state = plan_state(scenario, plan, t)
    state[7] += 0.05
    result = replanner.replan(state, t)
    assert result.replanned and result.status == "replanned", result.reason
    new = result.plan
    np.testing.assert_allclose(plan_state(scenario, new, 0.0), state, atol=1e-6)
    assert rope_tension(scenario, new, [0.0])[0] == pytest.approx(rope_tension(scenario, plan, [t])[0], abs=1e-6)
    h = 1e-4  # the rates by differences: one-sided (second order) on the new plan, central on the old
    ours = rope_tension(scenario, new, [0.0, h, 2 * h])
    theirs = rope_tension(scenario, plan, [t - h, t + h])
    assert (4 * ours[1] - 3 * ours[0] - ours[2]) / (2 * h) == pytest.approx((theirs[1] - theirs[0]) / (2 * h),
                                                                           abs=1e-4)


def test_force_continuous_replans_from_the_plan_continue_its_feedforward(hoist_over):
    """``continuity="force"`` from the state the plan passes, twice (the second from the first
    replan's own state a period later, as in the closed loop): the feedforward force of each
    new plan at its start is the plan's in effect at that instant (no jump at the switch,
    1e-5 N), and each passes its re-check."""
    from drake_crane.simulation.feedforward import exact_feedforward

    scenario, plan = hoist_over
    replanner = Replanner(scenario, plan, ReplanOptions(budget=30.0, max_iter=300, continuity="force"),
                          prepare=False)
    laws = friction_laws(scenario, plan.model)
    old, local = plan, 0.5
    for t in (0.5, 0.6):
        result = replanner.replan(knot_state(scenario, laws, old, local), t)
        assert result.replanned, result.reason
        _, before = exact_feedforward(old, scenario.crane, scenario, np.array([local]))
        _, after = exact_feedforward(result.plan, scenario.crane, scenario, np.array([0.0]))
        np.testing.assert_allclose(after, before, atol=1e-5)
        old, local = result.plan, 0.1


def test_an_unknown_continuity_is_refused():
    with pytest.raises(ValueError, match="continuity must be one of state, tension, force"):
        ReplanOptions(continuity="torque")
