"""A path clock whose rate changes smoothly, and the exact piecewise quartic that follows it.

The payload follows the base plan's path r as r(s(t)); the path clock s runs at the rate
s' = rho. A rate change from rho_a to rho_b is a ramp over W seconds,

    s'(t) = rho_a + (rho_b - rho_a) phi(u),  u = (t - t_0) / W,  phi(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7,

(:class:`RateRamp`), so s' to s'''' are continuous: the payload's velocity, acceleration,
jerk and snap change smoothly, and with them the trolley's and the swing's references
(which the acceleration decides) and the feedforward force (which the snap enters). The
force the ramp itself costs grows as (rho_b - rho_a) / W^3 (the s'''' term): a ramp of a
tenth of the rate wants about a second. After the ramp the clock runs at rho_b, and
r(s(t)) is again the base plan at a constant rate: exact (:func:`retimed_arrays`).
During the ramp r(s(t)) is not a quartic; :func:`ramp_trajectory` makes it one: pieces of
the base's spacing with the snap of r(s(t)) at their midpoints,

    d^4/dt^4 r(s) = r'''' s'^4 + 6 r''' s'^2 s'' + r'' (3 s''^2 + 4 s' s''') + r' s'''',

integrated exactly from the reference the crane is on, plus the smallest snap correction
that makes the ramp end exactly on the retimed base plan (a chain of four integrators
steered to zero error). The whole is an exact piecewise quartic with piecewise-constant
snap, continuous in position, velocity, acceleration and jerk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import files
from .mesh import Trajectory


def _phi(u: np.ndarray, order: int) -> np.ndarray:
    """The ramp shape phi (0 -> 1), its derivatives in u (order 1..3) and its integral (order -1)."""
    u = np.clip(u, 0.0, 1.0)
    return {-1: 7 * u ** 5 - 14 * u ** 6 + 10 * u ** 7 - 2.5 * u ** 8,
            0: 35 * u ** 4 - 84 * u ** 5 + 70 * u ** 6 - 20 * u ** 7,
            1: 140 * u ** 3 - 420 * u ** 4 + 420 * u ** 5 - 140 * u ** 6,
            2: 420 * u ** 2 - 1680 * u ** 3 + 2100 * u ** 4 - 840 * u ** 5,
            3: 840 * u - 5040 * u ** 2 + 8400 * u ** 3 - 4200 * u ** 4}[order]


@dataclass(frozen=True)
class RateRamp:
    """The path clock from the caller's time ``start`` [s] on: s(start) = ``tau`` [s] of the
    base plan, the rate ramping from ``rho_from`` to ``rho_to`` over ``duration`` [s], then
    constant (``duration`` 0: a constant rate ``rho_to``)."""

    start: float
    tau: float
    rho_from: float
    rho_to: float
    duration: float

    def at(self, t: float) -> tuple[float, float]:
        """(s, s') at the caller's time ``t`` >= ``start`` [s]."""
        dt, W, d = float(t) - self.start, self.duration, self.rho_to - self.rho_from
        if W <= 0.0 or dt >= W:
            return self.tau + self.rho_from * W + 0.5 * d * W + self.rho_to * (dt - W), self.rho_to
        u = dt / W
        return self.tau + self.rho_from * dt + d * W * float(_phi(u, -1)), self.rho_from + d * float(_phi(u, 0))

    def derivatives(self, dt: np.ndarray) -> np.ndarray:
        """(s, s', s'', s''', s'''') (5, ...) at ``dt`` [s] after ``start`` within the ramp."""
        W, d = self.duration, self.rho_to - self.rho_from
        u = np.asarray(dt, float) / W
        return np.stack([self.tau + self.rho_from * dt + d * W * _phi(u, -1), self.rho_from + d * _phi(u, 0),
                         d * _phi(u, 1) / W, d * _phi(u, 2) / W ** 2, d * _phi(u, 3) / W ** 3])


def composed_snap(plan: files.Plan, s: np.ndarray) -> np.ndarray:
    """The snap (..., 3) of r(s(t)) from the clock's derivatives ``s`` (5, ...) (module docstring)."""
    d = plan.derivatives_at(s[0])  # (..., 3, 5)
    s1, s2, s3, s4 = (v[..., None] for v in s[1:])
    return (d[..., 4] * s1 ** 4 + 6 * d[..., 3] * s1 ** 2 * s2 + d[..., 2] * (3 * s2 ** 2 + 4 * s1 * s3)
            + d[..., 1] * s4)


def _propagation(h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi (4, 4), Gamma (4,)) of one piece of ``h`` [s]: its end's flat state (position and
    three derivatives) is Phi x + Gamma s for its start's x and its snap s."""
    Phi = np.array([[h ** (k - i) / np.prod(np.arange(1, k - i + 1)) if k >= i else 0.0 for k in range(4)]
                    for i in range(4)])
    return Phi, np.array([h ** 4 / 24, h ** 3 / 6, h ** 2 / 2, h])


def ramp_trajectory(plan: files.Plan, ramp: RateRamp, start: np.ndarray, pieces: int,
                    after: Trajectory) -> Trajectory:
    """The exact piecewise quartic of the ramp (module docstring): ``pieces`` pieces over
    ``ramp.duration`` from the flat state ``start`` (3, 4), ending exactly on ``after`` (the
    base plan retimed at ``ramp.rho_to`` from s at the ramp's end), which follows."""
    h = ramp.duration / pieces
    mid = (np.arange(pieces) + 0.5) * h
    snap = composed_snap(plan, ramp.derivatives(mid))  # (pieces, 3)
    Phi, Gamma = _propagation(h)
    G = np.zeros((4, pieces))
    total = np.eye(4)
    for j in range(pieces - 1, -1, -1):  # G[:, j]: snap j's effect on the state at the end
        G[:, j] = total @ Gamma
        total = total @ Phi
    x0 = np.asarray(start, float).reshape(3, 4).T  # (4, 3)
    end = total @ x0 + G @ snap
    snap = snap + np.linalg.pinv(G) @ (after.flat[0].reshape(3, 4).T - end)
    flat = np.empty((pieces, 12))
    state = x0
    for j in range(pieces):
        flat[j] = state.T.reshape(12)
        state = Phi @ state + Gamma[:, None] * snap[j][None, :]
    times = np.concatenate([h * np.arange(pieces), ramp.duration + after.t])
    return Trajectory(times, np.vstack([flat, after.flat]), np.vstack([snap, after.snap]))


def retimed_arrays(plan: files.Plan, tau0: float, rho: float, until: float | None = None) -> Trajectory:
    """The rest of ``plan`` from its time ``tau0`` [s] run at the constant rate ``rho``:
    r_new(t) = r(tau0 + rho t), exactly: knots (t_i - tau0) / rho, the k-th flat derivative
    times rho^k, the snap times rho^4; the piece containing tau0 is cut there, and with
    ``until`` [s of base time] the one containing it is cut there and the rest left out."""
    t = np.asarray(plan.t, float)
    n = len(plan.snap)
    k = int(np.clip(np.searchsorted(t, tau0, side="right") - 1, 0, n - 1))
    if t[k + 1] - tau0 <= 1e-9 * max(1.0, t[-1]):  # tau0 on a knot (to rounding): start there
        k += 1
    if k >= n:
        raise ValueError(f"nothing left of the plan after {tau0} s (it ends at {t[-1]} s)")
    first = plan.derivatives_at(np.array(tau0))[:, :4] if tau0 > t[k] else plan.flat[k].reshape(3, 4)
    orders = rho ** np.arange(4)
    flat = np.vstack([first.reshape(12), plan.flat[k + 1:]]).reshape(-1, 3, 4) * orders
    times = np.concatenate([[0.0], (t[k + 1:] - tau0) / rho])
    traj = Trajectory(times, flat.reshape(-1, 12), plan.snap[k:] * rho ** 4)
    if until is None:
        return traj
    end = (float(until) - tau0) / rho
    m = max(1, int(np.searchsorted(times, end - 1e-9 * max(1.0, end), side="left")))  # the pieces kept
    last = plan.derivatives_at(np.array(float(until)))[:, :4] * orders
    return Trajectory(np.append(times[:m], end), np.vstack([traj.flat[:m], last.reshape(1, 12)]), traj.snap[:m])


def joined(first: Trajectory, then: Trajectory) -> Trajectory:
    """``then`` after ``first`` (which ends on ``then``'s first knot), as one trajectory."""
    return Trajectory(np.concatenate([first.t[:-1], first.t[-1] + then.t]), np.vstack([first.flat[:-1], then.flat]),
                      np.vstack([first.snap, then.snap]))
