"""Replans that leave the PI the force it adds (``ReplanOptions.force_bias``).

In the closed loop the PI adds its force to the plan's feedforward; where the model's
friction is off (a crane with more friction than the model), its integrator I settles at that
difference. A minimum-time replan would again use every newton the limits allow, and the
PI's force, which comes on top, would be lost in the saturation. A replan with a force bias b
(per axis [N], the PI's integrator force handed over before the replan,
:meth:`~.replanner.Replanner.set_force_bias`) plans and re-checks with the force limits
shifted by -b, so that F_plan + b stays within [lo, hi]: the bias is the part of the limits
kept for the PI.

The bias is clipped per axis (:func:`clipped_bias`) so that the shifted limits keep at least
``keep`` of the room between the force that holds the crane at rest at the goal and each
limit: a bias beyond what the limits leave would leave no plan to rest at all.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scenario import Scenario


def clipped_bias(bias, lower, upper, hold, keep: float) -> np.ndarray:
    """The force bias (3,) [N] clipped per axis to [-(1 - keep) (hold - lower),
    (1 - keep) (upper - hold)]: the limits shifted by -bias keep at least ``keep`` (0..1) of the
    room between the holding force ``hold`` (3,) [N] and each of ``lower``/``upper`` (3,) [N]."""
    bias = np.nan_to_num(np.asarray(bias, float).reshape(3))
    lower, upper, hold = (np.asarray(v, float).reshape(3) for v in (lower, upper, hold))
    hold = np.clip(hold, lower, upper)
    free = 1.0 - float(keep)
    return np.clip(bias, -free * (hold - lower), free * (upper - hold))


def shifted_limits(scenario: Scenario, bias) -> Scenario:
    """``scenario`` with its force limits shifted by -``bias`` (3,) [N] per axis (F_x, F_y,
    F_l): a force F is within the new limits where F + bias is within the old ones."""
    b = np.asarray(bias, float).reshape(3)
    lim = scenario.limits
    limits = dataclasses.replace(lim, **{name: [float(lo - s), float(hi - s)] for name, (lo, hi), s
                                         in zip(("force_x", "force_y", "force_hoist"),
                                                (lim.force_x, lim.force_y, lim.force_hoist), b)})
    return dataclasses.replace(scenario, limits=limits)
