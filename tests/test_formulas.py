"""Each formula once (``drake_crane.formulas``, ``drake_crane.polynomial``): the derived forms
equal their definition, and the forms that stay written by hand are held to it.

* The numba forms are the definitions' own code compiled: on thousands of random inputs they
  give the same numbers as the same code run by Python with the same math functions, to the
  last bit, and numpy's form to a few units in the last place.
* The planner's scalar flat map (compiled rows) against the foundation's flat map
  (``flatness.flat_map``: ``Jet`` arithmetic and ``dynamics.net_hoist_force``) with the
  planner's friction terms: the rows to 1e-12 relative, on thousands of random samples.
* The CasADi form of the rows (``path_hessian.flat_map_sx``, whose Hessian IPOPT receives)
  against the compiled rows, values to 1e-12 relative on thousands of samples, its Jacobian
  against the exact Jacobian of the foundation's flat map on ``AutoDiffXd``, and its Hessian
  against CasADi's Hessian of the definitions traced on CasADi symbols.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from drake_crane import formulas
from drake_crane.flatness import flat_map
from drake_crane.formulas import casadi_form, math_form, numba_form
from drake_crane.friction import DEFAULT_V_EPS, AxisLaw, FrictionLaws, FrictionModel, friction_laws
from drake_crane.planning.compiled import CompiledPathEvaluator, _flat_outputs
from drake_crane.planning.evaluator import PathEvaluator, PathSpec
from drake_crane.planning.path_hessian import N_PARAMS, PathHessian, flat_map_sx
from drake_crane.polynomial import polynomial
from drake_crane.scenario import load_scenario
from test_planning_hessian import random_derivatives

N = 4000


def _scalar_inputs(rng, n_args: int, positive: tuple[int, ...] = ()) -> np.ndarray:
    """n points of n_args scalars spread over several decades (and signs), some near zero."""
    x = rng.standard_normal((N, n_args)) * 10.0 ** rng.uniform(-4, 2, (N, n_args))
    x[:, list(positive)] = np.abs(x[:, list(positive)]) + 1e-3
    return x


CASES = [  # (formula, number of scalar arguments, arguments that must be positive)
    (formulas.jet_mul, 6, ()),
    (formulas.jet_div, 6, (3,)),
    (formulas.jet_sqrt, 3, (0,)),
    (formulas.jet_atan2, 6, ()),
    (formulas.smooth_sign, 2, (1,)),
    (formulas.smooth_viscous, 4, ()),
    (formulas.smooth_dry, 3, ()),
    (formulas.shifted_dry, 5, ()),
    (formulas.slipping, 5, ()),
    (formulas.hoist_force_per_mass, 11, ()),
]


@pytest.mark.parametrize("fn, n_args, positive", CASES, ids=[c[0].__name__ for c in CASES])
def test_numba_form_is_the_definition_to_the_last_bit(fn, n_args, positive):
    rng = np.random.default_rng(n_args * 7 + len(positive))
    compiled, same_math, as_numpy = numba_form(fn), math_form(fn), fn
    for x in _scalar_inputs(rng, n_args, positive):
        args = [float(v) for v in x]
        got, want = np.atleast_1d(compiled(*args)), np.atleast_1d(same_math(*args))
        np.testing.assert_array_equal(got, want)
        np.testing.assert_allclose(np.atleast_1d(as_numpy(*args)), want, rtol=4e-16, atol=0)


def test_numba_forms_of_the_flat_map_and_the_polynomial_are_the_definition():
    rng = np.random.default_rng(11)
    jets, jets_math = numba_form(formulas.trolley_jets), math_form(formulas.trolley_jets)
    poly = numba_form(polynomial)
    for D in random_derivatives(rng, N):
        got = np.array(jets(D, 9.81))
        np.testing.assert_array_equal(got, np.array(jets_math(D, 9.81)))
        ref = np.array(formulas.trolley_jets(D, 9.81))  # numpy's sqrt and arctan2
        np.testing.assert_allclose(got, ref, rtol=1e-15, atol=1e-15 * np.max(np.abs(ref)))
    coefficients = rng.standard_normal((N, 5)) * 10.0 ** rng.uniform(-3, 1, (N, 5))
    for c, p in zip(coefficients, rng.uniform(-2.0, 2.0, N)):
        assert poly(c, p) == polynomial(c, p) == polynomial(tuple(c), p)


def _definition_rows(scenario, laws, spec, D):
    """[F_up (3), F_lo (3), x_t, y_t, L, q_z] (n, 10) at the payload derivatives D (n, 15) (floats
    or AutoDiffXd) from the foundation's flat map (no friction) plus the rows' friction terms
    of the definition."""
    zero = AxisLaw(0.0, 0.0, (0.0,) * 5, (0.0,) * 5)
    fm = flat_map(scenario.crane, FrictionLaws(laws.model, zero, zero, zero), D.reshape(-1, 3, 5), smooth=True)
    st = fm.state
    rows = np.empty((len(D), 10), dtype=D.dtype)
    shift = spec.sign_shift * DEFAULT_V_EPS
    for r, (sgn, (k_pos, k_neg)) in enumerate(zip((1.0, -1.0), spec.dry_factors())):
        for a, law in enumerate(laws.axes):
            p, v = st[:, 2 * a], st[:, 2 * a + 1]
            viscous = formulas.smooth_viscous(formulas.smooth_sign(v, 1 / DEFAULT_V_EPS), v, law.viscous_pos,
                                              law.viscous_neg)
            c_pos, c_neg = law.dry_bounds(p)
            su = formulas.smooth_sign(v + sgn * shift, 1 / DEFAULT_V_EPS)
            rows[:, 3 * r + a] = fm.forces[:, a] + viscous + formulas.shifted_dry(su, c_pos, c_neg, k_pos, k_neg)
    rows[:, 6], rows[:, 7], rows[:, 8] = st[:, 0], st[:, 2], st[:, 4]
    rows[:, 9] = D[:, 12] + scenario.crane.gravity
    return rows


def _relative(a, b):
    return np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))


@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
@pytest.mark.parametrize("P", [0.0, 0.3])
def test_the_compiled_rows_hold_to_the_foundation_flat_map(model, P):
    scenario = load_scenario("three_obstacles")
    laws = friction_laws(scenario, FrictionModel[model])
    spec = PathSpec(friction_uncertainty=P)
    ev = CompiledPathEvaluator(PathEvaluator(scenario, laws, DEFAULT_V_EPS, spec))
    D = random_derivatives(np.random.default_rng(21), N)
    D[::3, 1::5] *= 1e-3  # slow samples: the sign terms in their steep part
    ours = np.empty((N, 1, 10))
    for i in range(N):
        _flat_outputs(D[i], ev._crane, ev._masses, ev._visc, ev._dry, ev._factors, ev._v_eps, ev._shift, ours[i])
    assert _relative(ours[:, 0], _definition_rows(scenario, laws, spec, D)) < 1e-12


def _sx_function():
    D, prm = ca.SX.sym("D", 15), ca.SX.sym("p", N_PARAMS)
    A, B = flat_map_sx(D, prm)
    A, B = ca.vertcat(*A), ca.vertcat(*B)
    return ca.Function("rows", [D, prm], [A, B, ca.jacobian(A, D), ca.jacobian(B, D)])


@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
def test_the_casadi_rows_hold_to_the_compiled_rows(model):
    scenario = load_scenario("hoist_over")
    spec = PathSpec(friction_uncertainty=0.3, payload_mass=(0.35, 0.65))
    ev = CompiledPathEvaluator(PathEvaluator(scenario, friction_laws(scenario, FrictionModel[model]),
                                             DEFAULT_V_EPS, spec))
    f = _sx_function().map(N)
    D = random_derivatives(np.random.default_rng(22), N)
    prm = PathHessian.parameters(ev)
    A, B = (np.array(o) for o in f(D.T, np.tile(prm[:, None], (1, N)))[:2])  # (10, N), (6, N)
    ours = np.empty((2, 10))
    worst = 0.0
    for j in range(N):
        _flat_outputs(D[j], ev._crane, ev._masses, ev._visc, ev._dry, ev._factors, ev._v_eps, ev._shift, ours)
        for i, m in enumerate(ev._masses):
            worst = max(worst, _relative(A[:, j] + m * np.concatenate([B[:, j], np.zeros(4)]), ours[i]))
    assert worst < 1e-12


def test_the_casadi_jacobian_is_the_foundation_flat_maps_exact_jacobian():
    """CasADi's derivatives of the rows against AutoDiffXd through ``flatness.flat_map`` (the
    Jet arithmetic, ``dynamics``) and the definition's friction terms."""
    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, FrictionModel.CM)
    spec = PathSpec()
    ev = CompiledPathEvaluator(PathEvaluator(scenario, laws, DEFAULT_V_EPS, spec))
    n = 200
    D = random_derivatives(np.random.default_rng(23), n)
    f = _sx_function().map(n)
    prm = PathHessian.parameters(ev)
    outs = f(D.T, np.tile(prm[:, None], (1, n)))
    JA, JB = (np.array(o) for o in outs[2:])  # (10, 15 n), (6, 15 n)
    m_p = scenario.crane.mass_payload
    ad = np.array([InitializeAutoDiff(d.reshape(15, 1)).reshape(15) for d in D])  # (n, 15) AutoDiffXd
    with np.errstate(over="ignore", invalid="ignore"):  # AutoDiffXd's tanh: cosh overflows far from 0
        rows = _definition_rows(scenario, laws, spec, ad)
    for j in range(n):
        exact = ExtractGradient(rows[j].reshape(-1, 1).ravel())  # (10, 15)
        J = JA[:, 15 * j:15 * (j + 1)] + m_p * np.vstack([JB[:, 15 * j:15 * (j + 1)], np.zeros((4, 15))])
        np.testing.assert_allclose(J, exact, rtol=1e-10, atol=1e-10 * np.max(np.abs(exact)))



