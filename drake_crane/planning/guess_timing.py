"""The time scaling of the initial guess for plans over a payload-mass range.

A range plan hoists at the heavy end's speed and lowers at the light end's (the hoist's
force limits against its viscous and dry friction, :func:`hoist_speeds`), so the guess gives
the vertical moves of its path more time (:func:`vertical_stretch`) and may run at constant
speed between short ramps (:func:`plateau_derivs`) instead of smoothstep9 over the whole path.
Units: m, s, N, kg.
"""

from __future__ import annotations

import numpy as np

from ..friction import FrictionLaws
from ..scenario import Scenario

# 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9 (ascending): 0 -> 1, derivatives 1..4 zero at both ends.
SMOOTHSTEP9 = np.array([0, 0, 0, 0, 0, 126.0, -420.0, 540.0, -315.0, 70.0])
PLATEAU_RAMP = 0.2  # ramp fraction of the range plans' guess profile (peak speed 1.25 x mean)


def hoist_dry(scenario: Scenario, laws: FrictionLaws) -> float:
    """The hoist's largest dry friction over the rope-length range [N]."""
    L = np.linspace(*scenario.limits.rope_length, 50)
    return float(np.max(np.concatenate(laws.axes[2].dry_bounds(L))))


def hoist_speeds(scenario: Scenario, laws: FrictionLaws, mass: float) -> tuple[float, float]:
    """(hoisting, lowering) steady rope speeds [m/s] the hoist's force limits allow with a
    payload of ``mass`` [kg]: -m g -+ (C_l + D_l v) inside the limits (a small positive floor
    where the dry friction takes all the room; the pre-check rejects those masses)."""
    lo, hi = scenario.limits.force_hoist
    hold = -mass * scenario.crane.gravity
    dry, law = hoist_dry(scenario, laws), laws.axes[2]
    up = (hold - dry - lo) / max(law.viscous_neg, 1e-9)
    down = (hi - hold - dry) / max(law.viscous_pos, 1e-9)
    return max(up, 1e-3), max(down, 1e-3)


def vertical_stretch(scenario: Scenario, laws: FrictionLaws, masses) -> tuple[float, float]:
    """(hoisting, lowering) slow-down factors >= 1 of the guess's vertical moves for a
    payload-mass range: the nominal mass's steady hoist speeds over the range's slowest."""
    up0, down0 = hoist_speeds(scenario, laws, scenario.crane.mass_payload)
    speeds = [hoist_speeds(scenario, laws, m) for m in masses]
    return max(1.0, up0 / min(u for u, _ in speeds)), max(1.0, down0 / min(d for _, d in speeds))


_BETA_INTEGRAL = np.polynomial.polynomial.polyint(SMOOTHSTEP9)  # its antiderivative, 0 at 0 (1/2 at 1)


def plateau_derivs(s: np.ndarray, ramp: float) -> np.ndarray:
    """A rest-to-rest profile u(s) with a constant-speed middle, and its derivatives 1..4 w.r.t.
    s, shape (5,) + s.shape: u' ramps up as smoothstep9 over the first ``ramp`` of [0, 1] and
    down over the last, so the peak speed is 1 / (1 - ramp) times the mean (smoothstep9's own:
    2.46); derivatives 1..5 vanish at both ends."""
    s = np.asarray(s, dtype=float)
    r = float(ramp)
    out = np.zeros((5,) + s.shape)
    c = _BETA_INTEGRAL.copy()
    head, tail = s < r, s > 1.0 - r
    x_head, x_tail = np.clip(s / r, 0.0, 1.0), np.clip((1.0 - s) / r, 0.0, 1.0)
    for k in range(5):
        scale = r ** (1 - k) / (1.0 - r)
        ramp_head = scale * np.polynomial.polynomial.polyval(x_head, c)
        ramp_tail = scale * np.polynomial.polynomial.polyval(x_tail, c) * (-1.0) ** k
        middle = ((s - 0.5 * r) / (1.0 - r)) if k == 0 else (np.full(s.shape, 1.0 / (1.0 - r)) if k == 1 else 0.0)
        value = np.where(head, ramp_head, np.where(tail, -ramp_tail if k else 1.0 - ramp_tail, middle))
        out[k] = value
        c = np.polynomial.polynomial.polyder(c)
    return out
