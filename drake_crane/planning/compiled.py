"""The path constraints of :class:`.evaluator.PathEvaluator`, compiled (numba).

Same rows and the same Jacobians as ``PathEvaluator.evaluate`` (the numpy reference, kept
for the tests that compare the two on random inputs and for the row screening): the payload
derivatives at the sub-samples from the exact quartic, the flat map on scalars and the
conservative-sign force rows with the per-row dry factors of ``PathSpec.dry_factors`` (the
formulas of :mod:`drake_crane.formulas` and :mod:`drake_crane.polynomial`, compiled from
their own code: the same numbers as the flat map of :mod:`drake_crane.flatness` and the
friction law), trolley/rope/tension rows, the exact segment clearance of each obstacle (its
shape module's compiled kernels, called through the obstacle table of
:mod:`drake_crane.shapes`) with its envelope-theorem gradient, and the Jacobian of the flat
outputs by the same stacked central differences (same steps).

Why: the optimizer evaluates each interval's rows in its own binding (small AutoDiff
conversions; see :mod:`.problem`), so the per-call cost is what counts. numpy spends ~0.6 ms
per call on one interval (overhead of ~300 array operations); this code takes a few tens of
microseconds. Compiled once per machine (numba's on-disk cache).

Units: m, s, N. Derivative order per axis 0..4 (position .. snap).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from .. import formulas
from ..formulas import numba_form
from ..friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from ..polynomial import polynomial
from ..scenario import load_scenario
from .evaluator import FACTORIAL, N_LOCAL, PathEvaluator
from ..shapes import obstacle_table
from ..shapes.broad import Grid
from .guess_path import _clearance_kernel, _motion_kernel

OBSTACLE_MODES = {"segment": 0, "points": 1, "payload": 2}
_NO_JACOBIAN = np.empty((0, 0, 0))


# -- the shared formulas (drake_crane.formulas, drake_crane.polynomial), compiled ------------
_trolley_jets = numba_form(formulas.trolley_jets)
_hoist_force_per_mass = numba_form(formulas.hoist_force_per_mass)
_smooth_sign = numba_form(formulas.smooth_sign)
_smooth_viscous = numba_form(formulas.smooth_viscous)
_shifted_dry = numba_form(formulas.shifted_dry)
_polynomial = numba_form(polynomial)


@njit(cache=True)
def _flat_outputs(D, crane, masses, visc, dry, factors, v_eps, shift, out):
    """out[i, 0:10] = [F_up (3), F_lo (3), x_t, y_t, L, q_z] for payload mass ``masses[i]``
    from D (15,) = axis-major orders (the kinematics once, the forces per mass).

    ``crane`` = (m_x, m_y, m_p, J_l, g) (its m_p unused); ``visc`` (3, 2) = (D+, D-) per axis;
    ``dry`` (3, 2, 5) the C_pos / C_neg coefficients; ``factors`` (2, 2) the dry factors of the
    upper and lower rows (``PathSpec.dry_factors``)."""
    m_x, m_y, J_l, g = crane[0], crane[1], crane[3], crane[4]
    xt0, xt1, xt2, yt0, yt1, yt2, L0, L1, L2, al0, al1, _, be0, be1, _ = _trolley_jets(D, g)
    sa, ca, sb, cb = math.sin(al0), math.cos(al0), math.sin(be0), math.cos(be0)
    # P = F_l - f_l is affine in m_p: P = J_l L'' + m_p * per_mass.
    per_mass = _hoist_force_per_mass(L0, L2, xt2, yt2, al1, be1, sa, ca, sb, cb, g)
    inv = 1.0 / v_eps
    friction = np.empty(6)
    for axis in range(3):
        if axis == 0:
            p, v = xt0, xt1
        elif axis == 1:
            p, v = yt0, yt1
        else:
            p, v = L0, L1
        viscous = _smooth_viscous(_smooth_sign(v, inv), v, visc[axis, 0], visc[axis, 1])
        c_pos = _polynomial(dry[axis, 0], p)
        c_neg = _polynomial(dry[axis, 1], p)
        for row in range(2):
            sgn = 1.0 if row == 0 else -1.0
            su = _smooth_sign(v + sgn * shift, inv)
            friction[3 * row + axis] = viscous + _shifted_dry(su, c_pos, c_neg, factors[row, 0], factors[row, 1])
    for i in range(masses.shape[0]):
        P = J_l * L2 + masses[i] * per_mass
        base0 = m_x * xt2 + P * sa * sb
        base1 = m_y * yt2 + P * ca
        for row in range(2):
            out[i, 3 * row] = base0 + friction[3 * row]
            out[i, 3 * row + 1] = base1 + friction[3 * row + 1]
            out[i, 3 * row + 2] = P + friction[3 * row + 2]
        out[i, 6] = xt0
        out[i, 7] = yt0
        out[i, 8] = L0
        out[i, 9] = D[12] + g


@njit(cache=True, inline="always")
def _derivatives_at(Zk, tau, D, dD, jacobian):
    """D (15) = the physical payload derivatives (axis-major, orders 0..4) at tau [s] of the
    interval with locals Zk (16) (exact quartic, powers of 1/c); with ``jacobian``, dD (15, 16)
    their Jacobian w.r.t. Zk."""
    c = Zk[15]
    for ax in range(3):
        for i in range(5):
            # normalized order-i derivative at tau: sum_j tau^(j-i)/(j-i)! * full_j
            acc = 0.0
            for j in range(i, 5):
                full = Zk[4 * ax + j] if j < 4 else Zk[12 + ax]
                w = tau ** (j - i) / FACTORIAL[j - i]
                acc += w * full
                if jacobian:
                    col = 4 * ax + j if j < 4 else 12 + ax
                    dD[5 * ax + i, col] = w / c ** i
            D[5 * ax + i] = acc / c ** i
    if jacobian:
        for q in range(15):
            dD[q, 15] = -(q % 5) * D[q] / c


@njit(cache=True)
def _evaluate(V, scale, h0, sigmas, crane, masses, visc, dry, factors, v_eps, shift, kinds, prm, points,
              segments, mode, n_points, row_sample, row_output, row_mass, jacobian, rows, J):
    """Rows (K, R) and, if ``jacobian``, J (K, R, 16) of the intervals with locals
    Z = V * scale (K, 16) (normalized y (12, axis-major), w (3), c); J is w.r.t. V. The
    obstacles: ``kinds`` (B,), ``prm`` (B, P) and the shapes' ``points`` and ``segments``
    kernels (``shapes.ObstacleTable``)."""
    K = V.shape[0]
    Z = np.empty((K, N_LOCAL))
    for k in range(K):
        for m in range(N_LOCAL):
            Z[k, m] = V[k, m] * scale[m]
    S = sigmas.shape[0]
    n_box = kinds.shape[0]
    n_obs = n_box * (n_points if mode == 1 else 1)
    n_out = 10 + n_obs
    n_m = masses.shape[0]
    per = np.zeros((n_m, S, n_out))  # clearances only in per[0] (mass independent)
    dper = np.zeros((n_m, S, n_out, 15))
    dD = np.zeros((S, 15, N_LOCAL))
    D = np.empty(15)
    Dp = np.empty(15)
    op = np.empty((n_m, 10))
    om = np.empty((n_m, 10))
    base = np.empty((n_m, 10))
    a = np.empty(3)
    b = np.empty(3)
    pt = np.empty(3)
    n = np.empty(3)
    floor = np.array([0.1, 0.1, 1.0, 10.0, 100.0])
    for k in range(K):
        for si in range(S):
            _derivatives_at(Z[k], sigmas[si] * h0, D, dD[si], jacobian)
            _flat_outputs(D, crane, masses, visc, dry, factors, v_eps, shift, base)
            for i in range(n_m):
                for o in range(10):
                    per[i, si, o] = base[i, o]
            if jacobian:
                for q in range(15):
                    step = 2e-6 * max(abs(D[q]), floor[q % 5])
                    for r in range(15):
                        Dp[r] = D[r]
                    Dp[q] = D[q] + step
                    _flat_outputs(Dp, crane, masses, visc, dry, factors, v_eps, shift, op)
                    Dp[q] = D[q] - step
                    _flat_outputs(Dp, crane, masses, visc, dry, factors, v_eps, shift, om)
                    for i in range(n_m):
                        for o in range(10):
                            dper[i, si, o, q] = (op[i, o] - om[i, o]) / (2.0 * step)
            # Clearances of the rope segment / rope points / payload against every obstacle.
            a[0], a[1], a[2] = base[0, 6], base[0, 7], 0.0
            b[0], b[1], b[2] = D[0], D[5], D[10]
            col = 10
            for bi in range(n_box):
                pr = prm[bi]
                point, segment = points[kinds[bi]], segments[kinds[bi]]
                npts = n_points if mode == 1 else 1
                for j in range(npts):
                    if mode == 0:
                        d, s = segment(a, b, pr)
                        for i in range(3):
                            pt[i] = a[i] + s * (b[i] - a[i])
                        point(pt, pr, n)
                        wt, wp = 1.0 - s, s
                    elif mode == 1:
                        lam = j / (n_points - 1)
                        for i in range(3):
                            pt[i] = (1.0 - lam) * a[i] + lam * b[i]
                        d = point(pt, pr, n)
                        wt, wp = 1.0 - lam, lam
                    else:
                        d = point(b, pr, n)
                        wt, wp = 0.0, 1.0
                    per[0, si, col] = d
                    if jacobian:
                        for q in range(15):
                            g = wt * (n[0] * dper[0, si, 6, q] + n[1] * dper[0, si, 7, q])
                            if q % 5 == 0:
                                g += wp * n[q // 5]
                            dper[0, si, col, q] = g
                    col += 1
        for r in range(row_sample.shape[0]):
            si, o, mi = row_sample[r], row_output[r], row_mass[r]
            rows[k, r] = per[mi, si, o]
            if jacobian:
                for m in range(N_LOCAL):
                    acc = 0.0
                    for q in range(15):
                        acc += dper[mi, si, o, q] * dD[si, q, m]
                    J[k, r, m] = acc * scale[m]


class CompiledPathEvaluator:
    """``PathEvaluator.evaluate`` compiled: same arguments, same rows and Jacobians."""

    def __init__(self, reference: PathEvaluator):
        self.reference = reference
        sc, sp, laws = reference.scenario, reference.spec, reference.laws
        cr = sc.crane
        self._crane = np.array([cr.mass_x, cr.mass_y, cr.mass_payload, cr.inertia_hoist, cr.gravity], float)
        self._masses = np.asarray(reference.masses, float)
        self._visc = np.array([[law.viscous_pos, law.viscous_neg] for law in laws.axes], float)
        self._dry = np.array([[law.dry_pos, law.dry_neg] for law in laws.axes], float)
        assert self._dry.shape == (3, 2, 5), "dry friction must be 4th-order polynomials"
        self._factors = np.array(sp.dry_factors(), float)
        self._v_eps = float(reference.v_eps)
        self._shift = float(sp.sign_shift * reference.v_eps)
        self._obstacles = obstacle_table(sc.obstacles)
        self._mode = OBSTACLE_MODES[sp.obstacle_mode]
        self._n_points = int(sc.planner.rope_points)
        self._sigmas = np.asarray(reference.sigmas, float)
        self._row_sample = np.asarray(reference.row_sample, np.int64)
        self._row_output = np.asarray(reference.row_output, np.int64)
        self._row_mass = np.asarray(reference.row_mass, np.int64)
        self.n_rows = reference.n_rows

    def evaluate(self, Y: np.ndarray, W: np.ndarray, c: np.ndarray, h0: float, jacobian: bool = True):
        """Rows (K, n_rows) and, if asked, Jacobians (K, n_rows, 16); see ``PathEvaluator.evaluate``."""
        K = len(c)
        Z = np.empty((K, N_LOCAL))
        Z[:, :12] = np.asarray(Y, float).reshape(K, 12)
        Z[:, 12:15] = W
        Z[:, 15] = c
        return self.evaluate_locals(Z, np.ones(N_LOCAL), h0, jacobian)

    def evaluate_locals(self, V: np.ndarray, scale: np.ndarray, h0: float, jacobian: bool = True):
        """The same for locals ``V * scale`` (V (K, 16) = [y (12, axis-major), w (3), c], e.g.
        the optimizer's scaled variables), Jacobians w.r.t. V; one compiled call."""
        V = np.ascontiguousarray(V, dtype=float).reshape(-1, N_LOCAL)
        rows = np.empty((V.shape[0], self.n_rows))
        J = np.empty((V.shape[0], self.n_rows, N_LOCAL)) if jacobian else _NO_JACOBIAN
        _evaluate(V, scale, float(h0), self._sigmas, self._crane, self._masses, self._visc, self._dry,
                  self._factors, self._v_eps, self._shift, self._obstacles.kind, self._obstacles.prm,
                  self._obstacles.point, self._obstacles.segment, self._mode, self._n_points,
                  self._row_sample, self._row_output, self._row_mass, bool(jacobian), rows, J)
        return rows, (J if jacobian else None)


def compile_ahead() -> float:
    """Compile the kernels now, for the argument types the planner passes, into numba's
    on-disk cache (or load them from it), so that the first plan after an install does not
    pay for it (the README's install step). Returns the seconds it took [s]."""
    t0 = time.perf_counter()
    scenario = load_scenario("hoist_over")
    reference = PathEvaluator(scenario, friction_laws(scenario, FrictionModel.CM), DEFAULT_V_EPS)
    locals_ = np.tile(np.linspace(0.1, 1.0, N_LOCAL), (2, 1))  # any values: only the types count
    for jacobian in (True, False):
        CompiledPathEvaluator(reference).evaluate_locals(locals_, np.ones(N_LOCAL), 0.01, jacobian)
    table = obstacle_table(scenario.obstacles)  # RRT*'s validity and motion checks
    grid = Grid.build(scenario.obstacles, scenario.limits.trolley_x, scenario.limits.trolley_y, 0.03).arrays()
    for payload_only in (False, True):
        _clearance_kernel(table.kind, table.prm, table.hanging, grid, 0.1, 0.2, -0.3, payload_only)
        _motion_kernel(table.kind, table.prm, table.hanging, grid, 0.1, 0.2, -0.3, 0.2, 0.2, -0.3, payload_only,
                       0.05, 0.002)
    return time.perf_counter() - t0


__all__ = ["CompiledPathEvaluator", "FACTORIAL", "compile_ahead"]

