"""Crane kinematics and the Euler-Lagrange equations of motion (paper eqs. 1-5, read as docs/PAPER_NOTES.md says).

Scalar-generic: every function works on floats, numpy arrays (elementwise, vectorized
over samples), ``AutoDiffXd`` and ``symbolic.Expression``.

State order (FORMAT.md): ``[x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta, beta']``.
Geometry: trolley at ``[x_t, y_t, 0]``, payload at
``[x_t + L sin(a) sin(b), y_t + L cos(a), -L sin(a) cos(b)]``; at rest alpha = pi/2, beta = 0.
"""

from __future__ import annotations

import numpy as np

from .scenario import Crane

STATE_NAMES = ("x_t", "x_t_dot", "y_t", "y_t_dot", "L", "L_dot",
               "alpha", "alpha_dot", "beta", "beta_dot")
STATE_SIZE = 10
REST_ALPHA = np.pi / 2


def payload_position(x_t, y_t, L, alpha, beta):
    """Payload position (x_p, y_p, z_p) [m] from the generalized coordinates."""
    sa = np.sin(alpha)
    return (x_t + L * sa * np.sin(beta), y_t + L * np.cos(alpha), -L * sa * np.cos(beta))


def payload_position_from_state(state: np.ndarray) -> np.ndarray:
    """Payload position [m], shape (..., 3), from plant states (..., 10) (float arrays)."""
    s = np.asarray(state)
    return np.stack(payload_position(s[..., 0], s[..., 2], s[..., 4], s[..., 6], s[..., 8]), axis=-1)


def payload_velocity_from_state(state: np.ndarray) -> np.ndarray:
    """Payload velocity [m/s], shape (..., 3), from plant states (..., 10) (float arrays)."""
    s = np.asarray(state)
    L, L_dot, a, a_dot, b, b_dot = (s[..., i] for i in range(4, 10))
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    return np.stack([s[..., 1] + L_dot * sa * sb + L * (ca * sb * a_dot + sa * cb * b_dot),
                     s[..., 3] + L_dot * ca - L * sa * a_dot,
                     -L_dot * sa * cb - L * (ca * cb * a_dot - sa * sb * b_dot)], axis=-1)


def rest_state(payload: np.ndarray) -> np.ndarray:
    """The plant state at rest with the payload at ``payload`` (z < 0) [m]."""
    x, y, z = (float(v) for v in payload)
    return np.array([x, 0.0, y, 0.0, -z, 0.0, REST_ALPHA, 0.0, 0.0, 0.0])


def radial_force(m_p: float, g: float, L, alpha_dot, beta_dot, sa, cb):
    """The rope-direction terms of eq. (3): m_p L (alpha'^2 + beta'^2 sin^2 alpha) + m_p g cos(beta) sin(alpha) [N]."""
    return m_p * L * (alpha_dot * alpha_dot + beta_dot * beta_dot * sa * sa) + m_p * g * cb * sa


def net_hoist_force(crane: Crane, L, L_ddot, x_t_ddot, y_t_ddot, alpha_dot, beta_dot, sa, ca, sb, cb):
    """Eq. (3) solved for the net hoist force P = F_l - f_l [N] (used by the flat map and
    by the identification); ``sa`` ... ``cb``: sin/cos of alpha and beta."""
    m_p, J_l = crane.mass_payload, crane.inertia_hoist
    radial = radial_force(m_p, crane.gravity, L, alpha_dot, beta_dot, sa, cb)
    return (m_p + J_l) * L_ddot + m_p * (y_t_ddot * ca + x_t_ddot * sa * sb) - radial


def rope_reaction(crane: Crane, P, L_ddot, exact_rope_reaction: bool = False):
    """The rope reaction in eqs. (1)-(2) [N]: P (the paper's form) or P - J_l L'' (the exact form, docs/PAPER_NOTES.md)."""
    return P - crane.inertia_hoist * L_ddot if exact_rope_reaction else P


