"""The Hessian of the path rows' part of the Lagrangian, sum_r lambda_r d2 g_r / dV2, one
16 x 16 block per interval (w.r.t. its scaled locals V), for IPOPT's exact-Hessian mode on
the MUMPS path (:mod:`.program_arrays`).

How, per sample of an interval (the same samples and rows as :mod:`.compiled`):

1. the flat map's force, trolley, rope and tension outputs are written as a CasADi
   expression of the 15 payload derivatives D (:func:`flat_map_sx`, the twin of
   ``compiled._flat_outputs``; the time jets are CasADi's derivatives along the Taylor
   expansion of the payload path; kept in this form, which the planner's results depend on
   to the last bit, and held to the compiled rows and to the exact Jacobian of
   :func:`drake_crane.flatness.flat_map` by ``tests/test_formulas.py``), and CasADi's
   automatic differentiation gives the Hessian
   (15 x 15) of the multiplier-weighted outputs, their gradient and the trolley position's
   Jacobian, exactly;
2. that CasADi function's instruction list runs compiled (:func:`_run`: numba, vectorized
   over all samples), since CasADi's own virtual machine is ~20 ns per instruction here and
   its ~3,600 instructions per sample would cost more than IPOPT's whole iteration;
3. a clearance row d(a, b) (rope segment or point to an obstacle) adds its exact curvature in
   the segment's end points (:func:`_clearance_hessian`, from the shape module's point
   Hessian; for the segment, the envelope of the closest-point parameter), and its trolley
   weight to step 1;
4. the chain rule to the 16 locals, with the second derivatives of D = (quartic) / c^i in c.

Units: m, s, N (a Hessian entry: row units per local units squared).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
from numba import njit

from ..friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from ..scenario import load_scenario
from .compiled import CompiledPathEvaluator, _derivatives_at, _flat_outputs
from .evaluator import FACTORIAL, N_LOCAL, PathEvaluator, PathSpec

# CasADi's operation codes (casadi.OP_*) that :func:`_run` runs. The flat map's Hessian uses 16
# of them (not ASSIGN, EXP, LOG, POW, CONSTPOW, TAN: those are there so that a small change of
# the flat map still runs); any other code is refused when the program is built.
OP_ASSIGN, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_NEG, OP_EXP, OP_LOG, OP_POW, OP_CONSTPOW = range(10)
OP_SQRT, OP_SQ, OP_TWICE, OP_SIN, OP_COS, OP_TAN = range(10, 16)
OP_INV, OP_TANH, OP_ATAN2, OP_CONST, OP_INPUT, OP_OUTPUT = 36, 39, 43, 44, 45, 46
_OPS = ("ASSIGN", "ADD", "SUB", "MUL", "DIV", "NEG", "EXP", "LOG", "POW", "CONSTPOW", "SQRT", "SQ", "TWICE",
        "SIN", "COS", "TAN", "INV", "TANH", "ATAN2", "CONST", "INPUT", "OUTPUT")
N_PARAMS = 46  # m_x, m_y, J_l, g, v_eps, shift, viscous (3 x 2), dry (3 x 2 x 5), dry factors (2 x 2)


def flat_map_sx(D, prm):
    """The flat map's outputs as CasADi expressions: (A, B) with the outputs
    [F_up (3), F_lo (3), x_t, y_t, L, q_z] = A + m_p B (B: the 6 force rows; the forces are
    affine in the payload mass) of the payload derivatives ``D`` (15, axis-major orders 0..4)
    and the parameters ``prm`` (:data:`N_PARAMS`; :meth:`PathHessian.parameters`)."""
    import casadi as ca

    m_x, m_y, J_l, g, v_eps, shift = (prm[i] for i in range(6))
    t = ca.SX.sym("t")
    xp, yp, zp = (sum(D[5 * a + j] * t ** j / float(FACTORIAL[j]) for j in range(5)) for a in range(3))
    qx, qy = ca.jacobian(ca.jacobian(xp, t), t), ca.jacobian(ca.jacobian(yp, t), t)
    qz = ca.jacobian(ca.jacobian(zp, t), t) + g

    def jet(f):  # value, first and second time derivative at the sample
        d1 = ca.jacobian(f, t)
        return [ca.substitute(e, t, 0) for e in (f, d1, ca.jacobian(d1, t))]

    xt0, xt1, xt2 = jet(xp - zp * qx / qz)
    yt0, yt1, yt2 = jet(yp - zp * qy / qz)
    L0, L1, L2 = jet(-zp * ca.sqrt(qx * qx + qy * qy + qz * qz) / qz)
    al0, al1, _ = jet(ca.atan2(ca.sqrt(qx * qx + qz * qz), -qy))
    be0, be1, _ = jet(ca.atan2(-qx, qz))
    sa, c_a, sb, cb = ca.sin(al0), ca.cos(al0), ca.sin(be0), ca.cos(be0)
    per_mass = L2 + yt2 * c_a + xt2 * sa * sb - (L0 * (al1 * al1 + be1 * be1 * sa * sa) + g * cb * sa)
    friction = [None] * 6
    for axis, (p, v) in enumerate(((xt0, xt1), (yt0, yt1), (L0, L1))):
        s = ca.tanh(v / v_eps)
        viscous = (0.5 * (1.0 + s) * prm[6 + 2 * axis] + 0.5 * (1.0 - s) * prm[7 + 2 * axis]) * v
        c_pos, c_neg = (sum(prm[12 + 10 * axis + 5 * side + j] * p ** j for j in range(5)) for side in (0, 1))
        for row, sgn in enumerate((1.0, -1.0)):
            su = ca.tanh((v + sgn * shift) / v_eps)
            k_pos, k_neg = prm[42 + 2 * row], prm[43 + 2 * row]
            friction[3 * row + axis] = viscous + 0.5 * (1.0 + su) * (k_pos * c_pos) - 0.5 * (1.0 - su) * (k_neg * c_neg)
    P = J_l * L2  # the rope force without the payload's share
    base = (m_x * xt2 + P * sa * sb, m_y * yt2 + P * c_a, P)
    A = [base[i % 3] + friction[i] for i in range(6)] + [xt0, yt0, L0, D[12] + g]
    per = (per_mass * sa * sb, per_mass * c_a, per_mass)
    return A, [per[i % 3] for i in range(6)]


@functools.lru_cache(maxsize=1)
def _program():
    """The per-sample function (D (15), w_A (10), w_B (6), parameters) -> (Hessian (15 x 15),
    gradient (15) of w_A . A + w_B . B, Jacobian of (x_t, y_t) (2 x 15)), as instruction
    arrays for :func:`_run` (built once per process, ~0.2 s)."""
    import casadi as ca

    D, wA, wB, prm = ca.SX.sym("D", 15), ca.SX.sym("wA", 10), ca.SX.sym("wB", 6), ca.SX.sym("p", N_PARAMS)
    A, B = flat_map_sx(D, prm)
    phi = ca.dot(wA, ca.vertcat(*A)) + ca.dot(wB, ca.vertcat(*B))
    H, grad = ca.hessian(phi, D)
    F = ca.Function("path_hessian", [D, wA, wB, prm],
                    [ca.densify(H), ca.densify(grad), ca.densify(ca.jacobian(ca.vertcat(A[6], A[7]), D))],
                    {"cse": True})
    known = {getattr(ca, f"OP_{name}"): globals()[f"OP_{name}"] for name in _OPS}
    in_offset = np.cumsum([0] + [F.nnz_in(i) for i in range(F.n_in())])
    out_offset = np.cumsum([0] + [F.nnz_out(i) for i in range(F.n_out())])
    n = F.n_instructions()
    op, a, b, o = (np.zeros(n, np.int64) for _ in range(4))
    const = np.zeros(n)
    for k in range(n):
        code = F.instruction_id(k)
        if code not in known:
            raise RuntimeError(f"CasADi operation {code} is not run by path_hessian._run")
        op[k] = known[code]
        ins, outs = F.instruction_input(k), F.instruction_output(k)
        if op[k] == OP_INPUT:
            a[k], o[k] = in_offset[ins[0]] + ins[1], outs[0]
        elif op[k] == OP_OUTPUT:
            a[k], o[k] = ins[0], out_offset[outs[0]] + outs[1]
        else:
            a[k] = ins[0] if len(ins) > 0 else 0
            b[k] = ins[1] if len(ins) > 1 else 0
            o[k] = outs[0]
            if op[k] == OP_CONST:
                const[k] = F.instruction_constant(k)
    return F, (op, a, b, o, const, int(F.sz_w()), int(out_offset[-1]))


@njit(cache=True, inline="always")
def _function(c, x, y):
    """CasADi operation ``c`` on x (and y)."""
    if c == OP_SQRT:
        return math.sqrt(x)
    if c == OP_SIN:
        return math.sin(x)
    if c == OP_COS:
        return math.cos(x)
    if c == OP_TANH:
        return math.tanh(x)
    if c == OP_ATAN2:
        return math.atan2(x, y)
    if c == OP_EXP:
        return math.exp(x)
    if c == OP_LOG:
        return math.log(x)
    if c == OP_TAN:
        return math.tan(x)
    return x ** y  # OP_POW, OP_CONSTPOW


@njit(cache=True)
def _run(op, a, b, o, const, n_work, n_out, X):
    """A CasADi SX function's instruction list on many points at once: X (inputs, points) ->
    (outputs, points), the inputs' and outputs' nonzeros stacked in order."""
    n = X.shape[1]
    W = np.empty((n_work, n))
    Y = np.zeros((n_out, n))
    for k in range(op.shape[0]):
        c, i, j, r = op[k], a[k], b[k], o[k]
        if c == OP_INPUT:
            for m in range(n):
                W[r, m] = X[i, m]
        elif c == OP_OUTPUT:
            for m in range(n):
                Y[r, m] = W[i, m]
        elif c == OP_CONST:
            for m in range(n):
                W[r, m] = const[k]
        elif c == OP_ADD:
            for m in range(n):
                W[r, m] = W[i, m] + W[j, m]
        elif c == OP_SUB:
            for m in range(n):
                W[r, m] = W[i, m] - W[j, m]
        elif c == OP_MUL:
            for m in range(n):
                W[r, m] = W[i, m] * W[j, m]
        elif c == OP_DIV:
            for m in range(n):
                W[r, m] = W[i, m] / W[j, m]
        elif c == OP_NEG:
            for m in range(n):
                W[r, m] = -W[i, m]
        elif c == OP_SQ:
            for m in range(n):
                W[r, m] = W[i, m] * W[i, m]
        elif c == OP_TWICE:
            for m in range(n):
                W[r, m] = 2.0 * W[i, m]
        elif c == OP_INV:
            for m in range(n):
                W[r, m] = 1.0 / W[i, m]
        elif c == OP_ASSIGN:
            for m in range(n):
                W[r, m] = W[i, m]
        else:  # the functions (few instructions: sqrt, sin, cos, tanh, atan2, ...)
            for m in range(n):
                W[r, m] = _function(c, W[i, m], W[j, m])
    return Y


@njit(cache=True)
def _clearance_hessian(a, b, prm, point, segment, point_hessian, mode, lam, n_out, H):
    """Curvature of one clearance row in u = (a_x, a_y, b_x, b_y, b_z) (trolley a, a_z = 0;
    payload b; ``mode`` 0 segment, 1 the rope point at ``lam``, 2 the payload): H (5, 5) =
    d2 d / du2, and n_out (2) = the (a_x, a_y) gradient. A point p at distance d > 0 from
    the obstacle has the shape's d2 d / dp2 (``point_hessian``; a box's (P - n n^T) / d, P
    the axes along which p is outside); the segment's distance is the minimum over its
    parameter s, whose Hessian (envelope) is f_xx - f_xs f_xs^T / f_ss while 0 < s* < 1,
    with x = (a, b), p = (1 - s) a + s b."""
    e = b - a
    if mode == 0:
        _, s = segment(a, b, prm)
    else:
        s = lam if mode == 1 else 1.0
    p = a + s * e
    n = np.empty(3)
    d = point(p, prm, n)
    Hp = np.zeros((3, 3))
    if d > 0.0:
        point_hessian(p, prm, n, d, Hp)
    Bm = np.zeros((3, 6))
    for i in range(3):
        Bm[i, i], Bm[i, 3 + i] = 1.0 - s, s
    F6 = Bm.T @ Hp @ Bm
    if mode == 0 and 0.0 < s < 1.0 and d > 0.0:
        He = Hp @ e
        f_ss = e @ He
        if f_ss > 1e-12 * (e @ e) / d:
            f_xs = Bm.T @ He
            for i in range(3):
                f_xs[i] -= n[i]
                f_xs[3 + i] += n[i]
            F6 -= np.outer(f_xs, f_xs) / f_ss
    keep = (0, 1, 3, 4, 5)
    for i in range(5):
        for j in range(5):
            H[i, j] = F6[keep[i], keep[j]]
    n_out[0], n_out[1] = (1.0 - s) * n[0], (1.0 - s) * n[1]


@njit(cache=True)
def _weights(V, scale, h0, sigmas, crane, masses, visc, dry, factors, v_eps, shift, kinds, prm, points, segments,
             point_hessians, mode, n_points, row_sample, row_output, row_mass, lam, X, Hc):
    """Per sample (column k * S + si of X): D, w_A, w_B into X's first 31 rows; the
    clearance rows' curvature in u, multiplier-weighted, into Hc (K, S, 5, 5)."""
    K, S = V.shape[0], sigmas.shape[0]
    npts = n_points if mode == 1 else 1
    Zk = np.empty(N_LOCAL)
    D = np.empty(15)
    dD = np.empty((15, N_LOCAL))
    base = np.empty((masses.shape[0], 10))
    a = np.zeros(3)
    b = np.empty(3)
    Hd = np.empty((5, 5))
    na = np.empty(2)
    for k in range(K):
        for m in range(N_LOCAL):
            Zk[m] = V[k, m] * scale[m]
        for si in range(S):
            col = k * S + si
            _derivatives_at(Zk, sigmas[si] * h0, D, dD, False)
            for q in range(15):
                X[q, col] = D[q]
            for q in range(15, 31):
                X[q, col] = 0.0
            have_clearance = False
            for r in range(row_sample.shape[0]):
                if row_sample[r] == si and row_output[r] >= 10 and lam[k, r] != 0.0:
                    have_clearance = True
            if have_clearance:
                _flat_outputs(D, crane, masses, visc, dry, factors, v_eps, shift, base)
                a[0], a[1] = base[0, 6], base[0, 7]
                b[0], b[1], b[2] = D[0], D[5], D[10]
            for r in range(row_sample.shape[0]):
                mu = lam[k, r]
                if row_sample[r] != si or mu == 0.0:
                    continue
                o = row_output[r]
                if o < 10:
                    X[15 + o, col] += mu
                    if o < 6:
                        X[25 + o, col] += mu * masses[row_mass[r]]
                else:
                    j = (o - 10) % npts
                    bi = (o - 10) // npts
                    lam_pt = j / (n_points - 1) if mode == 1 else 1.0
                    kind = kinds[bi]
                    _clearance_hessian(a, b, prm[bi], points[kind], segments[kind], point_hessians[kind], mode,
                                       lam_pt, na, Hd)
                    X[21, col] += mu * na[0]
                    X[22, col] += mu * na[1]
                    for i in range(5):
                        for jj in range(5):
                            Hc[k, si, i, jj] += mu * Hd[i, jj]


