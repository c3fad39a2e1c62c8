"""Friction laws (paper eqs. 6-10, docs/PAPER_NOTES.md) and the CM/SM/NFM derivation.

Reference values are computed here independently: ``numpy.polynomial`` for C_pos/C_neg and
``scipy.integrate.quad`` for the travel-range means of the SM.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable
from scipy.integrate import quad

from drake_crane.friction import DEFAULT_V_EPS, AxisLaw, FrictionModel, friction_laws


def cm_axes(scenario):
    f = scenario.crane.friction
    return {"x": (f.x, scenario.limits.trolley_x), "y": (f.y, scenario.limits.trolley_y)}


def expected_exact(params, x, v):
    """f = D+ v + C_pos(x) for v > 0, D- v - C_neg(x) for v < 0, 0 at v = 0."""
    if v > 0:
        return params.viscous_pos * v + P.polyval(x, params.dry_pos)
    if v < 0:
        return params.viscous_neg * v - P.polyval(x, params.dry_neg)
    return 0.0


@pytest.mark.parametrize("axis", ["x", "y"])
def test_exact_form_values_and_direction(three_obstacles, axis):
    laws = friction_laws(three_obstacles, "CM")
    law = getattr(laws, axis)
    params, travel = cm_axes(three_obstacles)[axis]
    rng = np.random.default_rng(10)
    for x in np.linspace(*travel, 11):
        for v in np.concatenate([rng.uniform(-1, 1, 6), [1e-9, -1e-9, 0.0]]):
            f = law.exact(x, v)
            assert f == pytest.approx(expected_exact(params, x, v), rel=1e-13, abs=1e-13)
            assert f * v >= 0.0  # opposes the motion (f is subtracted in eqs. 1-3)
            if v != 0:
                assert abs(f) > 0  # dry friction is positive on the travel range
    assert law.exact(0.2, 0.0) == 0.0


def test_hoist_law(three_obstacles):
    h = three_obstacles.crane.friction.hoist
    law = friction_laws(three_obstacles, "CM").hoist
    for L in (0.15, 0.4, 0.7):
        assert law.exact(L, 0.3) == pytest.approx(h.viscous * 0.3 + h.dry, rel=1e-14)
        assert law.exact(L, -0.3) == pytest.approx(-h.viscous * 0.3 - h.dry, rel=1e-14)
        assert law.exact(L, 0.0) == 0.0


def test_forces_dispatch_to_the_three_axes(three_obstacles):
    laws = friction_laws(three_obstacles, "CM")
    s = (0.2, 0.1, 0.3, -0.2, 0.4, 0.05)
    assert laws.forces(*s) == (laws.x.exact(0.2, 0.1), laws.y.exact(0.3, -0.2), laws.hoist.exact(0.4, 0.05))
    smooth = laws.forces(*s, smooth=True, v_eps=1e-3)
    assert smooth == (laws.x.smooth(0.2, 0.1, 1e-3), laws.y.smooth(0.3, -0.2, 1e-3),
                      laws.hoist.smooth(0.4, 0.05, 1e-3))


@pytest.mark.parametrize("v_eps", [DEFAULT_V_EPS, 1e-2])
def test_smooth_form_converges_to_exact(three_obstacles, v_eps):
    laws = friction_laws(three_obstacles, "CM")
    for law in laws.axes:
        for x in (0.0, 0.25, 0.5):
            assert law.smooth(x, 0.0, v_eps) == 0.0
            previous = np.inf
            for ratio in (2, 5, 10, 20, 50):
                errors = [abs(law.smooth(x, s * ratio * v_eps, v_eps) - law.exact(x, s * ratio * v_eps))
                          for s in (1, -1)]
                assert max(errors) <= previous
                previous = max(errors)
            assert previous < 1e-9  # |v| = 50 v_eps: tanh saturated
            # The smooth form opposes motion for every v, also inside the smoothing band.
            for v in np.linspace(-5 * v_eps, 5 * v_eps, 21):
                assert law.smooth(x, v, v_eps) * v >= 0


def test_scalar_types_float_autodiff_symbolic(three_obstacles):
    laws = friction_laws(three_obstacles, "CM")
    xv, vv = Variable("x"), Variable("v")
    for law in laws.axes:
        for x, v in ((0.2, 0.3), (0.4, -0.1), (0.1, 0.0), (0.3, 1e-3)):
            # AutoDiff: values equal, derivative of the smooth form = finite differences
            xa, va = AutoDiffXd(x, [1.0, 0.0]), AutoDiffXd(v, [0.0, 1.0])
            for form in ("exact", "smooth"):
                ref = getattr(law, form)(x, v)
                ad = getattr(law, form)(xa, va)
                assert isinstance(ad, AutoDiffXd)
                assert ad.value() == pytest.approx(ref, rel=1e-14, abs=1e-14)
                h = 1e-7
                fd_x = (getattr(law, form)(x + h, v) - getattr(law, form)(x - h, v)) / (2 * h)
                assert ad.derivatives()[0] == pytest.approx(fd_x, rel=1e-6, abs=1e-6)
                if form == "smooth" or v != 0:
                    fd_v = (getattr(law, form)(x, v + h) - getattr(law, form)(x, v - h)) / (2 * h)
                    assert ad.derivatives()[1] == pytest.approx(fd_v, rel=1e-5, abs=1e-5)
                # symbolic: evaluates to the float value
                expr = getattr(law, form)(Expression(xv), Expression(vv))
                assert isinstance(expr, Expression)
                assert expr.Evaluate({xv: x, vv: v}) == pytest.approx(ref, rel=1e-13, abs=1e-13)
    # numpy object arrays (how the plant and the flat map call them)
    xs = np.array([AutoDiffXd(0.2, [1.0]), AutoDiffXd(0.3, [1.0])], dtype=object)
    vs = np.array([AutoDiffXd(0.1, [0.0]), AutoDiffXd(-0.1, [0.0])], dtype=object)
    out = laws.x.exact(xs, vs)
    assert [o.value() for o in out] == pytest.approx([laws.x.exact(0.2, 0.1), laws.x.exact(0.3, -0.1)])
    floats = laws.x.exact(np.array([0.2, 0.3, 0.4]), np.array([0.1, 0.0, -0.1]))
    assert floats == pytest.approx([laws.x.exact(0.2, 0.1), 0.0, laws.x.exact(0.4, -0.1)])


def quad_mean(coeffs, lo, hi):
    return quad(lambda p: P.polyval(p, coeffs), lo, hi, epsabs=1e-13, epsrel=1e-13)[0] / (hi - lo)


@pytest.mark.parametrize("name", ["three_obstacles", "hoist_over"])
def test_simplified_and_no_dry_models_follow_errata(name):
    from drake_crane.scenario import load_scenario
    scenario = load_scenario(name)
    cm = friction_laws(scenario, "CM")
    sm = friction_laws(scenario, FrictionModel.SM)
    nfm = friction_laws(scenario, "nfm")
    assert (cm.model, sm.model, nfm.model) == (FrictionModel.CM, FrictionModel.SM, FrictionModel.NFM)
    for axis, (params, (lo, hi)) in cm_axes(scenario).items():
        viscous = 0.5 * (params.viscous_pos + params.viscous_neg)
        dry = 0.5 * (quad_mean(params.dry_pos, lo, hi) + quad_mean(params.dry_neg, lo, hi))
        for law, expected_dry in ((getattr(sm, axis), dry), (getattr(nfm, axis), 0.0)):
            assert law.viscous_pos == pytest.approx(viscous, rel=1e-14)
            assert law.viscous_neg == pytest.approx(viscous, rel=1e-14)
            for x in np.linspace(lo, hi, 7):
                c_pos, c_neg = law.dry_bounds(x)
                assert c_pos == pytest.approx(expected_dry, rel=1e-12, abs=1e-14)
                assert c_neg == pytest.approx(expected_dry, rel=1e-12, abs=1e-14)
            assert law.exact(0.3, 0.2) == pytest.approx(viscous * 0.2 + expected_dry, rel=1e-12)
            assert law.exact(0.3, -0.2) == pytest.approx(-viscous * 0.2 - expected_dry, rel=1e-12)
    h = scenario.crane.friction.hoist
    assert sm.hoist == cm.hoist  # hoist unchanged in SM
    assert sm.hoist.exact(0.4, 0.1) == pytest.approx(h.viscous * 0.1 + h.dry)
    # NFM: no dry friction anywhere, the hoist keeps its viscous term
    assert nfm.hoist.exact(0.4, 0.1) == pytest.approx(h.viscous * 0.1, rel=1e-14)
    assert nfm.hoist.exact(0.4, -0.1) == pytest.approx(-h.viscous * 0.1, rel=1e-14)
    for law in nfm.axes:
        assert law.dry_bounds(0.3) == (0.0, 0.0)


def test_sm_uses_the_travel_range(three_obstacles):
    """A different travel range changes the SM dry magnitude (mean over the range)."""
    limits = dataclasses.replace(three_obstacles.limits, trolley_x=[0.0, 0.25])
    scenario = dataclasses.replace(three_obstacles, limits=limits)
    params = three_obstacles.crane.friction.x
    expected = 0.5 * (quad_mean(params.dry_pos, 0.0, 0.25) + quad_mean(params.dry_neg, 0.0, 0.25))
    assert friction_laws(scenario, "SM").x.dry_bounds(0.1)[0] == pytest.approx(expected, rel=1e-12)


def test_unknown_model_is_refused(three_obstacles):
    with pytest.raises(ValueError, match="unknown friction model"):
        friction_laws(three_obstacles, "XM")


def test_dry_bounds_and_slipping():
    law = AxisLaw(2.0, 3.0, (1.0, 2.0, 0.0, 0.0, 0.0), (0.5, 0.0, 1.0, 0.0, 0.0))
    assert law.dry_bounds(2.0) == pytest.approx((5.0, 4.5))
    assert law.slipping(2.0, +1.0) == pytest.approx((5.0, 2.0))
    assert law.slipping(2.0, -1.0) == pytest.approx((4.5, 3.0))
    other = law.with_dry([1, 0, 0, 0, 0], [2, 0, 0, 0, 0])
    assert other.dry_bounds(7.0) == pytest.approx((1.0, 2.0)) and other.viscous_pos == 2.0
