"""The optional payload workspace bounds ``limits.payload_x/y/z`` (docs/FORMAT.md): where the
payload may go, e.g. a real cell's walls. Loaded and validated naming the field; they cut the
reachability check's and the guess's hanging workspace, bound the NLP's knot positions and are
checked densely by the re-check.

Independent evidence: a wall that leaves a way only beyond the bound (the reachability's
"no path" names the bound), the NLP's variable bounds read from the program IPOPT is given,
and a straight-line plan whose payload leaves a bound checked against its own samples.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from drake_crane.errors import PlanningFailed, ScenarioError
from drake_crane.friction import friction_laws
from drake_crane.planning.mesh import Mesh
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.program_arrays import ProgramArrays
from drake_crane.planning.reachability import check_reachability, require_path
from drake_crane.planning.recheck import dense_samples, recheck
from drake_crane.scenario import builtin_path, load_scenario, scenario_from_text, scenario_to_text
from crane_test_data import make_plan

THREE = builtin_path("three_obstacles").read_text()


def with_limits(text: str, extra: str) -> str:
    """``text`` with the lines ``extra`` added to its limits (after force_hoist)."""
    out = re.sub(r"^(  force_hoist:.*\n)", lambda m: m.group(1) + extra, text, count=1, flags=re.M)
    assert out != text
    return out


def test_bounds_load_and_are_written_only_when_given():
    fenced = load_scenario("hoist_over")  # its full-width wall: the cell's side walls bound y
    assert fenced.limits.payload_y == [0.0, 0.6] and fenced.limits.payload_x is None
    lower, upper = fenced.limits.payload_bounds()
    assert list(lower) == [-np.inf, 0.0, -np.inf] and list(upper) == [np.inf, 0.6, np.inf]
    three = load_scenario("three_obstacles")
    assert (three.limits.payload_x, three.limits.payload_y, three.limits.payload_z) == (None, None, None)
    written = scenario_to_text(dataclasses.replace(three, name="copy"))  # fields written out
    assert "payload_" not in written and scenario_from_text(written).limits == three.limits
    again = scenario_to_text(dataclasses.replace(fenced, name="copy"))
    assert scenario_from_text(again).limits == fenced.limits


@pytest.mark.parametrize("line, field, words", [
    ("  payload_x: [0.4, 0.1]\n", "limits.payload_x", "greater than max"),
    ("  payload_x: [0.1]\n", "limits.payload_x", "must have 2 numbers"),
    ("  payload_z: [-0.9, 1.0e+9]\n", "limits.payload_z", "outside the range"),
    ("  payload_y: [.nan, 0.6]\n", "limits.payload_y", "finite"),
    ("  payload_y: fence\n", "limits.payload_y", "a list of numbers"),
    ("  payload_x: [0.6, 0.9]\n", "limits.payload_x", "no room for the payload hanging"),
    ("  payload_x: [0.1, 0.5]\n", "start", "outside the payload workspace limits.payload_x"),
    ("  payload_y: [0.0, 0.5]\n", "goal", "outside the payload workspace limits.payload_y"),
])
def test_bad_bounds_are_refused_naming_the_field(line, field, words):
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(with_limits(THREE, line), source="case.yaml")
    assert info.value.field == field and words in str(info.value), str(info.value)


def test_a_null_bound_is_no_bound():
    s = scenario_from_text(with_limits(THREE, "  payload_z: null\n"))
    assert s.limits.payload_z is None


# A wall across y 0..0.4 too tall to pass over (the rope would cross it): the only way runs at
# y > 0.41, which payload_y [0, 0.4] closes.
BLOCKED = """name: blocked
crane: {gravity: 9.81, mass_rail: 2.2, mass_trolley: 1.155, mass_payload: 0.5, inertia_x: 1.0,
  inertia_y: 0.6, inertia_hoist: 0.4, friction: {x: {viscous_pos: 12.0, viscous_neg: 10.0,
  dry_pos: [1, 0, 0, 0, 0], dry_neg: [1, 0, 0, 0, 0]}, y: {viscous_pos: 8.0, viscous_neg: 9.0,
  dry_pos: [1, 0, 0, 0, 0], dry_neg: [1, 0, 0, 0, 0]}, hoist: {viscous: 6.0, dry: 1.0}}}
limits:
  trolley_x: [0.0, 0.5]
  trolley_y: [0.0, 0.6]
  rope_length: [0.15, 0.70]
  force_x: [-8.0, 8.0]
  force_y: [-5.0, 5.0]
  force_hoist: [-7.5, -2.0]
start: [0.05, 0.2, -0.6]
goal: [0.45, 0.2, -0.6]
obstacles:
  - {name: wall, x: [0.2, 0.28], y: [0.0, 0.4], z: [-0.75, -0.05]}
"""


def test_reachability_and_the_guess_box_respect_the_bound():
    free = scenario_from_text(BLOCKED)
    assert check_reachability(free).reachable
    fenced = scenario_from_text(with_limits(BLOCKED, "  payload_y: [0.0, 0.4]\n"))
    assert fenced.limits.hanging_workspace()[1].tolist() == [0.0, 0.4]
    result = check_reachability(fenced)
    assert not result.reachable
    assert any("limits.payload_y" in text for text in result.closing), result.closing
    with pytest.raises(PlanningFailed):
        require_path(fenced)


def test_the_nlp_bounds_the_inner_knots_positions():
    s = load_scenario("hoist_over")
    N, T = 20, 3.0
    problem = TrajectoryProblem(s, friction_laws(s, "CM"), Mesh(N, T), v_eps=1e-3,
                                scales=np.array([0.3, 0.3, 1.0, 10.0, 100.0]))
    arrays = ProgramArrays(problem)
    sy = problem.sy
    for k in range(1, N):
        y_index = problem.prog.FindDecisionVariableIndex(problem.vy[k][4])  # payload y at knot k
        x_index = problem.prog.FindDecisionVariableIndex(problem.vy[k][0])
        assert arrays.lower[y_index] * sy[4] == pytest.approx(0.0, abs=1e-15)
        assert arrays.upper[y_index] * sy[4] == pytest.approx(0.6, rel=1e-12)
        assert arrays.lower[x_index] == -np.inf and arrays.upper[x_index] == np.inf  # no payload_x


def test_the_recheck_checks_the_bounds_between_knots():
    base = scenario_from_text(THREE)
    plan = make_plan(base, duration=3.0, dt=0.02, lift=0.2)  # lifted 0.2 m on the way
    fenced = scenario_from_text(with_limits(THREE, "  payload_z: [-0.6, -0.4]\n"))
    report = recheck(fenced, "CM", plan.t, plan.flat, plan.snap)
    row = report.worst("payload_z")
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap)
    assert not row.ok and row.value == pytest.approx(float(d[..., 2, 0].max()), rel=1e-12)
    assert row.violation == pytest.approx(row.value + 0.4, rel=1e-12)
    assert "payload_z" not in [c.name for c in recheck(base, "CM", plan.t, plan.flat, plan.snap).checks]
