"""The plans a retimer hands over (:mod:`.retimer`): the base plan's rest retimed as a plan,
a retimed trajectory's states and feedforward forces, and the dense re-check every retimed
plan passes before it is used."""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import files
from ..friction import DEFAULT_V_EPS
from ..scenario import Scenario
from .mesh import Trajectory
from .planner import knot_forces
from .rate_ramp import retimed_arrays
from .recheck import RecheckReport, recheck
from .replan_plans import plan_spec


def retimed_plan(scenario: Scenario, plan: files.Plan, tau0: float, rho: float,
                 v_eps: float | None = None) -> files.Plan:
    """:func:`retimed_arrays` as a :class:`~drake_crane.files.Plan`, its time 0 at base time
    ``tau0`` [s] (:func:`plan_of`)."""
    return plan_of(scenario, plan, retimed_arrays(plan, tau0, rho), v_eps)


def plan_of(scenario: Scenario, base: files.Plan, traj: Trajectory, v_eps: float | None = None) -> files.Plan:
    """A retimed trajectory of ``base`` as a plan: states and feedforward forces from the flat
    map of ``scenario``'s crane with the base's model, its start state in
    ``extras["initial_state"]``, the base's band and payload-mass range kept."""
    v_eps = float(base.extras.get("v_eps", DEFAULT_V_EPS)) if v_eps is None else v_eps
    states, forces = knot_forces(scenario, base.model, traj, v_eps)
    extras = {key: base.extras[key] for key in ("friction_uncertainty", "payload_mass", "force_headroom", "v_eps",
                                                "versions") if key in base.extras}
    extras["initial_state"] = states[0].copy()
    return files.Plan(t=traj.t, flat=traj.flat, snap=traj.snap, states=states, forces=forces, model=base.model,
                      scenario=base.scenario, solve_time=0.0, success=True, extras=extras)


def check_retimed(scenario: Scenario, plan: files.Plan, longest: float) -> RecheckReport:
    """The dense re-check of a retimed plan (:func:`recheck`, with the band and payload-mass
    rows the plan records, from its own start state).

    The knot-spacing row is not the planner's here: a retimed mesh is the base plan's
    stretched by 1 / rho, its first piece cut where the clock stands, after a ramp's pieces: a
    mesh the planner never makes. What the re-check relies on is that no piece is long (it
    samples each piece at 10 points), so the row checks that every piece is at most
    ``longest`` [s] (the base's spacing over the slowest rate); every other row (forces
    within the model's limits, travel, rope, tension, clearance of the rope segment, goal at
    rest, knot continuity) is as the planner's re-check."""
    spec = plan_spec(plan, scenario)
    report = recheck(scenario, plan.model, plan.t, plan.flat, plan.snap, q_min_fraction=spec.q_min_fraction,
                     friction_uncertainty=spec.friction_uncertainty, payload_mass=spec.payload_mass,
                     max_intervals=len(plan.snap), initial_state=plan.states[0])
    h = np.diff(plan.t)
    dev = float(np.max(h) / longest - 1.0)
    rows = [c if c.name != "knot_spacing" else dataclasses.replace(
        c, ok=dev <= 1e-9, violation=dev, tolerance=1e-9, value=float(np.max(h)), bound=float(longest))
        for c in report.checks]
    return dataclasses.replace(report, checks=rows, passed=all(c.ok for c in rows))
