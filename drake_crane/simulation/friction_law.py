"""The simulator's friction law (paper eqs. 6-10, exact sign) and its Drake block.

:class:`SimFrictionLaws` holds the law of each axis as plain numbers: direction-dependent
viscous coefficients and the position- and direction-dependent dry-friction bounds
(:class:`DryFunction`, possibly perturbed, see ``uncertainty.py``). :class:`FrictionLawSystem`
evaluates it for the plant: from the plant state, per axis the break-away bounds and the
friction while slipping in each direction. Which of them applies is the plant's stick/slip
mode (``stick_slip.py``), so the law can be swapped (nominal CM, perturbed CM, ...) without
touching the plant.

Units: positions m, velocities m/s, forces N, viscous coefficients N s/m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit
from pydrake.systems.framework import LeafSystem

from ..friction import AxisLaw, FrictionLaws

POSITION_INDEX = (0, 2, 4)  # x_t, y_t, L in the 10-state (velocities follow each)


def _horner(coefficients: Sequence[float], x: float) -> float:
    result = coefficients[-1]
    for c in coefficients[-2::-1]:
        result = result * x + c
    return result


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
        value = _horner(self.coefficients, p)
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
        return c_pos, c_neg, self.viscous_pos * v + c_pos, self.viscous_neg * v - c_neg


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


@njit(cache=True)
def _dry(coefficients, variation, shape, lo, hi, p):
    """:meth:`DryFunction.__call__` on arrays (the same operations in the same order)."""
    value = coefficients[-1]
    for j in range(coefficients.shape[0] - 2, -1, -1):
        value = value * p + coefficients[j]
    if variation == 0.0:
        return value
    if shape.shape[0] > 0:
        xi = (2.0 * p - lo - hi) / (hi - lo) if hi > lo else 0.0
        xi = min(1.0, max(-1.0, xi))
        t_prev, t_cur, r = 1.0, xi, shape[0]
        for j in range(1, shape.shape[0]):
            r += shape[j] * t_cur
            t_prev, t_cur = t_cur, 2.0 * xi * t_cur - t_prev
        value *= 1.0 + variation * r
    return max(0.0, value)


@njit(cache=True)
def _law_vector(state, coefficients, variation, shape, shape_length, lo, hi, viscous, out):
    """:meth:`SimFrictionLaws.law_vector` into ``out`` (12,) (compiled: every derivative
    evaluation of the closed loop needs it). Function i = 2 axis + (0: C_pos, 1: C_neg)."""
    for k in range(3):
        p, v = state[2 * k], state[2 * k + 1]
        i, j = 2 * k, 2 * k + 1
        c_pos = _dry(coefficients[i], variation[i], shape[i, :shape_length[i]], lo[i], hi[i], p)
        c_neg = _dry(coefficients[j], variation[j], shape[j, :shape_length[j]], lo[j], hi[j], p)
        out[4 * k] = c_pos
        out[4 * k + 1] = c_neg
        out[4 * k + 2] = viscous[i] * v + c_pos
        out[4 * k + 3] = viscous[j] * v - c_neg


class FrictionLawSystem(LeafSystem):
    """The friction law block (paper eqs. 6-10, exact sign).

    Input ``state`` (10). Output ``friction_law`` (12): per axis (x, y, hoist)
    ``[C_pos(p), C_neg(p), D+ v + C_pos(p), D- v - C_neg(p)]`` [N]: the break-away bounds
    and the friction while slipping in + / - direction. Which applies is the plant's mode.
    The output depends on the state input only (declared, so Drake recomputes it only when
    the state changes) and is :meth:`SimFrictionLaws.law_vector`, evaluated by compiled code
    (the same operations; checked in the tests).
    """

    def __init__(self, laws: SimFrictionLaws):
        super().__init__()
        self.laws = laws
        functions = [f for axis in laws.axes for f in (axis.dry_pos, axis.dry_neg)]
        width = max(len(f.coefficients) for f in functions)
        # Zero-padded at the high end: Horner then starts with 0 * p + c_top, the same values.
        self._coefficients = np.zeros((6, width))
        for i, f in enumerate(functions):
            self._coefficients[i, :len(f.coefficients)] = f.coefficients
        self._shape = np.zeros((6, max([len(f.shape) for f in functions] + [1])))
        self._shape_length = np.zeros(6, dtype=np.int64)
        for i, f in enumerate(functions):
            self._shape[i, :len(f.shape)] = f.shape
            self._shape_length[i] = len(f.shape)
        self._variation = np.array([f.variation for f in functions], dtype=float)
        self._lo = np.array([f.lo for f in functions], dtype=float)
        self._hi = np.array([f.hi for f in functions], dtype=float)
        self._viscous = np.array([v for axis in laws.axes for v in (axis.viscous_pos, axis.viscous_neg)],
                                 dtype=float)
        self._state = self.DeclareVectorInputPort("state", 10)
        self.DeclareVectorOutputPort("friction_law", 12, self._calc,
                                     prerequisites_of_calc={self._state.ticket()})

    def _calc(self, context, output) -> None:
        _law_vector(self._state.Eval(context), self._coefficients, self._variation, self._shape,
                    self._shape_length, self._lo, self._hi, self._viscous, output.get_mutable_value())