def friction_forces(crane: Crane, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, angles: np.ndarray,
                    rates: np.ndarray, forces: np.ndarray, exact_rope_reaction: bool = False) -> np.ndarray:
    """Friction (f_x, f_y, f_l) (M, 3) [N] from eqs. (1)-(3) solved for it, given the positions
    ``q``, rates ``qd`` and accelerations ``qdd`` (M, 3) of (x_t, y_t, L), the swing angles and
    their rates (M, 2) and the applied forces (M, 3): eq. (3) gives the net hoist force
    P = F_l - f_l, so f_l = F_l - P; eqs. (1)-(2) give f_x = F_x - M_x x_t'' - R sin(a) sin(b) and
    f_y = F_y - M_y y_t'' - R cos(a), with R the rope reaction (:func:`rope_reaction`). Used by
    the identification and by the replanning's online friction estimate."""
    a, b = angles[:, 0], angles[:, 1]
    ad, bd = rates[:, 0], rates[:, 1]
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    xdd, ydd, Ldd = qdd[:, 0], qdd[:, 1], qdd[:, 2]
    L = q[:, 2]
    P = net_hoist_force(crane, L, Ldd, xdd, ydd, ad, bd, sa, ca, sb, cb)  # eq. (3): F_l - f_l
    R = rope_reaction(crane, P, Ldd, exact_rope_reaction)
    f_x = forces[:, 0] - crane.mass_x * xdd - R * sa * sb
    f_y = forces[:, 1] - crane.mass_y * ydd - R * ca
    f_l = forces[:, 2] - P
    return np.column_stack([f_x, f_y, f_l])


def swing_accelerations(g: float, L, L_dot, alpha_dot, beta_dot, sa, ca, sb, cb, x_t_ddot, y_t_ddot):
    """(alpha'', beta'') [rad/s^2] of eqs. (4)-(5), which do not involve friction; ``sa`` ...
    ``cb``: sin/cos of alpha and beta. Scalar-generic like the rest of this module."""
    xdd, ydd, Ld, ad, bd = x_t_ddot, y_t_ddot, L_dot, alpha_dot, beta_dot
    add = (ydd * sa - xdd * ca * sb + g * ca * cb + L * bd * bd * ca * sa - 2.0 * Ld * ad) / L
    bdd = (-g * sb - xdd * cb - 2.0 * Ld * bd * sa - 2.0 * L * ad * bd * ca) / (L * sa)
    return add, bdd


def accelerations(crane: Crane, state, actuation, friction, *, exact_rope_reaction: bool = False):
    """Accelerations (x_t'', y_t'', L'', alpha'', beta'') of eqs. (1)-(5).

    ``actuation`` = (F_x, F_y, F_l) [N], ``friction`` = (f_x, f_y, f_l) [N].
    With ``exact_rope_reaction`` the rope reaction in eqs. (1)-(2) is
    ``F_l - f_l - J_l L''`` (docs/PAPER_NOTES.md, "The rope reaction"), which makes (1)-(3) a coupled linear system in
    (x_t'', y_t'', L''); solved here in closed form. The default is the paper's form.
    """
    x_t, xd, y_t, yd, L, Ld, a, ad, b, bd = (state[i] for i in range(10))
    F_x, F_y, F_l = actuation[0], actuation[1], actuation[2]
    f_x, f_y, f_l = friction[0], friction[1], friction[2]
    g, m_p, J_l = crane.gravity, crane.mass_payload, crane.inertia_hoist
    M_x, M_y = crane.mass_x, crane.mass_y
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    P = F_l - f_l  # net hoist force
    xdd0 = (F_x - f_x - P * sa * sb) * (1.0 / M_x)
    ydd0 = (F_y - f_y - P * ca) * (1.0 / M_y)
    radial = radial_force(m_p, g, L, ad, bd, sa, cb)
    if exact_rope_reaction:
        # x'' = xdd0 + J_l sa sb L''/M_x, y'' = ydd0 + J_l ca L''/M_y substituted into (3).
        k_x = J_l * sa * sb * (1.0 / M_x)
        k_y = J_l * ca * (1.0 / M_y)
        lhs = (m_p + J_l) + m_p * (ca * k_y + sa * sb * k_x)
        Ldd = (P - m_p * (ydd0 * ca + xdd0 * sa * sb) + radial) / lhs
        xdd = xdd0 + k_x * Ldd
        ydd = ydd0 + k_y * Ldd
    else:
        xdd, ydd = xdd0, ydd0
        Ldd = (P - m_p * (ydd * ca + xdd * sa * sb) + radial) * (1.0 / (m_p + J_l))
    add, bdd = swing_accelerations(g, L, Ld, ad, bd, sa, ca, sb, cb, xdd, ydd)
    return xdd, ydd, Ldd, add, bdd


def state_derivative(crane: Crane, state, actuation, friction, *, exact_rope_reaction: bool = False):
    """Time derivative of the 10-state as a list (same scalar type as the inputs)."""
    xdd, ydd, Ldd, add, bdd = accelerations(crane, state, actuation, friction,
                                            exact_rope_reaction=exact_rope_reaction)
    return [state[1], xdd, state[3], ydd, state[5], Ldd, state[7], add, state[9], bdd]
