"""Starts of a solve from a measured crane state: the primal guess (a plan's remaining part, or
the rest-to-rest guess of the guess stage, with its start blended into the state) and the
duals of a previous solve moved along in time.

Blending: with d(tau) the remaining part's derivatives (orders 0..4) and Delta (3, 4) the
difference between the measured start (:meth:`~.start_state.StartState.flat`, the tension
and its rate taken from the plan where it pulls, else s = g / n_z and s' = 0) and d(0) in
orders 0..3, the guess is d(tau) + phi(tau), phi the correction of least snap energy with
phi^(i)(0) = Delta_i and phi^(i)(tau_b) = 0 (i = 0..3; a degree-7 polynomial, zero after
tau_b): it starts exactly at the state and is the plan's rest after ``tau_b``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.sparse import bmat, coo_matrix, diags
from scipy.sparse.linalg import spsolve

from .. import files
from ..scenario import Scenario
from .initial_guess import Guess
from .mesh import Mesh, Trajectory
from .program_arrays import transfer_multipliers
from .start_state import StartState


def correction(delta: np.ndarray, blend: float):
    """The degree-7 polynomial phi (per axis) with phi^(i)(0) = ``delta[:, i]`` and
    phi^(i)(blend) = 0 for i = 0..3: of all such corrections the one of least snap energy
    (the integral of the squared 4th derivative), fading a start difference out over ``blend``
    [s]. Returns ``phi(tau) -> (..., 3, 5)`` (orders 0..4; zero after ``blend``)."""
    tb = float(blend)
    # phi(tau) = sum_j a_j u^j with u = tau / tb, j = 0..7: orders 0..3 at u = 0 and u = 1.
    A = np.zeros((8, 8))
    for i in range(4):
        A[i, i] = math.factorial(i)
        for j in range(i, 8):
            A[4 + i, j] = math.factorial(j) / math.factorial(j - i)
    rhs = np.zeros((8, 3))
    rhs[:4] = (np.asarray(delta, float) * tb ** np.arange(4.0)).T  # derivatives in u
    coeffs = np.linalg.solve(A, rhs)  # (8, 3)

    def phi(tau):
        u = np.asarray(tau, float) / tb
        inside = (u < 1.0)[..., None]
        out = np.zeros(u.shape + (3, 5))
        c = coeffs
        for k in range(5):
            v = np.polynomial.polynomial.polyval(np.clip(u, 0.0, 1.0), c)  # (3,) + u.shape
            out[..., k] = np.where(inside, np.moveaxis(np.asarray(v), 0, -1) / tb ** k, 0.0)
            c = np.polynomial.polynomial.polyder(c)
        return out

    return phi


def remaining_derivatives(plan: files.Plan, t0: float, T0: float):
    """``d(tau) -> (..., 3, 5)``: the plan from its time ``t0`` [s] on, stretched in time to last
    ``T0`` [s] if less of it remains (at rest at its goal after its end)."""
    remaining = max(0.0, plan.duration - t0)
    sigma = remaining / T0 if remaining > 0 else 1.0
    powers = sigma ** np.arange(5.0)

    def d(tau):
        return plan.derivatives_at(t0 + sigma * np.asarray(tau, float)) * powers

    return d


def start_tension(start: StartState, d0: np.ndarray) -> tuple[float, float]:
    """(s, s') for the guess's start: the start's pinned ones if it pins them
    (:meth:`~.start_state.StartState.pinned`), else the plan's own rope pull at that instant,
    n . (p'' - g_vec) and n . p''', where it pulls at least half of g / n_z, else (g / n_z, 0)."""
    if start.tension is not None:
        return start.tension
    g_vec = np.array([0.0, 0.0, -start.gravity])
    s = float(start.n @ (d0[:, 2] - g_vec))
    hold = start.gravity / start.n[2]
    if s < 0.5 * hold:
        return hold, 0.0
    return s, float(start.n @ d0[:, 3])


def blended_start(plan: files.Plan, t0: float, T0: float, N: int, start: StartState, blend: float) -> Trajectory:
    """The guess on N equal intervals of [0, T0]: the rest of ``plan`` from its time ``t0`` [s]
    (:func:`remaining_derivatives`) with its start blended over ``blend`` [s] into ``start``
    (module docstring). The snap of each interval is its midpoint value (the first one the
    start's pinned snap, if it pins one); the last one zero."""
    d = remaining_derivatives(plan, t0, T0)
    d0 = d(np.array(0.0))
    delta = start.flat(*start_tension(start, d0)) - d0[:, :4]  # (3, 4)
    phi = correction(delta, max(float(blend), 1e-3))

    def derivatives(tau):
        return d(tau) + phi(tau)

    t = np.linspace(0.0, T0, N + 1)
    knots = derivatives(t)
    snap = derivatives(0.5 * (t[1:] + t[:-1]))[..., 4]
    if start.snap is not None:
        snap[0] = start.snap
    snap[-1] = 0.0
    return Trajectory(t=t, flat=knots[..., :4].reshape(N + 1, 12), snap=snap)


def shift_multipliers(multipliers: tuple, old_mask: np.ndarray, old_mesh: Mesh, old_t: float, old_T: float,
                      new_mask: np.ndarray, new_mesh: Mesh, t: float, start_rows: int) -> tuple:
    """A previous solve's duals (:mod:`.program_arrays` order) moved onto a new solve that
    starts ``t - old_t`` [s] later: each new interval takes those of the old interval at the
    same time, assuming the new plan runs for what remains of the old one (``old_T`` [s], its
    duration), and the path rows' scale with the spacing ratio; ``start_rows``: the new
    problem's count of start rows (:mod:`.start_state`)."""
    No, Nn = old_mask.shape[0], new_mask.shape[0]
    elapsed = max(0.0, t - old_t)
    rest = max(old_T - elapsed, 1e-9)
    mid = elapsed + (np.arange(Nn) + 0.5) / Nn * rest
    k_old = np.clip((mid / old_T * No).astype(int), 0, No - 1)
    ratio = (rest / Nn) / (old_T / No)
    return transfer_multipliers(old_mask, multipliers, new_mask, k_old=k_old, ratio=ratio, start_rows=start_rows)


# How long [s] the guess of a plan from a crane state takes to blend from the state into the
# rest-to-rest guess from its payload position (at most a third of the guess's duration).
PLAN_BLEND = 0.5


@dataclass
class StateGuess(Guess):
    """A rest-to-rest :class:`~.initial_guess.Guess` from the payload position of a crane state
    with its start blended into that state (:func:`correction`)."""

    correction: Callable[[np.ndarray], np.ndarray] | None = None

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """Payload derivatives (..., 3, 5) at times ``t`` [s] (orders 0..4)."""
        out = super().derivatives(t)
        return out if self.correction is None else out + self.correction(np.clip(np.asarray(t, float), 0.0, self.T))


def guess_from_state(guess: Guess, start: StartState) -> StateGuess:
    """``guess`` (rest to rest from ``start``'s payload position) blended into the crane state
    ``start`` over :data:`PLAN_BLEND` (at most a third of its duration), with the tension of
    :func:`start_tension`."""
    d0 = guess.derivatives(np.array(0.0))
    delta = start.flat(*start_tension(start, d0)) - d0[:, :4]
    phi = correction(delta, min(PLAN_BLEND, guess.T / 3.0))
    fields = {f.name: getattr(guess, f.name) for f in dataclasses.fields(Guess)}
    return StateGuess(**fields, correction=phi)


def scenario_from_state(scenario: Scenario, start: StartState) -> Scenario:
    """``scenario`` with its start moved to ``start``'s payload position (the guess stage's task)."""
    return dataclasses.replace(scenario, start=[float(v) for v in start.position])


def on_the_dynamics(traj: Trajectory, scales: np.ndarray, keep_first_snap: bool = False) -> Trajectory:
    """``traj`` (equal knot intervals) moved onto the exact dynamics of piecewise-constant snap:
    per axis the knots (orders 0..3) and snaps closest to ``traj``'s in the NLP's scaled units
    (``scales`` per derivative order 0..4), with the first and last knots kept (and with
    ``keep_first_snap`` the first snap: a pinned start's) and the last snap zero, such that
    each knot follows from the one before and its interval's snap. A guess sampled from a
    plan on other knots (or blended) violates those linear rows by its snap's jumps inside
    an interval; IPOPT, whose steps from a point near the force limits are short, would
    remove that violation only slowly. One sparse least-squares (KKT) solve per axis."""
    N = len(traj.snap)
    h = float(traj.t[1] - traj.t[0])
    Phi = np.array([[h ** (j - i) / math.factorial(j - i) if j >= i else 0.0 for j in range(4)] for i in range(4)])
    Gam = np.array([h ** (4 - i) / math.factorial(4 - i) for i in range(4)])
    n = 5 * N + 4  # per axis [z_0 (4), w_0, z_1, w_1, ..., z_N (4)]
    rows, cols, vals = [], [], []
    for k in range(N):
        for i in range(4):
            r = 4 * k + i
            rows.append(r), cols.append(5 * (k + 1) + i), vals.append(1.0)
            for j in range(i, 4):
                rows.append(r), cols.append(5 * k + j), vals.append(-Phi[i, j])
            rows.append(r), cols.append(5 * k + 4), vals.append(-Gam[i])
    fixed = list(range(4)) + list(range(5 * N, 5 * N + 4)) + [5 * N - 1] + ([4] if keep_first_snap else [])
    for r, c in enumerate(fixed):
        rows.append(4 * N + r), cols.append(c), vals.append(1.0)
    A = coo_matrix((vals, (rows, cols)), shape=(4 * N + len(fixed), n)).tocsc()
    weight = np.tile(1.0 / np.asarray(scales, float) ** 2, N + 1)[:n]
    K = bmat([[diags(weight), A.T], [A, None]], format="csc")
    flat, snap = traj.flat.reshape(N + 1, 3, 4).copy(), traj.snap.copy()
    # The same KKT matrix for every axis: one factorization, the three axes as its right-hand sides.
    target = np.concatenate([np.concatenate([flat[:N], snap[:, :, None]], 2).transpose(0, 2, 1).reshape(5 * N, 3),
                             flat[N].T])  # (n, 3) per axis [z_0, w_0, z_1, ..., z_N]
    target[5 * N - 1] = 0.0
    rhs = np.concatenate([weight[:, None] * target, np.zeros((4 * N, 3)), target[fixed]])
    x = np.asarray(spsolve(K, rhs)).reshape(-1, 3)[:n]
    flat[:N] = x[:5 * N].reshape(N, 5, 3)[:, :4].transpose(0, 2, 1)
    flat[N] = x[5 * N:].T
    snap[:] = x[4:5 * N:5]
    return Trajectory(t=traj.t, flat=flat.reshape(N + 1, 12), snap=snap)
