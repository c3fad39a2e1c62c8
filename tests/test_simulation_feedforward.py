"""Feedforward source: reproduces the plan's reference and forces; piece per knot interval;
holds after the end."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation.feedforward import FeedforwardSource, exact_feedforward
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")


@pytest.fixture(scope="module", params=["CM", "NFM"])
def plan(request):
    return make_plan(SCENARIO, duration=4.0, dt=0.01, model=request.param, lift=0.3)


@pytest.fixture(scope="module")
def source(plan):
    return FeedforwardSource(plan, SCENARIO)


def test_reproduces_the_plan_at_the_knots(plan, source):
    values = np.array([source.values(t) for t in plan.t[:-1]])  # right-continuous
    np.testing.assert_allclose(values[:, :3], plan.states[:-1, [0, 2, 4]], atol=1e-12)
    np.testing.assert_allclose(values[:, 3:], plan.forces[:-1], atol=1e-9)


def test_matches_the_exact_flat_map_between_knots(plan, source):
    times = np.random.default_rng(0).uniform(0.0, plan.duration, 400)
    reference, forces = exact_feedforward(plan, SCENARIO.crane, SCENARIO, times)
    values = np.array([source.values(t) for t in times])
    np.testing.assert_allclose(values[:, :3], reference, atol=1e-10)
    np.testing.assert_allclose(values[:, 3:], forces, atol=1e-8)


def test_a_piece_is_evaluated_up_to_its_own_end(plan, source):
    """At knot t_k the source on piece k-1 gives the left limit, on piece k the right one:
    u_ff jumps there (piecewise-constant snap), and the runner switches exactly at t_k."""
    k = len(plan.t) // 2
    t_k = plan.t[k]
    left, right = source.values(t_k, k - 1)[3:], source.values(t_k, k)[3:]
    _, exact_left = exact_feedforward(plan, SCENARIO.crane, SCENARIO, np.array([t_k - 1e-12]))
    np.testing.assert_allclose(left, exact_left[0], atol=1e-8)
    np.testing.assert_allclose(right, plan.forces[k], atol=1e-9)
    assert np.abs(left - right).max() > 1e-9  # a real jump


def test_output_ports_follow_the_segment_state_and_hold_after_the_end(plan, source):
    ctx = source.CreateDefaultContext()
    t = 1.234
    source.SetSegment(ctx, source.segment_at(t))
    ctx.SetTime(t)
    np.testing.assert_allclose(source.GetOutputPort("reference").Eval(ctx), source.values(t)[:3])
    np.testing.assert_allclose(source.GetOutputPort("feedforward").Eval(ctx), source.values(t)[3:])
    goal = np.asarray(SCENARIO.goal)
    hold = [0.0, 0.0, -SCENARIO.crane.mass_payload * SCENARIO.crane.gravity]
    assert source.segment_at(plan.duration) == source.hold_segment
    source.SetSegment(ctx, source.hold_segment)
    for t in (plan.duration, plan.duration + 0.5, plan.duration + 100.0):
        ctx.SetTime(t)
        np.testing.assert_allclose(source.GetOutputPort("reference").Eval(ctx), [goal[0], goal[1], -goal[2]],
                                   atol=1e-12)
        np.testing.assert_allclose(source.GetOutputPort("feedforward").Eval(ctx), hold, atol=1e-12)


def test_drake_outputs_equal_the_pieces_on_their_whole_interval(plan, source):
    """The C++ path (two TrajectorySources + PortSwitch) gives piece k on all of
    [t_k, t_k+1], both ends included, for even and odd k."""
    ctx = source.CreateDefaultContext()
    for k in (0, 1, 7, 100, len(plan.t) - 3, len(plan.t) - 2):
        source.SetSegment(ctx, k)
        for t in np.linspace(plan.t[k], plan.t[k + 1], 5):
            ctx.SetTime(t)
            out = np.concatenate([source.GetOutputPort("reference").Eval(ctx),
                                  source.GetOutputPort("feedforward").Eval(ctx)])
            np.testing.assert_allclose(out, source.values(t, k), atol=1e-11, rtol=1e-11)
