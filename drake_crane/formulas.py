"""The scalar formulas that several numeric forms share, each written once.

Every function here is plain arithmetic on its arguments, plus the math functions it names
(``tanh``, ``sqrt``, ``atan2``), which it reads from this module's namespace. The same source
then serves each form the package needs:

* floats, numpy arrays, Drake's ``AutoDiffXd`` and ``symbolic.Expression`` (in object
  arrays): the functions as they are (numpy's functions dispatch to Drake's scalar methods);
* numba: :func:`numba_form` compiles the same code with the math functions of :mod:`math`
  (the planner's path rows in ``planning/compiled.py``, the simulator's friction law);
* CasADi ``SX``: :func:`casadi_form`, the same code with CasADi's functions.

A derived form does the same floating-point operations in the same order as the original, so
they agree to the last bit (``tests/test_formulas.py`` checks it on random inputs).

What is here (units: m, s, N):

* the second-order time jets (value, first and second derivative) of a product, a quotient,
  a square root and atan2: the Leibniz rules the flat map carries its derivatives with
  (:class:`drake_crane.flatness.Jet`, and the planner's scalar flat map below);
* the flat map's kinematics (:func:`trolley_jets`: the flat map of :mod:`drake_crane.flatness`
  and the planner's compiled path rows are this code) and the planner's form of the net hoist
  force, affine in the payload mass (:func:`hoist_force_per_mass`);
* the friction law's terms (paper eqs. 6-10): the smooth sign, the direction-blended viscous
  force, the smooth dry force of :meth:`drake_crane.friction.AxisLaw.smooth`, the planner's
  sign-shifted dry force with the band's factors, the exact law while slipping.

The dry-friction polynomial has its own module (:func:`drake_crane.polynomial.polynomial`),
written the same way.
"""

from __future__ import annotations

import math
import types

import numpy as np

# The math functions the formulas use, as numpy's (the default namespace of this module).
tanh = np.tanh
sqrt = np.sqrt
atan2 = np.arctan2

# -- second-order jets: (value, first, second time derivative) -------------------------------
def jet_mul(a0, a1, a2, b0, b1, b2):
    """The jet of a * b from the jets of a and b."""
    return a0 * b0, a1 * b0 + a0 * b1, a2 * b0 + 2.0 * a1 * b1 + a0 * b2


def jet_div(a0, a1, a2, b0, b1, b2):
    """The jet of a / b from the jets of a and b."""
    c0 = a0 / b0
    c1 = (a1 - c0 * b1) / b0
    c2 = (a2 - 2.0 * c1 * b1 - c0 * b2) / b0
    return c0, c1, c2


def jet_sqrt(a0, a1, a2):
    """The jet of sqrt(a) from the jet of a (a > 0)."""
    c0 = sqrt(a0)
    c1 = a1 / (2.0 * c0)
    c2 = (a2 - 2.0 * c1 * c1) / (2.0 * c0)
    return c0, c1, c2


def jet_atan2(y0, y1, y2, x0, x1, x2):
    """The jet of atan2(y, x) from the jets of y and x."""
    r2 = x0 * x0 + y0 * y0
    num = x0 * y1 - y0 * x1
    num_d = x0 * y2 - y0 * x2
    r2_d = 2.0 * (x0 * x1 + y0 * y1)
    return atan2(y0, x0), num / r2, (num_d * r2 - num * r2_d) / (r2 * r2)


# -- the friction law's terms ---------------------------------------------------------------
def smooth_sign(v, inv_v_eps):
    """s = tanh(v / v_eps), the optimizer's sign of the velocity v [m/s]; ``inv_v_eps`` = 1 / v_eps [s/m]."""
    return tanh(v * inv_v_eps)


def smooth_viscous(s, v, viscous_pos, viscous_neg):
    """(w+ D+ + w- D-) v [N], with w+ = (1 + s) / 2, w- = (1 - s) / 2 of the smooth sign s."""
    return (0.5 * (1.0 + s) * viscous_pos + 0.5 * (1.0 - s) * viscous_neg) * v


def smooth_dry(s, c_pos, c_neg):
    """s (w+ C_pos + w- C_neg) [N]: the dry force of the smooth law (``AxisLaw.smooth``)."""
    return s * (0.5 * (1.0 + s) * c_pos + 0.5 * (1.0 - s) * c_neg)


def shifted_dry(su, c_pos, c_neg, k_pos, k_neg):
    """w+(su) k+ C_pos - w-(su) k- C_neg [N]: the dry force of the planner's force rows, with
    su = tanh((v +- shift) / v_eps) (the conservative sign of an upper or lower limit) and the
    dry factors k+, k- of the friction band (``PathSpec.dry_factors``)."""
    return 0.5 * (1.0 + su) * (k_pos * c_pos) - 0.5 * (1.0 - su) * (k_neg * c_neg)


def slipping(v, c_pos, c_neg, viscous_pos, viscous_neg):
    """(D+ v + C_pos, D- v - C_neg) [N]: the exact law while slipping toward + and toward -."""
    return viscous_pos * v + c_pos, viscous_neg * v - c_neg


