"""The simulator's friction law (paper eqs. 6-10, exact sign) and its Drake block.

:class:`SimFrictionLaws` holds the law of each axis as plain numbers: direction-dependent
viscous coefficients and the position- and direction-dependent dry-friction bounds
(:class:`DryFunction`, possibly perturbed, see ``uncertainty.py``). :class:`FrictionLawSystem`
hands it to the plant as a :class:`CompiledFrictionLaw`, which the plant evaluates at its own
state: per axis the break-away bounds and the friction while slipping in each direction.
Which of them applies is the plant's stick/slip mode (``stick_slip.py``), so the law can be
swapped (nominal CM, perturbed CM, ...) without touching the plant.

Units: positions m, velocities m/s, forces N, viscous coefficients N s/m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from ..formulas import numba_form, slipping
from ..friction import AxisLaw, FrictionLaws
from ..scenario import polynomial

POSITION_INDEX = (0, 2, 4)  # x_t, y_t, L in the 10-state (velocities follow each)


@dataclass(frozen=True)
class DryFunction:
    """A dry-friction magnitude C(p) >= 0 [N] of the axis position p [m].

    ``C(p) = max(0, poly(coefficients, p) * (1 + variation * r(xi)))`` with
    ``r(xi) = sum_j shape[j] T_j(xi)`` (Chebyshev polynomials) of the normalized position
    ``xi = clip((2 p - lo - hi) / (hi - lo), -1, 1)`` over the travel range [lo, hi]. With
    ``variation = 0`` (the default) it is exactly the nominal polynomial (the clamp is
    inactive on the travel range, where scenarios guarantee C >= 0). See ``uncertainty.py``.
    """

    coefficients: tuple[float, ...]
    variation: float = 0.0
    shape: tuple[float, ...] = ()
    lo: float = 0.0
    hi: float = 1.0

    def factor(self, p: float) -> float:
        """The multiplicative perturbation 1 + variation r(xi) (1 when nominal)."""
        if self.variation == 0.0 or not self.shape:
            return 1.0
        xi = (2.0 * p - self.lo - self.hi) / (self.hi - self.lo) if self.hi > self.lo else 0.0
        xi = min(1.0, max(-1.0, xi))
        # Chebyshev recurrence T0 = 1, T1 = xi, T_{j+1} = 2 xi T_j - T_{j-1}.
        t_prev, t_cur, r = 1.0, xi, self.shape[0]
        for c in self.shape[1:]:
            r += c * t_cur
            t_prev, t_cur = t_cur, 2.0 * xi * t_cur - t_prev
        return 1.0 + self.variation * r

    def __call__(self, p: float) -> float:
        value = polynomial(self.coefficients, p)
        if self.variation != 0.0:
            value *= self.factor(p)
        return max(0.0, value) if self.variation != 0.0 else value


@dataclass(frozen=True)
class SimAxisFriction:
    """Friction law of one axis as the simulator uses it (exact sign, stick handled apart)."""

    viscous_pos: float  # D+ [N s/m]
    viscous_neg: float  # D- [N s/m]
    dry_pos: DryFunction  # C_pos(p) [N], bound toward +
    dry_neg: DryFunction  # C_neg(p) [N], bound toward -

    @staticmethod
    def from_axis_law(law: AxisLaw) -> "SimAxisFriction":
        return SimAxisFriction(float(law.viscous_pos), float(law.viscous_neg),
                               DryFunction(tuple(float(c) for c in law.dry_pos)),
                               DryFunction(tuple(float(c) for c in law.dry_neg)))

    def evaluate(self, p: float, v: float) -> tuple[float, float, float, float]:
        """(C_pos, C_neg, f if slipping +, f if slipping -) [N] at position p, velocity v."""
        c_pos, c_neg = self.dry_pos(p), self.dry_neg(p)
        return (c_pos, c_neg) + slipping(v, c_pos, c_neg, self.viscous_pos, self.viscous_neg)


@dataclass(frozen=True)
class SimFrictionLaws:
    """The simulator's friction laws of X, Y and the hoist."""

    x: SimAxisFriction
    y: SimAxisFriction
    hoist: SimAxisFriction

    @property
    def axes(self) -> tuple[SimAxisFriction, SimAxisFriction, SimAxisFriction]:
        return self.x, self.y, self.hoist

    @staticmethod
    def from_laws(laws: FrictionLaws) -> "SimFrictionLaws":
        return SimFrictionLaws(*(SimAxisFriction.from_axis_law(a) for a in laws.axes))

    def law_vector(self, state: Sequence[float]) -> list[float]:
        """The 12-vector of :class:`FrictionLawSystem` for a plant state (Python floats)."""
        out: list[float] = []
        for axis, i in zip(self.axes, POSITION_INDEX):
            out.extend(axis.evaluate(state[i], state[i + 1]))
        return out


