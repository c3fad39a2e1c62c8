"""From a motion log to friction samples: smoothing differentiation, swing reconstruction
and the equations of motion (paper eqs. 1-5) solved for the friction forces.

* Sampling: a log whose steps vary by more than 1 % of the median step is linearly
  resampled to the median step first (``scipy.signal.savgol_filter`` needs uniform samples).
* Derivatives: Savitzky-Golay (local cubic over ``window`` seconds): q, q', q'' of x_t, y_t,
  L and of the angles. The forces get the same smoothing, so both sides of the equations of
  motion see the same filter (a force or acceleration jump is blurred alike on both).
* Angles not logged: alpha and beta are reconstructed by integrating eqs. (4)-(5) (which do
  not involve friction) driven by the smoothed x_t'', y_t'', L, L', from rest (alpha = pi/2,
  beta = 0, no swing rates) at the first sample.
* Friction: eq. (3) gives the net hoist force P = F_l - f_l from the logged state (the rope
  reaction); then f_l = F_l - P and, from eqs. (1)-(2), f_x = F_x - M_x x_t'' - R sin(a) sin(b),
  f_y = F_y - M_y y_t'' - R cos(a), with R = P (paper form, the default of the planner
  and the simulator) or R = P - J_l L'' (``exact_rope_reaction``, docs/PAPER_NOTES.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from ..dynamics import REST_ALPHA, friction_forces, swing_accelerations
from ..scenario import Crane
from .log import LogError, MotionLog

POLYORDER = 3
DEFAULT_WINDOW = 0.25  # Savitzky-Golay window [s]


@dataclass
class FrictionSamples:
    """Per sample of one log: time (M,) [s], positions/velocities/accelerations of
    (x_t, y_t, L) (M, 3) [m, m/s, m/s^2], angles (M, 2) [rad], friction (f_x, f_y, f_l) (M, 3) [N]."""

    source: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    angles: np.ndarray
    friction: np.ndarray
    angles_logged: bool
    window: int  # samples in the smoothing window
    resampled: bool


def uniform(log: MotionLog) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, bool]:
    """(t, q, angles, forces, resampled) on a uniform time grid (the median step)."""
    steps = np.diff(log.t)
    dt = float(np.median(steps))
    if np.max(np.abs(steps - dt)) <= 0.01 * dt:
        return log.t, log.q, log.angles, log.forces, False
    t = log.t[0] + dt * np.arange(int(np.floor(log.duration / dt + 1e-9)) + 1)

    def resample(a):
        return None if a is None else np.column_stack([np.interp(t, log.t, c) for c in a.T])

    return t, resample(log.q), resample(log.angles), resample(log.forces), True


def window_samples(window: float, dt: float, n: int, source: str) -> int:
    """The odd number of samples of a ``window``-second Savitzky-Golay window."""
    w = max(int(round(window / dt)) | 1, POLYORDER + 2)  # odd, longer than the cubic
    if w > n:
        raise LogError(f"too short: {n} samples, fewer than the smoothing window of {w} samples "
                       f"({window:g} s)", source=source)
    return w


def smooth(a: np.ndarray, w: int, dt: float, deriv: int = 0) -> np.ndarray:
    """Savitzky-Golay smoothing / derivative along the samples (axis 0)."""
    return savgol_filter(a, w, POLYORDER, deriv=deriv, delta=dt, axis=0, mode="interp")


def reconstruct_angles(crane: Crane, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                       qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing (alpha, beta), rates and accelerations (M, 2) each, from eqs. (4)-(5) driven by
    the trolley accelerations and the rope length, from rest at ``t[0]``.

    Classic RK4 on the (uniform) sample grid, inputs linear between samples (the
    half-step value is the mean of the two samples); the step is far below the swing period.
    """
    g = crane.gravity
    xdd, ydd, L, Ld = (np.asarray(c, float).tolist() for c in (qdd[:, 0], qdd[:, 1], q[:, 2], qd[:, 2]))

    def rates(u, y):
        x2, y2, l, l1 = u
        a, ad, b, bd = y
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        add, bdd = swing_accelerations(g, l, l1, ad, bd, sa, ca, sb, cb, x2, y2)
        return ad, add, bd, bdd

    n = len(t)
    out = np.empty((n, 4))
    acc = np.empty((n, 2))
    y = (REST_ALPHA, 0.0, 0.0, 0.0)
    for i in range(n):
        out[i] = y
        u0 = (xdd[i], ydd[i], L[i], Ld[i])
        k1 = rates(u0, y)
        acc[i] = k1[1], k1[3]
        if i == n - 1:
            break
        h = float(t[i + 1] - t[i])
        u1 = (xdd[i + 1], ydd[i + 1], L[i + 1], Ld[i + 1])
        um = tuple(0.5 * (p + r) for p, r in zip(u0, u1))
        k2 = rates(um, tuple(v + 0.5 * h * k for v, k in zip(y, k1)))
        k3 = rates(um, tuple(v + 0.5 * h * k for v, k in zip(y, k2)))
        k4 = rates(u1, tuple(v + h * k for v, k in zip(y, k3)))
        y = tuple(v + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for v, a, b, c, d in zip(y, k1, k2, k3, k4))
    return out[:, [0, 2]], out[:, [1, 3]], acc


def friction_samples(crane: Crane, log: MotionLog, window: float = DEFAULT_WINDOW,
                     exact_rope_reaction: bool = False) -> FrictionSamples:
    """Smoothed motion and friction samples of one log (module docstring)."""
    t, q_raw, angles_raw, forces_raw, resampled = uniform(log)
    dt = float(t[1] - t[0])
    w = window_samples(window, dt, len(t), log.source)
    q, qd, qdd = (smooth(q_raw, w, dt, k) for k in range(3))
    forces = smooth(forces_raw, w, dt)
    if angles_raw is not None:
        angles, rates = smooth(angles_raw, w, dt), smooth(angles_raw, w, dt, 1)
    else:
        angles, rates, _ = reconstruct_angles(crane, t, q, qd, qdd)
    friction = friction_forces(crane, q, qd, qdd, angles, rates, forces, exact_rope_reaction)
    return FrictionSamples(source=log.source, t=t, q=q, qd=qd, qdd=qdd, angles=angles, friction=friction,
                           angles_logged=angles_raw is not None, window=w, resampled=resampled)
