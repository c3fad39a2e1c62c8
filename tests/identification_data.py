"""Shared data of the identification tests: the "true" crane (friction different from the
shared crane's) and simulated excitation logs with measurement noise."""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_crane.scenario import AxisFriction, Friction, HoistFriction, Scenario, scenario_from_text, scenario_to_text

NOISE = {"position": 1e-4, "angle": 1e-3, "force": 0.02}  # standard deviations [m, rad, N]


def _scaled(coefficients, scale: float, slope: float) -> list[float]:
    """Coefficients of scale * C(p) + slope * p."""
    c = [scale * float(v) for v in coefficients]
    c[1] += slope
    return c


def true_scenario(prior: Scenario) -> Scenario:
    """``prior`` with another friction: dry functions rescaled and tilted, viscous changed
    by -30..+30 %, hoist dry +30 %, viscous -25 %."""
    f = prior.crane.friction
    friction = Friction(
        x=AxisFriction(viscous_pos=f.x.viscous_pos * 0.8, viscous_neg=f.x.viscous_neg * 1.3,
                       dry_pos=_scaled(f.x.dry_pos, 0.8, 1.0), dry_neg=_scaled(f.x.dry_neg, 1.1, -0.6)),
        y=AxisFriction(viscous_pos=f.y.viscous_pos * 0.8, viscous_neg=f.y.viscous_neg * 1.2,
                       dry_pos=_scaled(f.y.dry_pos, 1.15, 0.0), dry_neg=_scaled(f.y.dry_neg, 0.9, 0.5)),
        hoist=HoistFriction(viscous=f.hoist.viscous * 0.75, dry=f.hoist.dry * 1.3))
    crane = dataclasses.replace(prior.crane, friction=friction)
    scenario = dataclasses.replace(prior, crane=crane, name=prior.name + "_true_friction")
    return scenario_from_text(scenario_to_text(scenario), source="<true scenario>")


def noisy(states: np.ndarray, forces: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States and forces with Gaussian measurement noise (``NOISE``) on what a log holds."""
    rng = np.random.default_rng(seed)
    s = np.array(states, float)
    F = np.array(forces, float)
    s[:, [0, 2, 4]] += rng.normal(0.0, NOISE["position"], (len(s), 3))
    s[:, [6, 8]] += rng.normal(0.0, NOISE["angle"], (len(s), 2))
    F += rng.normal(0.0, NOISE["force"], F.shape)
    return s, F
