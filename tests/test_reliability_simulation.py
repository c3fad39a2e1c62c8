"""Reliability: the simulator survives the whole friction-variation range, reports
collisions instead of hiding them, and is deterministic.

Default run: on both shared scenarios, a straight-line rest-to-rest test plan (it runs
through the walls on purpose) made with each friction model is simulated at the two ends of
the range (2 % and 150 %): no exception, finite results, and the collisions the metrics
report agree with an independent inside-the-box count. Slow run (``pytest -m slow``): the
planner's own plans (both scenarios x CM/SM/NFM) over 6 levels x 2 seeds across 2 %..150 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.shapes import box as box_shape
from drake_crane.files import load_simulation, save_plan
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.uncertainty import dry_profiles, simulator_friction

from crane_test_data import make_plan

SCENARIOS = ("three_obstacles", "hoist_over")
MODELS = ("CM", "SM", "NFM")


def payload_inside_count(scenario, payload: np.ndarray) -> int:
    """Samples with the payload strictly inside some box (independent of metrics.py)."""
    inside = np.zeros(len(payload), bool)
    for box in scenario.obstacles:
        lo = np.array([box.x[0], box.y[0], box.z[0]])
        hi = np.array([box.x[1], box.y[1], box.z[1]])
        inside |= np.all((payload > lo) & (payload < hi), axis=1)
    return int(inside.sum())


def rope_hits(scenario, states: np.ndarray, payload: np.ndarray) -> int:
    trolley = np.stack([states[:, 0], states[:, 2], np.zeros(len(states))], axis=1)
    hit = np.zeros(len(states), bool)
    for box in scenario.obstacles:
        d, _ = box_shape.segment_distance(trolley, payload, box_shape.params(box))
        hit |= np.asarray(d) <= 1e-9  # (unsigned distance: zero inside, up to round-off)
    return int(hit.sum())


def check_survived(scenario, plan, sim) -> None:
    for key in ("t", "states", "forces", "payload"):
        assert np.all(np.isfinite(getattr(sim, key))), key
    assert sim.t[-1] >= plan.duration
    lo, hi = scenario.limits.force_bounds()
    assert np.all(sim.forces >= lo - 1e-9) and np.all(sim.forces <= hi + 1e-9)  # saturated
    col = sim.metrics["collisions"]
    n_payload = payload_inside_count(scenario, sim.payload)
    assert col["payload"]["samples"] == n_payload
    assert col["any"] == bool(col["payload"]["samples"] or col["rope"]["samples"])
    if rope_hits(scenario, sim.states, sim.payload) > 0:
        assert col["any"], "the rope went through a box and no collision was reported"


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("model", MODELS)
def test_straight_plan_through_the_walls_survives_the_range_and_collides(name, model):
    scenario = load_scenario(name)
    plan = make_plan(scenario, duration=2.5, dt=0.02, model=model)  # straight through the walls
    for variation, seed in ((0.02, 1), (1.5, 2)):
        sim = simulate_plan(scenario, plan, friction_variation=variation, seed=seed)
        check_survived(scenario, plan, sim)
        assert sim.metrics["collisions"]["any"], (name, model, variation)  # reported, not hidden
        assert sim.metrics["collisions"]["payload"]["samples"] > 0


def test_simulate_command_reports_collisions(tmp_path, capsys):
    scenario = load_scenario("three_obstacles")
    plan = save_plan(tmp_path / "straight.npz", make_plan(scenario, duration=2.5, dt=0.02))
    out = tmp_path / "sim.npz"
    rc = main(["simulate", "three_obstacles", str(plan), "-o", str(out), "--friction-variation", "0.02",
               "--seed", "4"])
    stdout = capsys.readouterr().out
    assert rc == 0
    sim = load_simulation(out)
    n = sim.metrics["collisions"]["payload"]["samples"]
    assert n > 0 and n == payload_inside_count(scenario, sim.payload)
    assert f"collisions      payload {n} samples" in stdout


def test_simulation_is_deterministic():
    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=2.5, dt=0.02, model="NFM")
    a = simulate_plan(scenario, plan, friction_variation=0.8, seed=11)
    b = simulate_plan(scenario, plan, friction_variation=0.8, seed=11)
    for key in ("t", "states", "forces", "payload"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    for key in ("u_ff", "u_fb", "friction", "modes", "switch_events"):
        assert np.array_equal(a.extras[key], b.extras[key]), key
    strip = lambda m: {k: v for k, v in m.items() if k != "solver"}  # noqa: E731 (wall time)
    assert strip(a.metrics) == strip(b.metrics)
    # Another seed is another friction draw (so the seed really is what makes it repeatable).
    pa = dry_profiles(simulator_friction(scenario, 0.8, 11), scenario)
    pc = dry_profiles(simulator_friction(scenario, 0.8, 12), scenario)
    assert any(not np.array_equal(np.asarray(pa[k]), np.asarray(pc[k])) for k in pa
               if isinstance(pa[k], np.ndarray))


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("model", MODELS)
def test_planned_plans_survive_the_full_range(name, model):
    from drake_crane.planning import plan_trajectory

    scenario = load_scenario(name)
    result = plan_trajectory(scenario, model, seed=0, progress=None)
    assert result.success, result.summary()
    plan = result.plan
    for variation in np.linspace(0.02, 1.5, 6):
        for seed in (0, 1):
            sim = simulate_plan(scenario, plan, friction_variation=float(variation), seed=seed)
            check_survived(scenario, plan, sim)


def rope_inside_count(scenario, states: np.ndarray, payload: np.ndarray, points: int = 50) -> int:
    """Samples with one of ``points`` equidistant rope points (trolley to payload, both
    included) strictly inside some box: the metric's definition, counted here by plain
    comparisons (independent of metrics.py)."""
    trolley = np.stack([states[:, 0], states[:, 2], np.zeros(len(states))], axis=1)
    s = np.linspace(0.0, 1.0, points)[None, :, None]
    rope = trolley[:, None, :] + s * (payload - trolley)[:, None, :]
    inside = np.zeros(len(states), bool)
    for box in scenario.obstacles:
        lo = np.array([box.x[0], box.y[0], box.z[0]])
        hi = np.array([box.x[1], box.y[1], box.z[1]])
        inside |= np.any(np.all((rope > lo) & (rope < hi), axis=2), axis=1)
    return int(inside.sum())


def test_rope_only_collision_is_reported():
    """A straight plan under a hanging beam: the payload passes below it and never touches it,
    the rope runs through it. The run must report a collision, by the rope alone, with the
    sample count of an independent rope-point count."""
    from drake_crane.scenario import scenario_from_text
    from test_planning_solve import ROPE_LAYOUT

    scenario = scenario_from_text(ROPE_LAYOUT)
    plan = make_plan(scenario, duration=3.0, dt=0.02)
    sim = simulate_plan(scenario, plan)
    col = sim.metrics["collisions"]
    assert payload_inside_count(scenario, sim.payload) == 0 and col["payload"]["samples"] == 0
    n_rope = rope_inside_count(scenario, sim.states, sim.payload)
    assert n_rope > 10  # the rope crosses the 8 cm beam (measured: 32 samples)
    assert col["rope"]["samples"] == n_rope == col["boxes"]["beam"]["rope"]["samples"]
    # The exact segment-box test agrees up to grazing samples between the 50 rope points.
    assert abs(rope_hits(scenario, sim.states, sim.payload) - n_rope) <= 2
    assert col["any"] and col["rope"]["max_depth"] > 0.01
