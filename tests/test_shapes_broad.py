"""The broad phase (drake_crane.shapes.broad): the grid of RRT*'s check, the lower bounds the
re-check, the guess and the metrics prune with, and a plan among many far obstacles whose
rows cover only the near ones."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drake_crane import shapes
from drake_crane.planning import plan_trajectory
from drake_crane.planning.guess_path import _clearance_kernel, hanging_clearance
from drake_crane.planning.recheck import recheck
from drake_crane.scenario import Box, load_scenario
from drake_crane.shapes.broad import Grid, lower_bounds, rope_boxes
from drake_crane.simulation.metrics import _rope_min_signed_distance, box_clearances


def far_boxes(n: int, seed: int = 0) -> list[Box]:
    """``n`` small boxes (4 mm x 1 cm x 1 cm) in the corner x > 0.44 m, y < 0.06 m."""
    lo = np.random.default_rng(seed).uniform([0.44, 0.0, -0.74], [0.496, 0.05, -0.67], (n, 3))
    return [Box(name=f"far_{k}", x=[p[0], p[0] + 0.004], y=[p[1], p[1] + 0.01], z=[p[2], p[2] + 0.01])
            for k, p in enumerate(lo.tolist())]


def cluttered(n: int = 40):
    s = load_scenario("hoist_over")
    return dataclasses.replace(s, obstacles=[*s.obstacles, *far_boxes(n)])


def test_grid_check_is_exact_below_its_reach():
    """RRT*'s compiled check through the grid gives the floats of the check over every
    obstacle wherever the clearance is below the grid's reach, and at least the reach
    elsewhere (the same verdicts); both are the numpy clearance."""
    s = dataclasses.replace(load_scenario("three_obstacles"), obstacles=[
        *load_scenario("three_obstacles").obstacles, *far_boxes(30),
        shapes.Cylinder(name="c", center=[0.25, 0.5], radius=0.03, z=[-0.7, -0.2])])
    t = shapes.obstacle_table(s.obstacles)
    reach = 0.03
    grid = Grid.build(s.obstacles, s.limits.trolley_x, s.limits.trolley_y, reach).arrays()
    everything = Grid.build(s.obstacles, s.limits.trolley_x, s.limits.trolley_y, 10.0).arrays()
    p = np.random.default_rng(1).uniform([0.0, 0.0, -0.75], [0.5, 0.6, -0.15], (3000, 3))
    for payload_only in (False, True):
        exact = np.array([_clearance_kernel(t.kind, t.prm, t.hanging, everything, *q, payload_only) for q in p])
        np.testing.assert_allclose(exact, hanging_clearance(s, p, payload_only), rtol=0, atol=1e-14)
        got = np.array([_clearance_kernel(t.kind, t.prm, t.hanging, grid, *q, payload_only) for q in p])
        below = exact < reach
        assert below.sum() > 100 and np.array_equal(got[below], exact[below])
        assert np.all(got[~below] >= reach)


def test_rope_boxes_bound_each_chunk_of_samples():
    """Each box is the bounds of its chunk's trolley and payload points (chunk + 1 samples, the
    last shared with the next chunk; the last chunk ends with the samples), for any count."""
    rng = np.random.default_rng(3)
    for m in (1, 2, 8, 9, 10, 17, 100, 257):
        for chunk in (1, 3, 8):
            trolley, payload = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
            lo, hi = rope_boxes(trolley, payload, chunk)
            starts = range(0, max(m - 1, 1), chunk)
            assert lo.shape == hi.shape == (len(starts), 3)
            for c, s in enumerate(starts):
                pts = np.vstack([trolley[s:s + chunk + 1], payload[s:s + chunk + 1]])
                assert np.array_equal(lo[c], pts.min(axis=0)) and np.array_equal(hi[c], pts.max(axis=0))


def test_lower_bounds_are_below_the_distances():
    s = cluttered(200)
    rng = np.random.default_rng(2)
    trolley = np.column_stack([rng.uniform(0, 0.5, 300), rng.uniform(0, 0.6, 300), np.zeros(300)]).cumsum(0) % 0.5
    payload = trolley + [0.0, 0.0, -0.5]
    bound = lower_bounds(s.obstacles, *rope_boxes(trolley, payload))
    for k, o in enumerate(s.obstacles):
        assert bound[k] <= shapes.segment_distance(o, trolley, payload)[0].min() + 1e-12


def test_recheck_gives_far_obstacles_one_row():
    s = cluttered(40)
    plan = plan_trajectory(load_scenario("hoist_over"), "CM", progress=None).plan
    report = recheck(s, "CM", plan.t, plan.flat, plan.snap)
    names = [c.name for c in report.checks if c.name.startswith("clearance")]
    assert names == ["clearance[far obstacles (40)]", "clearance[wall]"] and report.passed
    far = report.worst("clearance[far obstacles (40)]")
    assert far.value > 0.2  # the corner is at least 20 cm from the rope


def test_metrics_keep_exact_summaries_with_pruned_chunks():
    s = cluttered(60)
    rng = np.random.default_rng(4)
    m = 500
    states = np.zeros((m, 10))
    states[:, 0] = np.linspace(0.05, 0.45, m)
    states[:, 2] = 0.30 + 0.02 * np.sin(np.linspace(0, 6, m))
    payload = np.column_stack([states[:, 0], states[:, 2], rng.uniform(-0.7, -0.5, m)])
    trolley = np.column_stack([states[:, 0], states[:, 2], np.zeros(m)])
    t = shapes.obstacle_table(s.obstacles)
    w = np.linspace(0, 1, 50)
    for k, (_, _, rope) in enumerate(box_clearances(s, states, payload)):
        exact = _rope_min_signed_distance(trolley, payload, w, int(t.kind[k]), t.prm[k], t.signed)
        assert np.min(rope) == np.min(exact)
        assert np.array_equal(rope < 0, exact < 0) and np.all(rope <= exact)


def test_plan_among_far_obstacles_has_rows_for_the_near_ones():
    s = cluttered(200)
    result = plan_trajectory(s, "CM", progress=None)
    assert result.success and result.recheck.passed
    alone = plan_trajectory(load_scenario("hoist_over"), "CM", progress=None)
    assert result.plan.duration == pytest.approx(alone.plan.duration, rel=1e-9)
