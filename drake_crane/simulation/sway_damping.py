"""Sway damping: the trolleys' references shifted against the payload's swing
(``simulate --sway-damping C``; on by default with ``--retime``).

The PI tracks the trolleys to their references and nothing else in the loop damps the
pendulum (the rope has no damping in this model), so a payload that swings about its
planned path keeps swinging: after a push, after a load heavier than planned, after a
retimer drops the path's rate at once. :class:`SwayDamping` sits between the feedforward
source's ``reference`` and the PI and shifts each trolley's reference against the
payload's horizontal velocity error ``e' = v_p - v_p,ref`` (measured state against the plan
in effect), as industrial anti-sway controllers feed back the measured sway:

    du = -c e'      [m], c the gain [s]

Why this damps: about its reference the payload's horizontal error ``e`` obeys, for small
angles and a trolley that follows its reference, ``e'' = (g / L) (du - e)``. With
``du = -c e'`` this is ``e'' + (g / L) c e' + (g / L) e = 0``: a pendulum with the damping
ratio ``zeta = c sqrt(g / L) / 2`` (``c = 0.1 s``: 0.19-0.40 over ropes of 0.7-0.15 m). On
the shared crane without its dry friction the measured decay matches it (the tests); above
about ``c = 0.15 s`` the shifted reference excites the trolley loop's own lightly damped
oscillation instead.

The force the shift asks of the PI (``kp du``) is clipped to what the axis has left within
:data:`FORCE_SHARE` of its limits after the feedforward and the PI's integrator force: a
time-optimal plan rides its force limits, and a damper that took that force would make the
crane fall behind its plan. The damper acts where the crane has force to spare: at rest, on
slow stretches, on a plan that the retimer slowed down.
"""

from __future__ import annotations

import bisect
import math
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from ..files import Plan

FORCE_SHARE = 0.8  # the shift's force keeps u_ff + I + kp du within this share of the limits
#: The sway damping's gain [s] of a run whose replanner ``wants_sway_damping`` (the retimer,
#: ``--retime``) unless the run sets its own (``--sway-damping``).
RETIME_GAIN = 0.1


def shifted_force(force: np.ndarray, base: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``force`` [N] clipped so that ``base + force`` stays within [lower, upper]; nothing
    where ``base`` is already beyond a bound in the force's direction."""
    return np.clip(force, np.minimum(lower - base, 0.0), np.maximum(upper - base, 0.0))


class SwayDamping(LeafSystem):
    """Input ports ``reference`` [x_t, y_t, L] [m], ``state`` (plant 10-state),
    ``feedforward`` u_ff [N], ``integral`` (the PI's integrator force I [N]) and, with
    ``plan=None``, the abstract ``plan`` (a ``feedforward.ScheduledPlan``: the plan in effect
    from simulated time ``start`` on); output port ``reference``: the trolleys' references
    shifted by ``du = -gain e'`` (see the module docstring), the hoist's unchanged.

    ``gain`` [s]; ``kp`` [N/m] the PI's proportional gains; ``lower``/``upper`` [N] the
    actuator limits; ``plan`` the fixed plan from time 0 on (a run without replanning)."""

    def __init__(self, gain: float, kp: Sequence[float], lower: Sequence[float], upper: Sequence[float],
                 plan: Plan | None = None):
        super().__init__()
        self.gain = float(gain)
        self._kp = np.asarray(kp, float)[:2]
        self._lower = FORCE_SHARE * np.asarray(lower, float)[:2]
        self._upper = FORCE_SHARE * np.asarray(upper, float)[:2]
        self._minus_kp_gain = -self._kp * self.gain
        self._fixed = plan
        self._pieces_of: Plan | None = None  # the plan whose pieces are cached below
        self._times: list[float] = []
        self._pieces: list[tuple] = []
        self._reference = self.DeclareVectorInputPort("reference", 3)
        self._state = self.DeclareVectorInputPort("state", 10)
        self._feedforward = self.DeclareVectorInputPort("feedforward", 3)
        self._integral = self.DeclareVectorInputPort("integral", 3)
        self._plan = None if plan is not None else self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self.DeclareVectorOutputPort("reference", 3, self._calc_reference)

    def describe(self) -> dict:
        """The damper's law and settings (recorded with the controller's in the metrics)."""
        return {"law": "du = -gain (v_p - v_p,ref) on x_t, y_t", "gain": self.gain, "force_share": FORCE_SHARE}

    def shift(self, context) -> np.ndarray:
        """The trolleys' reference shift du (2,) [m] in ``context`` (this system's)."""
        if self._plan is None:
            plan, start = self._fixed, 0.0
        else:
            scheduled = self._plan.Eval(context)
            plan, start = scheduled.plan, scheduled.start
        # Scalar arithmetic: this runs at every step of the integrator.
        ref_x, ref_y = self._planned_velocity(plan, context.get_time() - start)
        x = self._state.Eval(context).tolist()
        L, L_dot, a, a_dot, b, b_dot = x[4:10]
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        error_x = x[1] + L_dot * sa * sb + L * (ca * sb * a_dot + sa * cb * b_dot) - ref_x
        error_y = x[3] + L_dot * ca - L * sa * a_dot - ref_y
        base = (self._feedforward.Eval(context) + self._integral.Eval(context))[:2]
        force = np.array([error_x, error_y]) * self._minus_kp_gain
        return shifted_force(force, base, self._lower, self._upper) / self._kp

    def _planned_velocity(self, plan: Plan, t: float) -> tuple[float, float]:
        """The plan's payload velocity (x, y) [m/s] at its time ``t`` [s] (``Plan.derivatives_at``
        in scalars; zero outside the move)."""
        if plan is not self._pieces_of:
            self._pieces_of = plan
            self._times = plan.t.tolist()
            self._pieces = [(row[1], row[2], row[3], row[5], row[6], row[7], s[0], s[1])
                            for row, s in zip(plan.flat.tolist(), plan.snap.tolist())]
        times = self._times
        if not times[0] <= t <= times[-1]:
            return 0.0, 0.0
        k = min(bisect.bisect_right(times, t) - 1, len(self._pieces) - 1)
        tau = t - times[k]
        vx, ax, jx, vy, ay, jy, sx, sy = self._pieces[k]
        return (vx + tau * (ax + tau * (jx / 2 + tau * sx / 6)),
                vy + tau * (ay + tau * (jy / 2 + tau * sy / 6)))

    def _calc_reference(self, context, output) -> None:
        reference = np.array(self._reference.Eval(context), dtype=float)
        reference[:2] += self.shift(context)
        output.SetFromVector(reference)
