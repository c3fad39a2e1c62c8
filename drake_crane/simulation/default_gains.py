"""Default PI gains derived from the scenario's crane by a documented pole-placement rule.

Each actuated coordinate q (x_t, y_t, L) is, linearized about rest with the payload's swing
and the dry friction (compensated by the feedforward) left out, a mass with viscous damping,
``M q'' + D q' = u_fb``. With the PI law ``u_fb = kp e + I``, ``I' = ki e`` the error obeys

    M s^3 + D s^2 + kp s + ki = 0.

A PI cannot move the pole sum: it is ``-D / M`` whatever the gains. The rule puts all three
poles on the same real part ``-sigma = -D / (3 M)`` (the fastest decay a PI can give every
mode of this loop) and gives the oscillatory pair the damped frequency ``omega_d``:

    poles  -sigma,  -sigma +- j omega_d
    kp = M (3 sigma^2 + omega_d^2)        [N/m]
    ki = M sigma (sigma^2 + omega_d^2)    [N/(m s)]
    kb = 2 ki / kp                        (anti-windup tracking gain, as for any gains)

``omega_d = BANDWIDTH_FACTOR * sqrt(g / L_min)``: three times the payload's fastest swing
frequency (shortest rope ``L_min`` of the scenario's limits), so that the trolley loops
reject the swing force m_p g beta as a disturbance well below their bandwidth. The same
``omega_d`` is used on the hoist. ``D`` is the smaller of the two directions' viscous
coefficients (the less damped direction), ``M`` the effective mass the axis force moves:
``J_x + m_t + m_r`` (x), ``J_y + m_t`` (y), ``m_p + J_l`` (hoist), as in eqs. (1)-(3).

The real pole ``-sigma`` is the slow mode of the integral action (1/sigma = 1.3 s on x,
0.66 s on y, 0.45 s on the hoist of the shared crane): how fast a slipping axis's residual
error decays. Against stiction a stuck axis first waits until the integrator reaches the
break-away force, then creeps (docs/SIMULATION.md, "Coming to rest").

The payload mass is the one number of the rule a run may not know: the hoist's ``M`` holds
``m_p``. :func:`default_gains_for_run` applies the rule for the mass the controller knows,
as its feedforward does: the load's with the ``lift`` feedforward (the load is known), the
plan's nominal mass with ``plan`` (the load is not known). Every default in the package goes
through it: ``simulate_plan(gains=None)``, ``drake-crane simulate`` without ``--gains``, the
study without tuning and its viewer, the export's controller metadata; the study's tuning
starts from it.

Deterministic and cheap (no simulation): the study and the tests simulate many runs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..flatness import crane_with_payload
from ..scenario import Scenario
from .controller import GAIN_AXES, AxisGains, PIGains

BANDWIDTH_FACTOR = 3.0  # omega_d / sqrt(g / L_min)
RULE = ("pole placement per axis: poles -D/(3M), -D/(3M) +- j omega_d, "
        f"omega_d = {BANDWIDTH_FACTOR:g} sqrt(g / L_min)")


@dataclass(frozen=True)
class AxisModel:
    """The linearized axis ``M q'' + D q' = u``: mass M [kg], viscous damping D [N s/m]."""

    mass: float
    damping: float


def axis_models(scenario: Scenario) -> dict[str, AxisModel]:
    """Effective mass and the smaller viscous coefficient of each axis (x, y, hoist)."""
    c = scenario.crane
    fx, fy, fl = c.friction.x, c.friction.y, c.friction.hoist
    return {"x": AxisModel(c.mass_x, min(fx.viscous_pos, fx.viscous_neg)),
            "y": AxisModel(c.mass_y, min(fy.viscous_pos, fy.viscous_neg)),
            "hoist": AxisModel(c.mass_payload + c.inertia_hoist, fl.viscous)}


def design_bandwidth(scenario: Scenario) -> float:
    """omega_d [rad/s]: BANDWIDTH_FACTOR times the swing frequency at the shortest rope."""
    return BANDWIDTH_FACTOR * math.sqrt(scenario.crane.gravity / scenario.limits.rope_length[0])


def design_axis(model: AxisModel, omega_d: float) -> AxisGains:
    """kp, ki placing the poles at -sigma and -sigma +- j omega_d, sigma = D / (3 M)."""
    M, sigma = model.mass, model.damping / (3.0 * model.mass)
    return AxisGains(kp=M * (3.0 * sigma ** 2 + omega_d ** 2), ki=M * sigma * (sigma ** 2 + omega_d ** 2))


def default_gains(scenario: Scenario) -> PIGains:
    """The default PI gains for ``scenario``'s crane (see the module docstring)."""
    omega = design_bandwidth(scenario)
    models = axis_models(scenario)
    return PIGains(**{name: design_axis(models[name], omega) for name in GAIN_AXES})


def known_payload_mass(scenario_mass: float, plan_mass: float, payload_mass: float | None,
                       feedforward: str | None) -> float:
    """The payload mass [kg] the controller of a run knows: ``payload_mass`` (the load) with the
    ``lift`` feedforward (the default when a load is given), ``plan_mass`` (the plan's nominal)
    with ``plan``; without a load the simulated scenario's own ``scenario_mass``."""
    if payload_mass is None:
        return float(scenario_mass)
    return float(plan_mass) if feedforward == "plan" else float(payload_mass)


def default_gains_for_run(scenario: Scenario, plan_mass: float, payload_mass: float | None = None,
                          feedforward: str | None = None) -> tuple[PIGains, str]:
    """(gains, where they came from) of a run of a plan made for a payload of ``plan_mass`` [kg]
    on ``scenario``'s crane carrying ``payload_mass`` [kg] (None: the scenario's) with that
    ``feedforward`` mode: :func:`default_gains` of the crane carrying the mass the controller
    knows (:func:`known_payload_mass`)."""
    mass = known_payload_mass(scenario.crane.mass_payload, plan_mass, payload_mass, feedforward)
    if payload_mass is None:
        whose = "the scenario's payload"
    elif feedforward == "plan":
        whose = "the plan's nominal payload: the controller does not know the load"
    else:
        whose = "the load, known to the lift feedforward"
    crane = crane_with_payload(scenario.crane, mass)
    gains = default_gains(dataclasses.replace(scenario, crane=crane))
    return gains, f"default for this crane carrying {mass:g} kg, {whose} ({RULE})"


def closed_loop_poles(model: AxisModel, gains: AxisGains) -> np.ndarray:
    """Roots of M s^3 + D s^2 + kp s + ki (the linearized axis under the PI) [1/s]."""
    return np.roots([model.mass, model.damping, gains.kp, gains.ki])


def describe(gains: PIGains) -> str:
    """One line: ``x kp .. ki .. kb ..; y ...; hoist ...``."""
    return "; ".join(f"{name} kp {a.kp:.4g} N/m, ki {a.ki:.4g} N/(m s), kb {a.tracking_gain:.3g} 1/s"
                     for name, a in zip(GAIN_AXES, gains.axes))