@njit(cache=True)
def _assemble(V, scale, h0, sigmas, Y, Hc, H):
    """H (K, 16, 16) w.r.t. V from the per-sample D-space Hessians, gradients and trolley
    Jacobians in Y (column-major 15 x 15, 15, 2 x 15) and the clearance curvature Hc."""
    K, S = V.shape[0], sigmas.shape[0]
    Zk = np.empty(N_LOCAL)
    D = np.empty(15)
    dD = np.zeros((15, N_LOCAL))
    HD = np.empty((15, 15))
    Ju = np.zeros((5, 15))
    Ju[2, 0], Ju[3, 5], Ju[4, 10] = 1.0, 1.0, 1.0
    HZ = np.empty((N_LOCAL, N_LOCAL))
    for k in range(K):
        for m in range(N_LOCAL):
            Zk[m] = V[k, m] * scale[m]
        c = Zk[15]
        HZ[:, :] = 0.0
        for si in range(S):
            col = k * S + si
            _derivatives_at(Zk, sigmas[si] * h0, D, dD, True)
            for i in range(15):
                for j in range(15):
                    HD[i, j] = Y[i + 15 * j, col]
                Ju[0, i], Ju[1, i] = Y[240 + 2 * i, col], Y[241 + 2 * i, col]
            HD += Ju.T @ Hc[k, si] @ Ju
            HZ += dD.T @ HD @ dD
            for q in range(15):  # D_q = (linear in y, w) / c^i, i = q % 5
                i = q % 5
                if i == 0:
                    continue
                gq = Y[225 + q, col]
                HZ[15, 15] += gq * i * (i + 1) * D[q] / (c * c)
                for m in range(15):
                    t = -gq * i * dD[q, m] / c
                    HZ[15, m] += t
                    HZ[m, 15] += t
        for i in range(N_LOCAL):
            for j in range(N_LOCAL):
                H[k, i, j] = HZ[i, j] * scale[i] * scale[j]


