"""The compiled (numba) hot path of the stick-slip plant: the accelerations as an affine
function of the friction forces, and the dynamics under a stick/slip mode set solved on
scalars (``_resolved_law_into``: state derivative, friction, break-away margins). See
``stick_slip.py`` for the mode logic these serve."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numba import njit, typeof

from ..scenario import Crane
from .friction_law import law_vector_into

NO_MARGIN = 1e30  # margin reported for a slipping axis [N]


def compiled_entry(dispatcher, *args):
    """The compiled entry of numba ``dispatcher`` for the types of ``args`` (it is compiled or
    loaded for them first). Calling it skips the dispatcher's per-call type resolution of
    every argument (about 0.6 of 1.3 us on the plant's seven-argument solve); the caller
    must pass exactly these types. Falls back to the dispatcher if numba exposes no entry."""
    dispatcher(*args)
    overload = dispatcher.overloads.get(tuple(typeof(a) for a in args))
    return dispatcher if overload is None else overload.entry_point


def _crane_constants(crane: Crane) -> tuple[float, float, float, float, float]:
    """(g, m_p, J_l, 1 / M_x, 1 / M_y) of a crane: the constants of the hot path."""
    return (float(crane.gravity), float(crane.mass_payload), float(crane.inertia_hoist),
            1.0 / crane.mass_x, 1.0 / crane.mass_y)


@njit(cache=True)
def _affine(constants: tuple[float, ...], state: np.ndarray, exact_rope_reaction: bool) -> tuple[float, ...]:
    """The affine map of :func:`affine_accelerations` as one flat tuple
    ``(c (5), B row by row (15))`` (compiled: the simulator's hot path)."""
    g, m_p, J_l, xx, yy = constants
    L, Ld, a, ad, b, bd = state[4], state[5], state[6], state[7], state[8], state[9]
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    s1 = sa * sb
    # Each acceleration as constant (..0) and coefficients of G_x, G_y, G_l (..x, ..y, ..l).
    xl = -s1 * xx  # x_t'' = xx G_x + xl G_l (paper form)
    yl = -ca * yy  # y_t'' = yy G_y + yl G_l
    n0 = m_p * L * (ad * ad + bd * bd * sa * sa) + m_p * g * cb * sa  # eq. (3) numerator
    nx, ny, nl = -m_p * s1 * xx, -m_p * ca * yy, 1.0 - m_p * (ca * yl + s1 * xl)
    if exact_rope_reaction:
        k_x, k_y = J_l * s1 * xx, J_l * ca * yy
        inv = 1.0 / ((m_p + J_l) + m_p * (ca * k_y + s1 * k_x))
        L0, Lx, Ly, Ll = n0 * inv, nx * inv, ny * inv, nl * inv
        X0, Xx, Xy, Xl = k_x * L0, xx + k_x * Lx, k_x * Ly, xl + k_x * Ll
        Y0, Yx, Yy, Yl = k_y * L0, k_y * Lx, yy + k_y * Ly, yl + k_y * Ll
    else:
        inv = 1.0 / (m_p + J_l)
        L0, Lx, Ly, Ll = n0 * inv, nx * inv, ny * inv, nl * inv
        X0, Xx, Xy, Xl = 0.0, xx, 0.0, xl
        Y0, Yx, Yy, Yl = 0.0, 0.0, yy, yl
    pa, pb = sa / L, ca * sb / L  # alpha'' = pa y_t'' - pb x_t'' + ...
    A0 = pa * Y0 - pb * X0 + (g * ca * cb + L * bd * bd * ca * sa - 2.0 * Ld * ad) / L
    q = -cb / (L * sa)  # beta'' = q x_t'' + ...
    B0 = q * X0 + (-g * sb - 2.0 * Ld * bd * sa - 2.0 * L * ad * bd * ca) / (L * sa)
    return (X0, Y0, L0, A0, B0, Xx, Xy, Xl, Yx, Yy, Yl, Lx, Ly, Ll,
            pa * Yx - pb * Xx, pa * Yy - pb * Xy, pa * Yl - pb * Xl, q * Xx, q * Xy, q * Xl)


def affine_accelerations(crane: Crane, state: Sequence[float], exact_rope_reaction: bool
                         ) -> tuple[list[float], list[list[float]]]:
    """``dynamics.accelerations`` as an affine map of the net forces G = F - f (floats).

    Returns (c, B) with accelerations ``acc = c + B @ G``, acc = (x_t'', y_t'', L'',
    alpha'', beta''), G = (F_x - f_x, F_y - f_y, F_l - f_l). Same equations as
    ``dynamics.accelerations`` (checked against it in the tests), written with ``math`` on
    Python floats because it is the simulator's hot path.
    """
    r = _affine(_crane_constants(crane), np.asarray(state, dtype=float), bool(exact_rope_reaction))
    return list(r[:5]), [list(r[5 + 3 * i:8 + 3 * i]) for i in range(5)]


@njit(cache=True)
def _solve2(a: float, c: float, d: float, e: float, b0: float, b1: float) -> tuple[float, float]:
    """Solve [[a, c], [d, e]] s = [b0, b1] (Cramer's rule; the matrices are well conditioned:
    they are minus the inverse-mass coupling of the stuck axes)."""
    det = a * e - c * d
    return (b0 * e - c * b1) / det, (a * b1 - d * b0) / det


@njit(cache=True)
def _solve3(a: float, c: float, d: float, e: float, f: float, g: float, h: float, i: float, j: float,
            b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """Solve [[a, c, d], [e, f, g], [h, i, j]] s = [b0, b1, b2] (Cramer's rule)."""
    m1, m2, m3 = f * j - g * i, e * j - g * h, e * i - f * h
    det = a * m1 - c * m2 + d * m3
    x0 = (b0 * m1 - c * (b1 * j - g * b2) + d * (b1 * i - f * b2)) / det
    x1 = (a * (b1 * j - g * b2) - b0 * m2 + d * (e * b2 - b1 * h)) / det
    x2 = (a * (f * b2 - b1 * i) - c * (e * b2 - b1 * h) + b0 * m3) / det
    return x0, x1, x2


@njit(cache=True)
def _resolved_into(constants: tuple[float, ...], state: np.ndarray, actuation: np.ndarray,
                   table: np.ndarray, modes: np.ndarray, exact_rope_reaction: bool, out: np.ndarray) -> None:
    """:func:`_resolved_law_into` with the law evaluated at ``state`` from its packed ``table``
    (:class:`~.friction_law.CompiledFrictionLaw`). Writes into ``out`` (19,): an array made
    in Python is cheaper than one returned by compiled code."""
    law = np.empty(12)
    law_vector_into(state, table, law)
    _resolved_law_into(constants, state, actuation, law, modes, exact_rope_reaction, out)


@njit(cache=True)
def _resolved_law(constants: tuple[float, ...], state: np.ndarray, actuation: np.ndarray,
                  law: np.ndarray, modes: np.ndarray, exact_rope_reaction: bool) -> np.ndarray:
    """:func:`_resolved_law_into` as a new array."""
    out = np.empty(19)
    _resolved_law_into(constants, state, actuation, law, modes, exact_rope_reaction, out)
    return out


@njit(cache=True)
def _resolved_law_into(constants: tuple[float, ...], state: np.ndarray, actuation: np.ndarray,
                       law: np.ndarray, modes: np.ndarray, exact_rope_reaction: bool, out: np.ndarray) -> None:
    """The constrained dynamics under ``modes`` into ``out``: state derivative (10), friction
    (3), break-away margins (6). See :func:`constrained_dynamics` (the same numbers); written
    out per stuck set on scalars and compiled (the simulator's hot path: a Python version
    of the same code took ~15 % of a closed-loop run)."""
    (X0, Y0, L0, A0, B0, Xx, Xy, Xl, Yx, Yy, Yl, Lx, Ly, Ll, Ax, Ay, Al, Bx, By, Bl
     ) = _affine(constants, state, exact_rope_reaction)
    mx, my, ml = modes[0], modes[1], modes[2]
    # Slipping axes take the law's friction for their direction; stuck ones 0 for now.
    fx = law[2] if mx > 0 else law[3] if mx < 0 else 0.0
    fy = law[6] if my > 0 else law[7] if my < 0 else 0.0
    fl = law[10] if ml > 0 else law[11] if ml < 0 else 0.0
    Gx, Gy, Gl = actuation[0] - fx, actuation[1] - fy, actuation[2] - fl
    ax = X0 + Xx * Gx + Xy * Gy + Xl * Gl
    ay = Y0 + Yx * Gx + Yy * Gy + Yl * Gl
    al = L0 + Lx * Gx + Ly * Gy + Ll * Gl
    aa = A0 + Ax * Gx + Ay * Gy + Al * Gl
    ab = B0 + Bx * Gx + By * Gy + Bl * Gl
    sx, sy, sl = mx == 0, my == 0, ml == 0
    out[13:19] = NO_MARGIN
    if not (sx or sy or sl):
        out[0], out[1], out[2], out[3], out[4] = state[1], ax, state[3], ay, state[5]
        out[5], out[6], out[7], out[8], out[9] = al, state[7], aa, state[9], ab
        out[10], out[11], out[12] = fx, fy, fl
        return
    # Stuck friction: acc_i = r_i - sum_{k stuck} B_ik f_k with r the accelerations above
    # (zero stuck friction); solve acc_k = 0 for the stuck k.
    if sx and sy and sl:
        fx, fy, fl = _solve3(Xx, Xy, Xl, Yx, Yy, Yl, Lx, Ly, Ll, ax, ay, al)
    elif sx and sy:
        fx, fy = _solve2(Xx, Xy, Yx, Yy, ax, ay)
    elif sx and sl:
        fx, fl = _solve2(Xx, Xl, Lx, Ll, ax, al)
    elif sy and sl:
        fy, fl = _solve2(Yy, Yl, Ly, Ll, ay, al)
    elif sx:
        fx = ax / Xx
    elif sy:
        fy = ay / Yy
    else:
        fl = al / Ll
    # Subtract the stuck forces' contributions (x, then y, then hoist).
    if sx:
        ax, ay, al, aa, ab = ax - Xx * fx, ay - Yx * fx, al - Lx * fx, aa - Ax * fx, ab - Bx * fx
    if sy:
        ax, ay, al, aa, ab = ax - Xy * fy, ay - Yy * fy, al - Ly * fy, aa - Ay * fy, ab - By * fy
    if sl:
        ax, ay, al, aa, ab = ax - Xl * fl, ay - Yl * fl, al - Ll * fl, aa - Al * fl, ab - Bl * fl
    out[0], out[1], out[2], out[3], out[4] = state[1], ax, state[3], ay, state[5]
    out[5], out[6], out[7], out[8], out[9] = al, state[7], aa, state[9], ab
    out[10], out[11], out[12] = fx, fy, fl
    # A stuck axis is exactly still: position derivative and acceleration exactly 0.
    if sx:
        out[0] = out[1] = 0.0
        out[13], out[14] = law[0] - fx, law[1] + fx
    if sy:
        out[2] = out[3] = 0.0
        out[15], out[16] = law[4] - fy, law[5] + fy
    if sl:
        out[4] = out[5] = 0.0
        out[17], out[18] = law[8] - fl, law[9] + fl
