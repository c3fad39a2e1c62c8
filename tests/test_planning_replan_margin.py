"""Replans from a crane state within the safety margin of an obstacle
(``ReplanOptions.margin_ramp``): the replan takes the crane back out, its clearance bound ramped
from the start's clearance up to the margin, checked densely and independently; a state inside
the obstacle, or one that runs into it whatever the forces do, is still refused; a start
outside the margin builds the default NLP."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.files import Plan
from drake_crane.flatness import flat_map, state_to_flat
from drake_crane.friction import friction_laws
from drake_crane.planning.evaluator import PathSpec
from drake_crane.planning.mesh import Mesh, Trajectory
from drake_crane.planning.precheck import start_state_violations
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.planning.recheck import recheck
from drake_crane.planning.replanner import SCALES, Replanner, ReplanOptions
from drake_crane.scenario import load_scenario
from drake_crane.shapes import segment_distance


def rope_clearance(scenario, plan: Plan, times) -> np.ndarray:
    """The rope segment's (trolley -> payload) clearance [m] from the first obstacle along
    ``plan`` at ``times`` [s]: its flat map's trolley and payload, exact segment distance."""
    laws = friction_laws(scenario, plan.model)
    d = plan.derivatives_at(np.asarray(times, float))
    st = flat_map(scenario.crane, laws, d).state
    trolley = np.stack([st[:, 0], st[:, 2], np.zeros(len(st))], axis=-1)
    return segment_distance(scenario.obstacles[0], trolley, d[:, :, 0])[0]


def state_clearance(scenario, state: np.ndarray) -> float:
    """The clearance [m] of the rope of a crane ``state`` (10,) from the first obstacle."""
    trolley = np.array([state[0], state[2], 0.0])
    payload = state_to_flat(state)[:, 0]
    return float(segment_distance(scenario.obstacles[0], trolley[None], payload[None])[0][0])


def nudged_state(scenario, plan: Plan, t: float, closer: float, speed: float) -> np.ndarray:
    """The plan's state at ``t`` [s] moved ``closer`` [m] towards the wall (along the
    clearance's gradient in the positions x_t, y_t, L, alpha, beta) and moving towards it at
    ``speed`` [m/s] more."""
    laws = friction_laws(scenario, plan.model)
    state = flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]
    positions = [0, 2, 4, 6, 8]
    grad = np.zeros(10)
    for j in positions:
        e = np.zeros(10)
        e[j] = 1e-6
        grad[j] = (state_clearance(scenario, state + e) - state_clearance(scenario, state - e)) / 2e-6
    towards = -grad / np.dot(grad, grad)  # one metre less clearance per unit, to first order
    target = state_clearance(scenario, state) - closer
    out = state.copy()
    for _ in range(6):
        out += (state_clearance(scenario, out) - target) * towards
    out[[1, 3, 5, 7, 9]] += speed * towards[positions]
    return out


@pytest.fixture(scope="module")
def hoist_over(planned):
    return load_scenario("hoist_over"), planned("hoist_over", "CM")


# Where the payload passes the wall's far top corner, the clearance is least (the margin).
T_CORNER = 1.78


def test_a_replan_from_within_the_margin_takes_the_crane_back_out(hoist_over):
    """From the plan's state at the wall's corner nudged 5 mm towards the wall (inside the
    10 mm margin) and moving towards it: the replan succeeds, starts at the state (1e-6),
    its rope clearance (dense, exact segment distance on the flat map) never falls below the
    ramped bound (to the re-check's 1 mm) and is the whole margin from the ramp's end on; it
    passes the re-check with that bound, and fails the default one (the margin throughout)."""
    scenario, plan = hoist_over
    margin = scenario.planner.safety_margin
    ramp, slack = 0.3, 0.002
    options = ReplanOptions(budget=30.0, max_iter=300, margin_ramp=ramp, margin_slack=slack, clearance_extra=0.0)
    replanner = Replanner(scenario, plan, options, prepare=False)
    state = nudged_state(scenario, plan, T_CORNER, 0.005, 0.02)
    c0 = state_clearance(scenario, state)
    assert 0.0 < c0 < margin - 0.004, c0
    result = replanner.replan(state, T_CORNER)
    assert result.replanned, result.reason
    new = result.plan
    laws = friction_laws(scenario, new.model)
    start = flat_map(scenario.crane, laws, new.derivatives_at(np.array([0.0]))).state[0]
    np.testing.assert_allclose(start, state, atol=1e-6)
    # The ramped bound, at the start of each knot interval of the new plan.
    times = np.linspace(0.0, new.duration, 4001)
    knot = new.t[np.clip(np.searchsorted(new.t, times, side="right") - 1, 0, len(new.t) - 2)]
    first = min(margin, max(c0 - slack, 0.5 * c0))
    bound = first + (margin - first) * np.clip(knot / ramp, 0.0, 1.0)
    clearance = rope_clearance(scenario, new, times)
    assert np.min(clearance - bound) >= -1e-3, np.min(clearance - bound)
    assert clearance[times >= ramp + new.t[1]].min() >= margin - 1e-3
    report_json = str(new.extras["recheck"])
    assert '"passed": true' in report_json
    default = recheck(scenario, new.model, new.t, new.flat, new.snap, max_intervals=len(new.snap),
                      initial_state=state)
    assert not default.worst("clearance[wall]").ok


