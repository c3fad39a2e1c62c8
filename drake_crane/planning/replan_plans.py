"""The plans a replan works from (:mod:`.replanner`): the crane state a plan passes at a time,
a plan bent onto a new goal, and the path rows' spec a plan records, with a replan's changes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import files
from ..flatness import flat_map
from ..scenario import Scenario
from .evaluator import PathSpec
from .options import PlannerOptions
from .planner import path_spec
from .replan_options import ReplanOptions


def knot_state(scenario: Scenario, laws, plan: files.Plan, t: float) -> np.ndarray:
    """The crane state (10,) ``plan`` passes at its time ``t`` [s] (flat map of its pieces)."""
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]


def retargeted(plan: files.Plan, t: float, goal, extend: float = 1.0) -> files.Plan:
    """``plan`` bent from its first knot at or after ``t`` [s] to its end onto rest at ``goal``
    [m]: the offset (goal - end) s(u) added, s(u) = 1 - (1 - u)^4 over u = 0..1 (at rest at u = 1,
    so the snap stays piecewise constant). A plan with less than ``extend`` [s] left first
    rests at its end for ``extend`` more (a goal moved after the move)."""
    t_knots, flat, snap = plan.t, plan.flat.copy(), plan.snap.copy()
    if plan.duration - t < extend:
        h = float(t_knots[-1] - t_knots[-2]) if len(t_knots) > 1 else 0.01
        n = max(1, int(math.ceil((extend - (plan.duration - t)) / h)))
        rest = np.repeat(flat[-1:], n, axis=0)
        rest.reshape(n, 3, 4)[:, :, 1:] = 0.0
        t_knots = np.concatenate([t_knots, t_knots[-1] + h * np.arange(1, n + 1)])
        flat, snap = np.vstack([flat, rest]), np.vstack([snap, np.zeros((n, 3))])
    j = min(int(np.searchsorted(t_knots, t - 1e-12)), len(t_knots) - 2)
    D = float(t_knots[-1] - t_knots[j])
    u = (t_knots[j:] - t_knots[j]) / D
    delta = np.asarray(goal, float) - flat[-1].reshape(3, 4)[:, 0]
    shape = np.stack([1 - (1 - u) ** 4, 4 * (1 - u) ** 3 / D, -12 * (1 - u) ** 2 / D ** 2, 24 * (1 - u) / D ** 3], -1)
    flat[j:] += (delta[None, :, None] * shape[:, None, :]).reshape(-1, 12)
    snap[j:] += delta * (-24.0 / D ** 4)
    return dataclasses.replace(plan, t=t_knots, flat=flat, snap=snap, states=np.zeros((len(t_knots), 10)),
                               forces=np.zeros((len(t_knots), 3)))


def plan_spec(plan: files.Plan, scenario: Scenario) -> PathSpec:
    """The path rows' spec a plan was made with, from its extras (friction band, payload-mass
    range, force headroom)."""
    masses = plan.payload_mass
    options = PlannerOptions(force_headroom=float(plan.extras.get("force_headroom", 0.0)),
                             friction_uncertainty=plan.friction_uncertainty,
                             payload_mass=None if masses is None else list(masses))
    return path_spec(options, scenario)


def replan_spec(spec: PathSpec, options: ReplanOptions) -> PathSpec:
    """``spec`` with a replan's sampling of the force and clearance rows, its force back-off and
    its clearance extra."""
    changes: dict = {"force_backoff": spec.force_backoff + float(options.force_backoff),
                     "clearance_extra": spec.clearance_extra + float(options.clearance_extra)}
    if options.force_sigmas is not None:
        changes["force_sigmas"] = tuple(float(s) for s in options.force_sigmas)
    if options.obstacle_sigmas is not None:
        changes["obstacle_sigmas"] = tuple(float(s) for s in options.obstacle_sigmas)
    return dataclasses.replace(spec, **changes)
