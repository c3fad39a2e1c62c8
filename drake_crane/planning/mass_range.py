"""Plans for a payload-mass range: validation of the range and the crane at a given mass.

The payload position is the flat output, so along a fixed flat path the trolley and rope
motion do not depend on the payload mass m_p, and every actuator force is affine in m_p
(eq. 3 solved for P = F_l - f_l is J_l L'' + m_p (...); F_x and F_y add P times the rope's
direction; the friction depends on the motion only). The rope tension is m_p (...), so its
sign does not depend on m_p. Force rows at both ends of [lo, hi] therefore hold for every
mass in between (:class:`~drake_crane.planning.evaluator.PathSpec` ``payload_mass``).
"""

from __future__ import annotations

import math

from ..scenario import Scenario


def check_payload_mass(scenario: Scenario, payload_mass) -> tuple[float, float] | None:
    """A payload-mass range (lo, hi) [kg] as floats, or ``None``; ``ValueError`` unless
    0 < lo <= hi are finite and the scenario's (nominal) ``crane.mass_payload`` lies in it."""
    if payload_mass is None:
        return None
    try:
        lo, hi = (float(m) for m in payload_mass)
    except (TypeError, ValueError):
        raise ValueError(f"payload_mass must be a pair (lo, hi) of masses in kg, got {payload_mass!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"payload_mass must be finite masses 0 < lo <= hi [kg], got ({lo:g}, {hi:g})")
    nominal = float(scenario.crane.mass_payload)
    if not lo <= nominal <= hi:
        raise ValueError(f"the payload-mass range [{lo:g}, {hi:g}] kg does not contain the scenario's "
                         f"nominal crane.mass_payload = {nominal:g} kg (the plan's feedforward is for it); "
                         "widen the range or change mass_payload")
    return lo, hi


def describe_range(payload_mass) -> str:
    """'0.35-0.65 kg' for a range, '' for none."""
    if payload_mass is None:
        return ""
    lo, hi = payload_mass
    return f"{lo:g}-{hi:g} kg"
