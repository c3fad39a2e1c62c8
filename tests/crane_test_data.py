"""Test data, independent of the planner: smooth rest-to-rest plans and fake simulations.

The payload follows a degree-9 rest-to-rest polynomial per axis from ``start`` to ``goal``
(zero velocity, acceleration, jerk and snap at both ends), optionally lifted in the middle
by ``lift * 1024 (tau (1 - tau))^5`` (smooth to the 4th derivative, 0 at both ends). A
plan's knot flat states are the exact polynomial values; the snap on each interval is the
interval average ``(jerk(t_k+1) - jerk(t_k)) / h``. States and forces (at knot k with the
snap of piece k, the last knot with the last piece's) come from ``flatness.flat_map`` with
the plan's model (smooth form), as a planner would write them. A "simulation" is the same
trajectory sampled more densely with a small trolley offset (for the figures and Meshcat
tests, which need a run but not a simulator).
"""

from __future__ import annotations

import json

import numpy as np

from drake_crane.dynamics import payload_position_from_state
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.files import Plan, Simulation
from drake_crane.scenario import Scenario, scenario_to_text

_S = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
_BUMP = np.polynomial.Polynomial([0, 1, -1]) ** 5 * 1024.0


def polynomial_derivatives(start, goal, times, duration: float, lift: float = 0.0) -> np.ndarray:
    """(..., 3, 5) payload derivatives of the rest-to-rest polynomial at ``times`` [s]."""
    tau = np.clip(np.asarray(times, float) / duration, 0.0, 1.0)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    out = np.empty(tau.shape + (3, 5))
    for order in range(5):
        s = _S.deriv(order)(tau) / duration ** order
        b = _BUMP.deriv(order)(tau) / duration ** order
        out[..., :, order] = (goal - start) * s[..., None]
        out[..., 2, order] += lift * b
    out[..., :, 0] += start
    return out


def make_plan(scenario: Scenario, duration: float = 3.0, dt: float = 0.01, model: str = "CM",
              lift: float = 0.0, start=None, goal=None) -> Plan:
    """A rest-to-rest plan with knots every ``dt`` [s] (model's smooth flat map)."""
    start = scenario.start if start is None else start
    goal = scenario.goal if goal is None else goal
    n = int(round(duration / dt))
    t = np.linspace(0.0, duration, n + 1)
    d = polynomial_derivatives(start, goal, t, duration, lift)
    snap = np.diff(d[..., 3], axis=0) / np.diff(t)[:, None]
    d[:-1, :, 4] = snap  # forces at a knot with the snap of the piece that starts there
    d[-1, :, 4] = snap[-1]
    fm = flat_map(scenario.crane, friction_laws(scenario, model), d)
    return Plan(t=t, flat=d[..., :4].reshape(n + 1, 12), snap=snap, states=fm.state,
                forces=fm.forces, model=model, scenario=scenario_to_text(scenario),
                solve_time=0.0, success=True)


def make_simulation(scenario: Scenario, plan: Plan, offset: float = 0.01, settle: float = 0.5,
                    dt: float = 0.005, collisions: dict | None = None, model: str | None = None,
                    lift: float = 0.0) -> Simulation:
    """A fake closed-loop run of ``plan`` (made with the same ``lift``): its states with a
    trolley offset of up to ``offset`` [m], ``settle`` [s] past the plan; ``collisions`` goes
    into ``metrics``."""
    t = np.arange(0.0, plan.duration + settle + 0.5 * dt, dt)
    d = polynomial_derivatives(scenario.start, scenario.goal, t, plan.duration, lift)
    fm = flat_map(scenario.crane, friction_laws(scenario, plan.model), d)
    states = fm.state.copy()
    bump = np.sin(np.pi * np.clip(t / plan.duration, 0, 1))
    states[:, 0] += offset * bump
    states[:, 2] -= offset * bump
    metrics = {"model": model or plan.model, "collisions": collisions or {}}
    return Simulation(t=t, states=states, forces=fm.forces, payload=payload_position_from_state(states),
                      metrics=json.loads(json.dumps(metrics)))


def paired_studies(tmp_path, scenario: Scenario, plans: dict, **loop):
    """A real two-run study of ``scenario`` with ``plans`` (no tuning, 2 Dask workers) without
    and with the sweep's second loop (``replan_hz=`` or ``retime_hz=``), its outputs written
    under ``tmp_path / "plain"`` and ``tmp_path / "both"``: (plain, both)."""
    from drake_crane.study import study_scenario
    from drake_crane.study.outputs import write_study_outputs

    def study(out, **kw):
        s = study_scenario(scenario, out, runs=2, seed=3, jobs=2, tune=False, plans=plans, progress=lambda m: None,
                           **kw)
        write_study_outputs(out, [s], total_wall_time=0.0, versions={}, engine="")
        return s

    return study(tmp_path / "plain"), study(tmp_path / "both", **loop)


def without_wall_time(rows) -> list[dict]:
    """Sweep rows without their wall-clock fields, sorted by model and run."""
    return sorted(({k: v for k, v in r.items() if k not in ("wall_time", "real_time_factor")} for r in rows),
                  key=lambda r: (r["model"], r["run"]))
