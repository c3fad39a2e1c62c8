"""Friction laws of the paper (eqs. 6-10) and the three models CM, SM, NFM (docs/PAPER_NOTES.md).

One implementation serves every scalar type Drake uses: float (and numpy float arrays),
``AutoDiffXd`` and ``symbolic.Expression``. Two forms:

* ``exact``: f = D(v) v + C(x, v), with C = +C_pos(x) for v > 0, -C_neg(x) for v < 0
  and 0 at v = 0 (stiction itself is the simulator's business, see
  ``simulation/stick_slip.py``). This is what the simulator and the dense re-check use.
* ``smooth``: the sign replaced by s = tanh(v / v_eps) and the direction-dependent terms
  blended with w+ = (1 + s) / 2, w- = (1 - s) / 2:
  f = (w+ D+ + w- D-) v + s (w+ C_pos(x) + w- C_neg(x)). For the optimizer only.

Forces are in N, positions in m, velocities in m/s; positive friction opposes positive
velocity (it is subtracted in eqs. 1-3).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable, if_then_else

from .formulas import slipping, smooth_dry, smooth_sign, smooth_viscous
from .models import MODELS, FrictionModel  # noqa: F401  (re-exported: the models' home is models.py)
from .scenario import Scenario, polynomial

DEFAULT_V_EPS = 2e-3  # smoothing velocity of tanh in the smooth form [m/s]




def _indicators(v):
    """(1 if v > 0 else 0, 1 if v < 0 else 0) for float, arrays, AutoDiffXd, Expression."""
    if isinstance(v, (Expression, Variable)):
        return if_then_else(v > 0, 1.0, 0.0), if_then_else(v < 0, 1.0, 0.0)
    if isinstance(v, AutoDiffXd):
        value = v.value()
        return float(value > 0), float(value < 0)
    arr = np.asarray(v)
    if arr.dtype == object:
        pairs = [_indicators(e) for e in arr.ravel()]
        pos = np.array([p for p, _ in pairs], dtype=object).reshape(arr.shape)
        neg = np.array([n for _, n in pairs], dtype=object).reshape(arr.shape)
        return pos, neg
    if arr.ndim == 0:
        return float(arr > 0), float(arr < 0)
    return (arr > 0).astype(float), (arr < 0).astype(float)


@dataclass(frozen=True)
class AxisLaw:
    """Friction law of one axis: f = D(v) v + C(x, v) [N].

    ``dry_pos``/``dry_neg`` are the coefficients c0..c4 of the dry-friction magnitudes
    C_pos(x), C_neg(x) >= 0 [N] as functions of the axis position x [m].
    """

    viscous_pos: float
    viscous_neg: float
    dry_pos: tuple[float, ...]
    dry_neg: tuple[float, ...]

    def dry_bounds(self, position):
        """(C_pos(x), C_neg(x)) [N]: the break-away bounds toward + and toward -."""
        return polynomial(self.dry_pos, position), polynomial(self.dry_neg, position)

    def exact(self, position, velocity):
        """Friction with the exact sign, 0 at v = 0 [N]."""
        pos, neg = _indicators(velocity)
        c_pos, c_neg = self.dry_bounds(position)
        f_pos, f_neg = slipping(velocity, c_pos, c_neg, self.viscous_pos, self.viscous_neg)
        return pos * f_pos + neg * f_neg

    def smooth(self, position, velocity, v_eps: float = DEFAULT_V_EPS):
        """Friction with tanh(v / v_eps) in place of sign(v) [N]."""
        # AutoDiffXd's tanh overflows cosh() internally for |v| >~ 350 v_eps (value and
        # derivative are still right); numpy would report that FP flag as a RuntimeWarning.
        with np.errstate(over="ignore", invalid="ignore"):
            s = smooth_sign(velocity, 1.0 / v_eps)
        c_pos, c_neg = self.dry_bounds(position)
        return smooth_viscous(s, velocity, self.viscous_pos, self.viscous_neg) + smooth_dry(s, c_pos, c_neg)

    def slipping(self, position, velocity_sign: float):
        """Dry magnitude and viscous coefficient for slipping in direction ``velocity_sign``."""
        c_pos, c_neg = self.dry_bounds(position)
        if velocity_sign > 0:
            return c_pos, self.viscous_pos
        return c_neg, self.viscous_neg

    def with_dry(self, dry_pos, dry_neg) -> "AxisLaw":
        """A copy with other dry-friction polynomials (used for uncertainty studies)."""
        return replace(self, dry_pos=tuple(float(c) for c in dry_pos),
                       dry_neg=tuple(float(c) for c in dry_neg))


@dataclass(frozen=True)
class FrictionLaws:
    """The friction laws of the three actuated axes under one model."""

    model: FrictionModel
    x: AxisLaw  # function of x_t
    y: AxisLaw  # function of y_t
    hoist: AxisLaw  # constant in L

    @property
    def axes(self) -> tuple[AxisLaw, AxisLaw, AxisLaw]:
        return self.x, self.y, self.hoist

    def forces(self, x_t, x_t_dot, y_t, y_t_dot, L, L_dot, *, smooth: bool = False,
               v_eps: float = DEFAULT_V_EPS):
        """Friction forces (f_x, f_y, f_l) [N] at trolley position/velocity and rope length/rate."""
        if smooth:
            return (self.x.smooth(x_t, x_t_dot, v_eps), self.y.smooth(y_t, y_t_dot, v_eps),
                    self.hoist.smooth(L, L_dot, v_eps))
        return self.x.exact(x_t, x_t_dot), self.y.exact(y_t, y_t_dot), self.hoist.exact(L, L_dot)


def _mean_over(coefficients, lo: float, hi: float) -> float:
    """Mean of a polynomial c0 + c1 p + ... over [lo, hi] (exact integral)."""
    if hi <= lo:
        return float(polynomial(np.asarray(coefficients, float), lo))
    integral = sum(c * (hi ** (k + 1) - lo ** (k + 1)) / (k + 1) for k, c in enumerate(coefficients))
    return float(integral / (hi - lo))


def _constant(value: float) -> tuple[float, ...]:
    return (float(value), 0.0, 0.0, 0.0, 0.0)


def complete_laws(scenario: Scenario) -> FrictionLaws:
    """CM: the scenario's friction exactly as written."""
    f = scenario.crane.friction

    def axis(a) -> AxisLaw:
        return AxisLaw(float(a.viscous_pos), float(a.viscous_neg),
                       tuple(float(c) for c in a.dry_pos), tuple(float(c) for c in a.dry_neg))

    hoist = AxisLaw(float(f.hoist.viscous), float(f.hoist.viscous),
                    _constant(f.hoist.dry), _constant(f.hoist.dry))
    return FrictionLaws(FrictionModel.CM, axis(f.x), axis(f.y), hoist)