# Packed law table: one row per dry function (x+, x-, y+, y-, hoist+, hoist-), columns
# [coefficients (COEFFICIENTS, low to high order), variation, lo, hi, viscous, shape length,
# shape (Chebyshev coefficients)].
COEFFICIENTS = 5
_VARIATION, _LO, _HI, _VISCOUS, _SHAPE_LENGTH, _SHAPE = range(COEFFICIENTS, COEFFICIENTS + 6)


_polynomial = numba_form(polynomial)
_slipping = numba_form(slipping)


@njit(cache=True)
def _dry(row, p):
    """:meth:`DryFunction.__call__` on one packed row (the same operations in the same order)."""
    value = _polynomial(row[:COEFFICIENTS], p)
    variation = row[_VARIATION]
    if variation == 0.0:
        return value
    n, lo, hi = int(row[_SHAPE_LENGTH]), row[_LO], row[_HI]
    if n > 0:
        xi = (2.0 * p - lo - hi) / (hi - lo) if hi > lo else 0.0
        xi = min(1.0, max(-1.0, xi))
        t_prev, t_cur, r = 1.0, xi, row[_SHAPE]
        for j in range(1, n):
            r += row[_SHAPE + j] * t_cur
            t_prev, t_cur = t_cur, 2.0 * xi * t_cur - t_prev
        value *= 1.0 + variation * r
    return max(0.0, value)


@njit(cache=True)
def law_vector_into(state, table, out):
    """:meth:`SimFrictionLaws.law_vector` into ``out`` (12,) from the packed ``table``
    (compiled: the plant evaluates it at every derivative evaluation)."""
    for k in range(3):
        p, v = state[2 * k], state[2 * k + 1]
        c_pos, c_neg = _dry(table[2 * k], p), _dry(table[2 * k + 1], p)
        out[4 * k] = c_pos
        out[4 * k + 1] = c_neg
        out[4 * k + 2], out[4 * k + 3] = _slipping(v, c_pos, c_neg, table[2 * k, _VISCOUS], table[2 * k + 1, _VISCOUS])


def pack(laws: SimFrictionLaws) -> np.ndarray:
    """The packed (6, columns) table of ``laws`` for :func:`law_vector_into`."""
    functions = [(f, v) for axis in laws.axes
                 for f, v in ((axis.dry_pos, axis.viscous_pos), (axis.dry_neg, axis.viscous_neg))]
    if any(len(f.coefficients) > COEFFICIENTS for f, _ in functions):
        raise ValueError(f"dry-friction polynomials have at most {COEFFICIENTS} coefficients")
    table = np.zeros((6, _SHAPE + max([len(f.shape) for f, _ in functions] + [1])))
    for i, (f, viscous) in enumerate(functions):
        # Zero-padded at the high end: Horner then starts with 0 * p + c_top, the same values.
        table[i, :len(f.coefficients)] = f.coefficients
        table[i, [_VARIATION, _LO, _HI, _VISCOUS, _SHAPE_LENGTH]] = (f.variation, f.lo, f.hi, viscous,
                                                                      len(f.shape))
        table[i, _SHAPE:_SHAPE + len(f.shape)] = f.shape
    return table


class CompiledFrictionLaw:
    """A :class:`SimFrictionLaws` ready for compiled evaluation: the value of
    :class:`FrictionLawSystem`'s output port, which the plant evaluates at its own state."""

    def __init__(self, laws: SimFrictionLaws):
        self.laws = laws
        self.table = pack(laws)

    def vector(self, state) -> np.ndarray:
        """The 12-vector of the law at a plant ``state`` (see :class:`FrictionLawSystem`)."""
        out = np.empty(12)
        law_vector_into(np.ascontiguousarray(state, dtype=float), self.table, out)
        return out


class FrictionLawSystem(LeafSystem):
    """The friction law block (paper eqs. 6-10, exact sign).

    Output ``friction_law`` (abstract): a :class:`CompiledFrictionLaw`, the law of every axis.
    At a plant state it gives, per axis (x, y, hoist), the 4 values
    ``[C_pos(p), C_neg(p), D+ v + C_pos(p), D- v - C_neg(p)]`` [N]: the break-away bounds and
    the friction while slipping in + / - direction; which applies is the plant's mode.

    Why an object and not these 12 values as a vector signal: the plant needs them at every
    state it is evaluated at (each integrator stage, each witness evaluation), so a signal
    computed by this block from the plant's state would cost a Drake evaluation of this
    block per stage. Like SceneGraph's ``QueryObject``, which MultibodyPlant evaluates at its
    own configuration, the law travels as a value the plant evaluates itself (compiled; the
    same numbers as :meth:`SimFrictionLaws.law_vector`, checked in the tests). Swapping the
    law (nominal CM, perturbed CM, identified, ...) is swapping this block's ``laws``; the
    plant is unchanged.
    """

    def __init__(self, laws: SimFrictionLaws):
        super().__init__()
        self.laws = laws
        self._law = CompiledFrictionLaw(laws)
        self.DeclareAbstractOutputPort("friction_law", lambda: AbstractValue.Make(self._law), self._calc,
                                       prerequisites_of_calc={self.nothing_ticket()})

    def _calc(self, context, output) -> None:
        output.set_value(self._law)
