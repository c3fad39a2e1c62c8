"""Obstacle shapes beyond the box: the vertical cylinder in the scenario format, its
distances against independent formulas, the complete reachability check's "no path", a
cylinder layout planned, re-checked and simulated; and a sphere registered by the test
alone (tests/sphere_shape.py) planning a small layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sphere_shape
from layouts import cylinder_layouts

from drake_crane import shapes
from drake_crane.errors import PlanningFailed, ScenarioError
from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario, scenario_from_text, scenario_to_text
from drake_crane.shapes import cylinder
from drake_crane.simulation import simulate_plan

PRM = np.array([0.25, 0.30, 0.04, -0.75, -0.10])


def with_obstacles(text: str, start=None) -> str:
    base = scenario_to_text(load_scenario("three_obstacles"))
    head = base[:base.index("obstacles:")]
    if start is not None:
        head = head.replace("start: [0.05, 0.05, -0.45]", f"start: {start}")
    return head + text + "\nplanner:\n  dt: 0.01\n  snap_weight: 0.001\n  safety_margin: 0.01\n  rope_points: 10\n"


COLUMN = """obstacles:
  - name: column
    shape: cylinder
    center: [0.25, 0.30]
    radius: 0.04
    z: [-0.75, -0.10]
"""


def test_cylinder_in_the_scenario_format():
    s = scenario_from_text(with_obstacles(COLUMN))
    (c,) = s.obstacles
    assert isinstance(c, shapes.Cylinder) and c.center == [0.25, 0.30] and c.radius == 0.04
    assert scenario_from_text(scenario_to_text(s)) == s


@pytest.mark.parametrize("change, field, words", [
    ("    radius: 0.04\n", "obstacles[0].radius", "missing required field"),
    ("    radius: 0.04\n", "obstacles[0] (column).radius", None),
    ("    center: [0.25, 0.30]\n", "obstacles[0].x", "unknown field"),
    ("    shape: cylinder\n", "obstacles[0].shape", "unknown shape"),
])
def test_cylinder_entry_errors_name_the_field(change, field, words):
    replacement = {"missing required field": "",
                   None: "    radius: -0.01\n",
                   "unknown field": "    center: [0.25, 0.30]\n    x: [0.0, 0.1]\n",
                   "unknown shape": "    shape: cone\n"}[words]
    with pytest.raises(ScenarioError) as e:
        scenario_from_text(with_obstacles(COLUMN.replace(change, replacement)))
    assert field.split(":")[0] in str(e.value)
    assert (words or "must be a positive") in str(e.value)


@pytest.mark.parametrize("change, replacement, field", [
    ("    center: [0.25, 0.30]\n", "    center: [2000.0, 0.30]\n", "obstacles[0] (column).center"),
    ("    radius: 0.04\n", "    radius: 1.0e+4\n", "obstacles[0] (column).radius"),
    ("    z: [-0.75, -0.10]\n", "    z: [-1.0e+9, -0.10]\n", "obstacles[0] (column).z"),
])
def test_cylinder_numbers_have_the_obstacle_range(change, replacement, field):
    # The scenario ranges (docs/FORMAT.md, "Ranges") cover every shape's numbers, as a box's faces.
    with pytest.raises(ScenarioError) as e:
        scenario_from_text(with_obstacles(COLUMN.replace(change, replacement)))
    assert e.value.field == field and "outside the range [-1000, 1000] m" in str(e.value), str(e.value)


@pytest.mark.parametrize("start, what", [("[0.25, 0.31, -0.45]", "inside cylinder 'column'"),
                                         ("[0.25, 0.345, -0.45]", "mm from cylinder 'column'")])
def test_start_in_or_near_a_cylinder_is_refused(start, what):
    with pytest.raises(ScenarioError) as e:
        scenario_from_text(with_obstacles(COLUMN, start=start))
    assert "start" in str(e.value) and what in str(e.value)


def test_cylinder_distances_against_independent_formulas():
    rng = np.random.default_rng(3)
    p = rng.uniform([0.0, 0.0, -1.0], [0.5, 0.6, 0.1], (3000, 3))
    radial = np.hypot(p[:, 0] - 0.25, p[:, 1] - 0.30)
    # The closest point: the radius clipped, the height clipped (distance to it).
    q = np.column_stack([0.25 + (p[:, 0] - 0.25) * np.minimum(1, 0.04 / radial),
                         0.30 + (p[:, 1] - 0.30) * np.minimum(1, 0.04 / radial), np.clip(p[:, 2], -0.75, -0.10)])
    np.testing.assert_allclose(cylinder.point_distance(p, PRM), np.linalg.norm(p - q, axis=1), atol=1e-15)
    inside = (radial < 0.04) & (p[:, 2] > -0.75) & (p[:, 2] < -0.10)
    depth = np.minimum(0.04 - radial, np.minimum(p[:, 2] + 0.75, -0.10 - p[:, 2]))
    signed = cylinder.signed_distance(p, PRM)
    assert inside.sum() > 10 and np.all(signed[inside] < 0)
    np.testing.assert_allclose(signed[inside], -depth[inside], atol=1e-15)
    n = np.empty(3)
    for k in range(300):  # the compiled forms agree with numpy
        assert cylinder.nb_point(p[k].copy(), PRM, n) == pytest.approx(cylinder.point_distance(p[k], PRM), abs=1e-15)
        assert cylinder.nb_signed(*p[k], PRM) == pytest.approx(signed[k], abs=1e-15)
    a, b = p[:200], p[200:400]
    d, _ = cylinder.segment_distance(a, b, PRM)
    s = np.linspace(0, 1, 20001)[:, None, None]
    brute = cylinder.point_distance(a + s * (b - a), PRM).min(axis=0)
    assert np.all(d <= brute + 1e-12) and np.all(brute - d < 1e-6)
    for k in range(200):
        assert cylinder.nb_segment(a[k].copy(), b[k].copy(), PRM)[0] == pytest.approx(d[k], abs=1e-9)


def test_a_gate_a_cylinder_closes_is_no_path():
    """Two posts 1.5 cm apart, where the rope and payload need twice the 1 cm margin: the
    complete reachability check says "no path" before any RRT* or solve."""
    scenario = cylinder_layouts()["gate 1.5 cm (closed)"]()
    with pytest.raises(PlanningFailed) as e:
        plan_trajectory(scenario, "CM", progress=None)
    assert "no collision-free payload path" in str(e.value)
    assert "post_lower and post_upper leave a 15.0 mm gap" in str(e.value)


def check_plan_clear(scenario, result):
    """A successful, re-checked plan whose simulation on the nominal crane is collision-free
    (metrics) with the payload and 50 rope points outside every obstacle on every sample."""
    assert result.success and result.recheck.passed
    sim = simulate_plan(scenario, result.plan)
    assert not sim.metrics["collisions"]["any"]
    trolley = np.column_stack([sim.states[:, 0], sim.states[:, 2], np.zeros(len(sim.t))])
    for obstacle in scenario.obstacles:
        d, _ = shapes.segment_distance(obstacle, trolley, sim.payload)
        assert d.min() > 0.0


def test_tank_layout_plans_rechecks_and_simulates_clear():
    scenario = cylinder_layouts()["tank"]()
    result = plan_trajectory(scenario, "CM", progress=None)
    check_plan_clear(scenario, result)
    # The plan goes around the tank: its closest approach is about the margin.
    assert result.recheck.worst("clearance[tank]").ok


@pytest.mark.slow
@pytest.mark.parametrize("name", ["columns", "gate 6 cm", "silo (hoist_over)"])
def test_cylinder_layouts_plan_recheck_and_simulate_clear(name):
    scenario = cylinder_layouts()[name]()
    check_plan_clear(scenario, plan_trajectory(scenario, "CM", progress=None))


def test_a_sphere_registered_by_the_test_plans_around_it():
    """A third shape, one module in tests/ and one register call: loaded from YAML, validated,
    planned around (guess, reachability, NLP rows and Hessian, re-check) and simulated clear."""
    shapes.register(sphere_shape)
    try:
        ball = "obstacles:\n  - name: ball\n    shape: sphere\n    center: [0.25, 0.30, -0.45]\n    radius: 0.08\n"
        scenario = dataclasses.replace(scenario_from_text(with_obstacles(ball)), start=[0.05, 0.30, -0.45],
                                       goal=[0.45, 0.30, -0.45])
        assert isinstance(scenario.obstacles[0], sphere_shape.Sphere)
        with pytest.raises(ScenarioError, match="inside sphere 'ball'"):
            scenario_from_text(with_obstacles(ball, start="[0.25, 0.30, -0.45]"))
        check_plan_clear(scenario, plan_trajectory(scenario, "CM", progress=None))
    finally:
        shapes.unregister(sphere_shape.NAME)