def _traced_sx(D, prm):
    """The rows of ``flat_map_sx`` traced from the definitions (:func:`formulas.casadi_form`):
    the compiled rows' own code on CasADi symbols."""
    m_x, m_y, J_l, g, v_eps, shift = (prm[i] for i in range(6))
    xt0, xt1, xt2, yt0, yt1, yt2, L0, L1, L2, al0, al1, _, be0, be1, _ = casadi_form(formulas.trolley_jets)(D, g)
    sa, c_a, sb, cb = ca.sin(al0), ca.cos(al0), ca.sin(be0), ca.cos(be0)
    per_mass = formulas.hoist_force_per_mass(L0, L2, xt2, yt2, al1, be1, sa, c_a, sb, cb, g)
    smooth_sign, inv = casadi_form(formulas.smooth_sign), 1.0 / v_eps
    friction = [None] * 6
    for axis, (p, v) in enumerate(((xt0, xt1), (yt0, yt1), (L0, L1))):
        viscous = formulas.smooth_viscous(smooth_sign(v, inv), v, prm[6 + 2 * axis], prm[7 + 2 * axis])
        c_pos, c_neg = (polynomial([prm[12 + 10 * axis + 5 * side + j] for j in range(5)], p) for side in (0, 1))
        for row, sgn in enumerate((1.0, -1.0)):
            dry = formulas.shifted_dry(smooth_sign(v + sgn * shift, inv), c_pos, c_neg, prm[42 + 2 * row],
                                       prm[43 + 2 * row])
            friction[3 * row + axis] = viscous + dry
    P = J_l * L2
    base = (m_x * xt2 + P * sa * sb, m_y * yt2 + P * c_a, P)
    per = (per_mass * sa * sb, per_mass * c_a, per_mass)
    return [base[i % 3] + friction[i] for i in range(6)] + [xt0, yt0, L0, D[12] + g], [per[i % 3] for i in range(6)]