def friction_laws(scenario: Scenario, model: "str | FrictionModel") -> FrictionLaws:
    """The friction laws of ``model``, SM and NFM derived from the CM parameters (docs/PAPER_NOTES.md, "The three friction models")."""
    model = FrictionModel.parse(model)
    cm = complete_laws(scenario)
    if model is FrictionModel.CM:
        return cm
    travel = {"x": scenario.limits.trolley_x, "y": scenario.limits.trolley_y}

    def simplified(law: AxisLaw, name: str, keep_dry: bool) -> AxisLaw:
        viscous = 0.5 * (law.viscous_pos + law.viscous_neg)
        lo, hi = travel[name]
        dry = 0.5 * (_mean_over(law.dry_pos, lo, hi) + _mean_over(law.dry_neg, lo, hi))
        dry = dry if keep_dry else 0.0
        return AxisLaw(viscous, viscous, _constant(dry), _constant(dry))

    keep = model is FrictionModel.SM
    hoist = cm.hoist if keep else replace(cm.hoist, dry_pos=_constant(0.0), dry_neg=_constant(0.0))
    return FrictionLaws(model, simplified(cm.x, "x", keep), simplified(cm.y, "y", keep), hoist)


def scaled_dry_friction(scenario: Scenario, scales) -> Scenario:
    """A copy of ``scenario`` with each axis's dry friction scaled: C_pos, C_neg of x and y and
    C_l of the hoist multiplied by ``scales`` = (s_x, s_y, s_l) (the viscous parts kept), e.g.
    the dry friction a running crane shows (the replanning's online friction estimate)."""
    s_x, s_y, s_l = (float(s) for s in scales)
    f = scenario.crane.friction

    def axis(a, s: float):
        return replace(a, dry_pos=[s * float(c) for c in a.dry_pos], dry_neg=[s * float(c) for c in a.dry_neg])

    friction = replace(f, x=axis(f.x, s_x), y=axis(f.y, s_y), hoist=replace(f.hoist, dry=s_l * float(f.hoist.dry)))
    return replace(scenario, crane=replace(scenario.crane, friction=friction))