class PathHessian:
    """Exact Hessian of sum_r lambda_r g_r over the path rows of a
    :class:`~.compiled.CompiledPathEvaluator`'s intervals, w.r.t. the scaled locals."""

    def __init__(self, compiled: CompiledPathEvaluator):
        self.ev = compiled
        self._code = _program()[1]
        self._prm = self.parameters(compiled)

    @staticmethod
    def parameters(ev: CompiledPathEvaluator) -> np.ndarray:
        """The :data:`N_PARAMS` numbers :func:`flat_map_sx` reads (the crane, the friction laws,
        the dry factors of the rows)."""
        cr = ev._crane
        return np.concatenate([[cr[0], cr[1], cr[3], cr[4], ev._v_eps, ev._shift], ev._visc.ravel(),
                               ev._dry.ravel(), ev._factors.ravel()])

    def hessian(self, V: np.ndarray, scale: np.ndarray, h0: float, lam: np.ndarray) -> np.ndarray:
        """(K, 16, 16): d2/dV2 of sum_r lam[k, r] row_r(V_k * scale) per interval; ``lam``
        (K, n_rows) the rows' multipliers (0 for rows not in the program)."""
        ev = self.ev
        V = np.ascontiguousarray(V, dtype=float).reshape(-1, N_LOCAL)
        K, S = V.shape[0], ev._sigmas.shape[0]
        X = np.empty((31 + N_PARAMS, K * S))
        X[31:] = self._prm[:, None]
        Hc = np.zeros((K, S, 5, 5))
        _weights(V, scale, float(h0), ev._sigmas, ev._crane, ev._masses, ev._visc, ev._dry, ev._factors,
                 ev._v_eps, ev._shift, ev._obstacles.kind, ev._obstacles.prm, ev._obstacles.point,
                 ev._obstacles.segment, ev._obstacles.point_hessian, ev._mode, ev._n_points, ev._row_sample,
                 ev._row_output, ev._row_mass, np.ascontiguousarray(lam, dtype=float), X, Hc)
        Y = _run(*self._code, X)
        H = np.empty((K, N_LOCAL, N_LOCAL))
        _assemble(V, scale, float(h0), ev._sigmas, Y, Hc, H)
        return H


def compile_ahead() -> float:
    """Compile this module's kernels into numba's on-disk cache (or load them), as
    :func:`.compiled.compile_ahead` does for the evaluator. Returns the seconds it took [s]."""
    t0 = time.perf_counter()
    scenario = load_scenario("hoist_over")
    for mode in ("segment", "points"):
        reference = PathEvaluator(scenario, friction_laws(scenario, FrictionModel.CM), DEFAULT_V_EPS,
                                  PathSpec(obstacle_mode=mode))
        compiled = CompiledPathEvaluator(reference)
        V = np.tile(np.linspace(0.1, 1.0, N_LOCAL), (2, 1))  # any values: only the types count
        PathHessian(compiled).hessian(V, np.ones(N_LOCAL), 0.01, np.ones((2, compiled.n_rows)))
    return time.perf_counter() - t0