# -- the planner's flat map on scalars -------------------------------------------------------
def trolley_jets(D, g):
    """The jets of x_t, y_t, L, alpha and beta from the payload derivatives ``D`` (15 scalars
    or arrays: axis-major orders 0..4) [m, m/s, ...] and gravity ``g`` [m/s^2]: the kinematic
    part of the flat map (what :func:`drake_crane.flatness.trolley_coordinates` returns as
    ``Jet``s). Returns (xt0, xt1, xt2, yt0, yt1, yt2, L0, L1, L2, al0, al1, al2, be0, be1, be2)."""
    qx0, qx1, qx2 = D[2], D[3], D[4]
    qy0, qy1, qy2 = D[7], D[8], D[9]
    qz0, qz1, qz2 = D[12] + g, D[13], D[14]
    xp0, xp1, xp2 = D[0], D[1], D[2]
    yp0, yp1, yp2 = D[5], D[6], D[7]
    zp0, zp1, zp2 = D[10], D[11], D[12]
    a0, a1, a2 = jet_mul(qx0, qx1, qx2, qx0, qx1, qx2)
    b0, b1, b2 = jet_mul(qz0, qz1, qz2, qz0, qz1, qz2)
    h0, h1, h2 = jet_sqrt(a0 + b0, a1 + b1, a2 + b2)  # horizontal
    c0, c1, c2 = jet_mul(qy0, qy1, qy2, qy0, qy1, qy2)
    n0, n1, n2 = jet_sqrt(a0 + c0 + b0, a1 + c1 + b1, a2 + c2 + b2)  # |q|
    r0, r1, r2 = jet_div(qx0, qx1, qx2, qz0, qz1, qz2)
    t0, t1, t2 = jet_mul(zp0, zp1, zp2, r0, r1, r2)
    xt0, xt1, xt2 = xp0 - t0, xp1 - t1, xp2 - t2
    r0, r1, r2 = jet_div(qy0, qy1, qy2, qz0, qz1, qz2)
    t0, t1, t2 = jet_mul(zp0, zp1, zp2, r0, r1, r2)
    yt0, yt1, yt2 = yp0 - t0, yp1 - t1, yp2 - t2
    t0, t1, t2 = jet_mul(zp0, zp1, zp2, n0, n1, n2)
    L0, L1, L2 = jet_div(-t0, -t1, -t2, qz0, qz1, qz2)
    al0, al1, al2 = jet_atan2(h0, h1, h2, -qy0, -qy1, -qy2)
    be0, be1, be2 = jet_atan2(-qx0, -qx1, -qx2, qz0, qz1, qz2)
    return xt0, xt1, xt2, yt0, yt1, yt2, L0, L1, L2, al0, al1, al2, be0, be1, be2


def hoist_force_per_mass(L0, L2, xt2, yt2, al1, be1, sa, ca, sb, cb, g):
    """(P - J_l L'') / m_p [N/kg], with P = F_l - f_l the net hoist force (eq. 3,
    :func:`drake_crane.dynamics.net_hoist_force`): P is affine in the payload mass along a
    fixed flat path, P = J_l L'' + m_p (this). ``sa`` ... ``cb``: sin/cos of alpha and beta."""
    return L2 + yt2 * ca + xt2 * sa * sb - (L0 * (al1 * al1 + be1 * be1 * sa * sa) + g * cb * sa)


# -- the forms ------------------------------------------------------------------------------
_SHARED = ("jet_mul", "jet_div", "jet_sqrt", "jet_atan2", "smooth_sign", "smooth_viscous", "smooth_dry",
           "shifted_dry", "slipping", "trolley_jets", "hoist_force_per_mass")
_FORMS: dict = {}


def _math(kind: str) -> dict:
    if kind in ("math", "numba"):
        return {"tanh": math.tanh, "sqrt": math.sqrt, "atan2": math.atan2}
    import casadi as ca

    return {"tanh": ca.tanh, "sqrt": ca.sqrt, "atan2": ca.atan2}


def _form(fn, kind: str):
    """``fn``'s own code with the math functions of ``kind`` ("math": :mod:`math`'s; "numba":
    those, compiled; "casadi": CasADi's) and, for the formulas it calls, their forms of the
    same kind."""
    key = (fn.__module__, fn.__qualname__, kind)
    if key not in _FORMS:
        scope = dict(fn.__globals__)
        scope.update({name: f for name, f in _math(kind).items() if name in fn.__code__.co_names})
        for name in fn.__code__.co_names:
            if name in _SHARED and fn.__globals__.get(name) is globals()[name]:
                scope[name] = _form(globals()[name], kind)
        same = types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__, fn.__closure__)
        if kind == "numba":
            from numba import njit

            same = njit(cache=True, inline="always")(same)
        _FORMS[key] = same
    return _FORMS[key]


def numba_form(fn):
    """``numba.njit`` of ``fn``'s own code (math functions from :mod:`math`; cached on disk,
    inlined into its callers)."""
    return _form(fn, "numba")


def math_form(fn):
    """``fn``'s own code with :mod:`math`'s functions, run by Python: what :func:`numba_form`
    compiles (the tests compare the two)."""
    return _form(fn, "math")


def casadi_form(fn):
    """``fn``'s own code with CasADi's math functions (for ``casadi.SX`` arguments)."""
    return _form(fn, "casadi")