def test_the_casadi_hessian_is_the_hessian_of_the_traced_definitions():
    """The Hessian IPOPT receives (of the hand-written CasADi rows) against CasADi's Hessian of
    the definitions' own code traced on CasADi symbols, multiplier-weighted, every model."""
    scenario = load_scenario("three_obstacles")
    D, prm, wA, wB = ca.SX.sym("D", 15), ca.SX.sym("p", N_PARAMS), ca.SX.sym("wA", 10), ca.SX.sym("wB", 6)
    hessians = []
    for build in (flat_map_sx, _traced_sx):
        A, B = build(D, prm)
        phi = ca.dot(wA, ca.vertcat(*A)) + ca.dot(wB, ca.vertcat(*B))
        H, grad = ca.hessian(phi, D)
        hessians.append(ca.Function("h", [D, prm, wA, wB], [H, grad]).map(500))
    rng = np.random.default_rng(24)
    for model in FrictionModel:
        spec = PathSpec(friction_uncertainty=0.3)
        ev = CompiledPathEvaluator(PathEvaluator(scenario, friction_laws(scenario, model), DEFAULT_V_EPS, spec))
        args = (random_derivatives(rng, 500).T, np.tile(PathHessian.parameters(ev)[:, None], (1, 500)),
                rng.normal(size=(10, 500)), rng.normal(size=(6, 500)))
        (H1, g1), (H2, g2) = ([np.array(o).reshape(15, 500, -1) for o in h(*args)] for h in hessians)
        for ours, traced in ((H1, H2), (g1, g2)):
            scale = np.max(np.abs(traced), axis=(0, 2), keepdims=True)  # per sample
            assert np.max(np.abs(ours - traced) / scale) < 1e-12
