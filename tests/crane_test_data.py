"""Test data: smooth rest-to-rest plans and fake simulations, independent of the planner.

The payload follows a degree-9 polynomial per axis from the scenario's start to its goal
(zero velocity, acceleration, jerk and snap at both ends); states and forces come from the
flat map. A "simulation" is the same trajectory sampled more densely with a small offset.
"""

from __future__ import annotations

import json

import numpy as np

from drake_crane.dynamics import payload_position_from_state
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.io import Plan, Simulation
from drake_crane.scenario import Scenario, scenario_to_text

# s(tau) = 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8 + 70 tau^9 and its derivatives.
_S = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])


def payload_derivatives(scenario: Scenario, times, duration: float, lift: float = 0.0) -> np.ndarray:
    """Payload derivatives (..., 3, 5) of the rest-to-rest polynomial at ``times`` [s].

    ``lift`` [m] raises the middle of the path by a bump 4 lift s (1 - s) (a smooth detour).
    """
    times = np.clip(np.asarray(times, dtype=float), 0.0, duration)
    start, goal = np.asarray(scenario.start, float), np.asarray(scenario.goal, float)
    tau = times / duration
    out = np.empty(times.shape + (3, 5))
    bump = 4.0 * _S * (1 - _S)
    for order in range(5):
        s = _S.deriv(order)(tau) / duration ** order if order else _S(tau)
        b = bump.deriv(order)(tau) / duration ** order if order else bump(tau)
        for axis in range(3):
            out[..., axis, order] = (goal[axis] - start[axis]) * s + (order == 0) * start[axis]
        out[..., 2, order] += lift * b
    return out


def make_plan(scenario: Scenario, duration: float = 3.0, dt: float = 0.02, model: str = "CM",
              lift: float = 0.0) -> Plan:
    """A plan file's content for the polynomial trajectory (knots every ``dt``)."""
    n = int(round(duration / dt))
    t = np.linspace(0.0, duration, n + 1)
    d = payload_derivatives(scenario, t, duration, lift)
    mid = payload_derivatives(scenario, 0.5 * (t[:-1] + t[1:]), duration, lift)
    fm = flat_map(scenario.crane, friction_laws(scenario, model), d)
    return Plan(t=t, flat=d[..., :4].reshape(n + 1, 12), snap=mid[..., 4], states=fm.state,
                forces=fm.forces, model=model, scenario=scenario_to_text(scenario),
                solve_time=0.0, success=True)


def make_simulation(scenario: Scenario, plan: Plan, offset: float = 0.01, settle: float = 0.5,
                    dt: float = 0.005, collisions: dict | None = None, model: str | None = None,
                    lift: float = 0.0) -> Simulation:
    """A fake closed-loop run: the plan's states with a small trolley offset [m].

    It runs ``settle`` [s] past the plan; ``collisions`` goes into ``metrics``.
    """
    t = np.arange(0.0, plan.duration + settle + 0.5 * dt, dt)
    d = payload_derivatives(scenario, t, plan.duration, lift)
    fm = flat_map(scenario.crane, friction_laws(scenario, plan.model), d)
    states = fm.state.copy()
    bump = np.sin(np.pi * np.clip(t / plan.duration, 0, 1))
    states[:, 0] += offset * bump
    states[:, 2] -= offset * bump
    metrics = {"model": model or plan.model, "collisions": collisions or {}}
    return Simulation(t=t, states=states, forces=fm.forces, payload=payload_position_from_state(states),
                      metrics=json.loads(json.dumps(metrics)))