def test_a_state_inside_the_wall_or_running_into_it_is_refused(hoist_over):
    """Within the margin, or heading into it, is allowed for a replan, inside the wall is not
    (the message names the wall), nor a state that runs into the wall itself whatever the
    forces do; ``plan --from-state``'s pre-check (no ``within_margin``) still refuses the state
    within the margin and the one heading into it."""
    scenario, plan = hoist_over
    laws = friction_laws(scenario, plan.model)
    within = nudged_state(scenario, plan, T_CORNER, 0.005, 0.02)
    assert start_state_violations(scenario, laws, within, within_margin=True) == []
    refused = start_state_violations(scenario, laws, within)
    assert any("within the safety margin of obstacle wall" in p for p in refused), refused
    inside = nudged_state(scenario, plan, T_CORNER, state_clearance(scenario, within) + 0.015, 0.0)
    assert state_clearance(scenario, inside) <= 0.0  # the rope crosses the wall
    problems = start_state_violations(scenario, laws, inside, within_margin=True)
    assert any("inside obstacle wall" in p for p in problems), problems
    fast = nudged_state(scenario, plan, 1.6, 0.012, 1.5)  # over the wall, lowered onto it fast
    assert 0.0 < state_clearance(scenario, fast) < scenario.planner.safety_margin
    problems = start_state_violations(scenario, laws, fast, within_margin=True)
    assert any("runs into obstacle wall" in p for p in problems), problems
    # Outside the margin, but heading into it faster than the crane can turn: refused by
    # ``plan --from-state``'s stopping bound (the wall grown by the margin), allowed for a
    # replan, whose bound then ramps from below the clearance the crane comes to.
    heading = nudged_state(scenario, plan, 1.6, 0.01, 0.3)
    assert state_clearance(scenario, heading) > scenario.planner.safety_margin
    assert any("runs into obstacle wall" in p for p in start_state_violations(scenario, laws, heading))
    assert start_state_violations(scenario, laws, heading, within_margin=True) == []
    replanner = Replanner(scenario, plan, ReplanOptions(budget=30.0), prepare=False)
    rows, checked = replanner._clearance_margin(heading, Mesh(12, 1.0))
    assert rows[0, 0] < scenario.planner.safety_margin - 0.002 and rows[-1, 0] == scenario.planner.safety_margin
    result = replanner.replan(inside, T_CORNER)
    assert result.status == "failed" and "inside obstacle wall" in result.reason, result.reason
    assert replanner.plan is plan


def test_outside_the_margin_the_replan_nlp_is_the_default(hoist_over):
    """A start outside every margin gives no ramped bound (the default NLP); a ramp at the
    whole margin throughout gives the default rows' bounds and the default re-check."""
    scenario, plan = hoist_over
    laws = friction_laws(scenario, plan.model)
    replanner = Replanner(scenario, plan, ReplanOptions(clearance_extra=0.002), prepare=False)
    margin = scenario.planner.safety_margin
    on_plan = flat_map(scenario.crane, laws, plan.derivatives_at(np.array([1.0]))).state[0]
    mesh = Mesh(12, 1.0)
    assert replanner._clearance_margin(on_plan, mesh) is None
    within = nudged_state(scenario, plan, T_CORNER, 0.005, 0.0)
    rows, checked = replanner._clearance_margin(within, mesh)
    assert rows.shape == checked.shape == (12, 1) and np.all(np.diff(rows[:, 0]) >= 0.0)
    assert rows[0, 0] == checked[0, 0] < state_clearance(scenario, within)
    assert rows[-1, 0] == pytest.approx(margin + 0.002) and checked[-1, 0] == margin
    assert np.all(checked <= rows)
    spec = PathSpec(clearance_extra=0.001)
    full = np.full((mesh.N, 1), scenario.planner.safety_margin + 0.001)
    plain = TrajectoryProblem(scenario, laws, mesh, v_eps=1e-3, scales=SCALES, spec=spec)
    same = TrajectoryProblem(scenario, laws, mesh, v_eps=1e-3, scales=SCALES, spec=spec, clearance_margin=full)
    np.testing.assert_array_equal(plain.row_lower, same.row_lower)
    np.testing.assert_array_equal(plain.row_upper, same.row_upper)
    args = (scenario, plan.model, plan.t, plan.flat, plan.snap)
    full_plan = np.full((len(plan.snap), 1), scenario.planner.safety_margin)
    assert recheck(*args).to_json() == recheck(*args, clearance_margin=full_plan).to_json()
