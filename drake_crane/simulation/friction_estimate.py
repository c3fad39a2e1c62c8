"""The dry friction a running crane shows, estimated online (``ReplanOptions.learn_friction``,
``simulate --replan HZ --replan-learn-friction``): one scale per axis of the model's dry
friction, for the replans to plan with.

Samples: the measured 10-state and the applied (saturated) forces every ``SAMPLE_PERIOD``.
Between two samples the accelerations are the velocities' difference over the period, and
eqs. (1)-(3) solved for the friction (:func:`~drake_crane.dynamics.friction_forces`, the
identification's equations) at the interval's mean state and mean force give that interval's
mean friction f_a of each axis a (x, y, hoist). Where an axis slips over the whole interval
(both samples faster than ``V_SLIP`` in the same direction; a stuck axis's friction is a
reaction force, not the friction law), the model's law there, f_a = D_a v + s_a sign(v) C_a(q, sign v)
(its viscous part D_a v and dry magnitude C_a, :meth:`~drake_crane.friction.AxisLaw.slipping`),
is fitted by least squares in the one unknown s_a over all such intervals so far:

    s_a = sum(r d) / sum(d^2),    r = f_a - D_a v,    d = sign(v) C_a(q, sign v),

used once the axis slipped for ``MIN_SAMPLES`` intervals and clipped to ``SCALE_RANGE``
(until then 1: the model's friction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import friction_forces
from ..friction import FrictionLaws
from ..scenario import Crane

SAMPLE_PERIOD = 0.01  # [s]
V_SLIP = 0.01  # an axis slips above this speed [m/s]
MIN_SAMPLES = 20  # slipping intervals per axis before its scale is used
SCALE_RANGE = (0.2, 3.0)


@dataclass(frozen=True)
class FrictionEstimate:
    """The running least-squares sums per axis (x, y, hoist): ``rd`` = sum(r d) [N^2],
    ``dd`` = sum(d^2) [N^2], ``count`` (slipping intervals), and the last sample (time [s],
    10-state, applied forces [N]) the next interval starts from."""

    rd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    count: tuple[int, int, int] = (0, 0, 0)
    last: tuple[float, np.ndarray, np.ndarray] | None = None

    def __deepcopy__(self, memo):  # immutable (Drake copies the state)
        return self

    def scales(self) -> np.ndarray:
        """(s_x, s_y, s_l): the fitted scales, 1 for an axis with fewer than ``MIN_SAMPLES``."""
        out = np.ones(3)
        for k in range(3):
            if self.count[k] >= MIN_SAMPLES and self.dd[k] > 0.0:
                out[k] = np.clip(self.rd[k] / self.dd[k], *SCALE_RANGE)
        return out

    def sampled(self, t: float, state: np.ndarray, force: np.ndarray, crane: Crane, laws: FrictionLaws,
                exact_rope_reaction: bool) -> "FrictionEstimate":
        """The estimate with the sample (``state``, ``force``) at ``t`` [s] added."""
        state, force = np.array(state, float), np.array(force, float)
        rd, dd, count = list(self.rd), list(self.dd), list(self.count)
        if self.last is not None and t > self.last[0]:
            t0, x0, u0 = self.last
            h = t - t0
            mean = 0.5 * (x0 + state)
            q, qd = mean[0:6:2][None, :], mean[1:6:2][None, :]
            qdd = ((state[1:6:2] - x0[1:6:2]) / h)[None, :]
            angles, rates = mean[6:10:2][None, :], mean[7:10:2][None, :]
            f = friction_forces(crane, q, qd, qdd, angles, rates, (0.5 * (u0 + force))[None, :],
                                exact_rope_reaction)[0]
            for k, law in enumerate(laws.axes):
                v0, v1 = x0[2 * k + 1], state[2 * k + 1]
                if min(abs(v0), abs(v1)) <= V_SLIP or v0 * v1 <= 0.0:
                    continue
                sign = 1.0 if v1 > 0.0 else -1.0
                dry, viscous = law.slipping(float(q[0, k]), sign)
                d = sign * float(dry)
                r = float(f[k]) - viscous * float(qd[0, k])
                rd[k] += r * d
                dd[k] += d * d
                count[k] += 1
        return FrictionEstimate(tuple(rd), tuple(dd), tuple(count), (float(t), state, force))
