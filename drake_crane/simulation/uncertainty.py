"""Friction uncertainty of the simulator (paper Sec. IV-C): seeded random dry-friction profiles.

Scheme (``friction_variation`` p, ``seed`` s). Each of the five dry-friction functions of
the simulated crane -- C_x+(x_t), C_x-(x_t), C_y+(y_t), C_y-(y_t) and the hoist constant
C_l -- is replaced by

    C~(q) = max(0, C(q) * (1 + p * r(xi))),    xi = normalized position in [-1, 1]

over the axis travel range from the scenario limits (clipped outside it), where r is a
random smooth profile with |r| <= 1 on [-1, 1]:

    r(xi) = a0 + a1 T1(xi) + a2 T2(xi),   (a0, a1, a2) ~ U(-1, 1)^3, then divided by
            max(1, sum |a_j|)  (so |r| <= 1, since |T_j| <= 1),

drawn independently per function from ``numpy.random.default_rng(seed)`` in the fixed order
above. For the hoist, r = a0 (constant). So every perturbed function deviates from the
nominal one by at most p of its nominal value, pointwise; for p > 1 the clamp at 0 keeps it
non-negative (a friction magnitude). Viscous coefficients are not perturbed. The planner
never sees the perturbation: it only changes the simulator's :class:`SimFrictionLaws`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..friction import friction_laws
from ..scenario import Scenario
from .friction_law import DryFunction, SimAxisFriction, SimFrictionLaws

MAX_VARIATION = 1.5


def random_profile(rng: np.random.Generator, degree: int) -> tuple[float, ...]:
    """Chebyshev coefficients (a_0..a_degree) of a random r with |r| <= 1 on [-1, 1]."""
    a = rng.uniform(-1.0, 1.0, degree + 1)
    return tuple(float(v) for v in a / max(1.0, float(np.sum(np.abs(a)))))


def simulator_friction(scenario: Scenario, friction_variation: float = 0.0, seed: int = 0
                       ) -> SimFrictionLaws:
    """The simulator's friction laws: nominal CM, or CM with perturbed dry friction."""
    p = float(friction_variation)
    if not (0.0 <= p <= MAX_VARIATION):
        raise ValueError(f"friction_variation must be in [0, {MAX_VARIATION}], got {p}")
    nominal = SimFrictionLaws.from_laws(friction_laws(scenario, "CM"))
    if p == 0.0:
        return nominal
    rng = np.random.default_rng(int(seed))
    travel = (scenario.limits.trolley_x, scenario.limits.trolley_y, scenario.limits.rope_length)

    def perturb(fn: DryFunction, lo: float, hi: float, degree: int) -> DryFunction:
        return replace(fn, variation=p, shape=random_profile(rng, degree), lo=float(lo), hi=float(hi))

    axes = []
    for axis, (lo, hi), degree in zip(nominal.axes, travel, (2, 2, 0)):
        if degree == 0:  # hoist: one constant C_l for both directions
            shared = perturb(axis.dry_pos, lo, hi, 0)
            axes.append(SimAxisFriction(axis.viscous_pos, axis.viscous_neg, shared,
                                        replace(axis.dry_neg, variation=p, shape=shared.shape, lo=lo, hi=hi)))
        else:
            pos = perturb(axis.dry_pos, lo, hi, degree)
            neg = perturb(axis.dry_neg, lo, hi, degree)
            axes.append(SimAxisFriction(axis.viscous_pos, axis.viscous_neg, pos, neg))
    return SimFrictionLaws(*axes)


def dry_profiles(laws: SimFrictionLaws, scenario: Scenario, samples: int = 101) -> dict[str, np.ndarray]:
    """Sampled dry-friction functions (for figures like the paper's Fig. 7) [m], [N]."""
    out = {}
    for name, axis, (lo, hi) in zip(("x", "y", "hoist"), laws.axes,
                                    (scenario.limits.trolley_x, scenario.limits.trolley_y,
                                     scenario.limits.rope_length)):
        q = np.linspace(lo, hi, samples)
        out[f"{name}_position"] = q
        out[f"{name}_dry_pos"] = np.array([axis.dry_pos(v) for v in q])
        out[f"{name}_dry_neg"] = np.array([axis.dry_neg(v) for v in q])
    return out
