"""True stick-slip friction for the simulator (no ``tanh``): the hybrid crane plant that owns
the per-axis stick/slip mode (the friction law it applies is ``friction_law.py``).

Why the mode lives in the plant
  When an axis sticks, its velocity must be set to exactly zero, and Drake lets an event
  change only the state of the system that owns it. The plant owns the velocities, so it
  owns the mode (discrete state, one value per axis: ``STUCK = 0``, ``SLIP_POS = +1``,
  ``SLIP_NEG = -1``), the witness functions and the reset. The stiction force of a stuck
  axis is a constraint (reaction) force: the plant solves for it. The friction *law*
  (viscous and dry terms, the position- and direction-dependent dry bounds) stays its own
  block, :class:`~.friction_law.FrictionLawSystem`, so that the simulated law can be
  swapped (nominal CM, perturbed CM, ...) without touching the plant.

Mode logic (per axis k with velocity v_k)
  * slipping + : friction ``f = D+ v + C_pos(x)``; switch condition ``v + eps_v`` (positive
    then non-positive) -> velocity reached zero -> stick.
  * slipping - : friction ``f = D- v - C_neg(x)``; condition ``-v + eps_v``.
  * stuck      : ``v = 0`` exactly, position derivative and acceleration exactly zero; the
    friction ``f_k`` is the force that keeps every stuck axis still (a small linear solve,
    since ``dynamics.accelerations`` is affine in the friction forces). Condition
    ``min(C_pos(x) - f_k, C_neg(x) + f_k) + eps_f``: non-positive once the push exceeds the
    bound toward + (C_pos) or toward - (C_neg).
  * One witness function per mode set (27, declared in the constructor): the minimum of the
    three axes' conditions. It goes positive -> non-positive exactly when the first axis
    condition does, and the event re-resolves all axes whichever switched, so this is the
    same hybrid logic as one witness per axis with a third of the witness evaluations.
  * At every switch :func:`resolve_modes` recomputes a consistent mode set: axes whose
    velocity reached zero stick; a stuck axis whose required force exceeds its bound
    (by eps_f or more) breaks away in the direction it is pushed (the worst one first, then the rest
    re-solved), and an axis released at zero velocity whose acceleration points backwards
    sticks again. So a velocity reversal passes through stick (possibly for zero time).

``eps_v = 1e-12 m/s`` and ``eps_f = 1e-9 N`` make the witnesses strictly positive
right after a switch (Drake triggers on positive -> non-positive) and are the tolerances of
the switch conditions (a slipping axis may carry a velocity of the wrong sign up to eps_v
before it sticks); they are far below any physical scale.
"""

from __future__ import annotations

import itertools
import math
from typing import Sequence

import numpy as np
from numba import njit, typeof
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (BasicVector, EventStatus, LeafSystem, UnrestrictedUpdateEvent,
                                       WitnessFunctionDirection)

from ..dynamics import rest_state
from ..scenario import Crane
from .friction_law import law_vector_into

STUCK, SLIP_POS, SLIP_NEG = 0, 1, -1
AXES = ("x", "y", "hoist")
VELOCITY_INDEX = (1, 3, 5)  # x_t', y_t', L' in the 10-state
EPS_V = 1e-12  # [m/s] witness offset after a switch
EPS_F = 1e-9  # [N] witness offset of the break-away bounds
NO_MARGIN = 1e30  # margin reported for a slipping axis [N]
_MODE_NAMES = {STUCK: "stuck", SLIP_POS: "slipping +", SLIP_NEG: "slipping -"}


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


def constrained_dynamics(crane: Crane, state: Sequence[float], actuation: Sequence[float],
                         law: Sequence[float], modes: Sequence[int], exact_rope_reaction: bool
                         ) -> tuple[list[float], list[float], list[float]]:
    """Accelerations (5), friction (3) and break-away margins (6) under ``modes``.

    Slipping axes take the law's friction for their direction; stuck axes take the friction
    that makes their accelerations exactly zero (a linear solve: the accelerations are
    affine in the friction forces). Margins per axis are ``(C_pos - f, C_neg + f)`` for
    stuck axes (>= 0 while the stick is consistent) and ``NO_MARGIN`` for slipping ones.
    """
    r = _resolved_law(_crane_constants(crane), np.array(state, dtype=float), np.array(actuation, dtype=float),
                      np.array(law, dtype=float), np.array(modes, dtype=float), bool(exact_rope_reaction))
    return r[1:10:2].tolist(), r[10:13].tolist(), r[13:19].tolist()


def resolve_modes(crane: Crane, state: Sequence[float], actuation: Sequence[float],
                  law: Sequence[float], modes: Sequence[int], exact_rope_reaction: bool
                  ) -> tuple[list[int], list[float]]:
    """A consistent mode set and state at a switching instant (see the module docstring).

    Returns (modes, state) with the velocities of stuck axes set to exactly zero.
    """
    x = [float(v) for v in state]
    modes = [int(m) for m in modes]
    for k, i in enumerate(VELOCITY_INDEX):
        if modes[k] == STUCK and x[i] != 0.0:  # a velocity set from outside (initial state)
            modes[k] = SLIP_POS if x[i] > 0.0 else SLIP_NEG
        elif modes[k] != STUCK and modes[k] * x[i] <= 0.0:
            modes[k] = STUCK
        if modes[k] == STUCK:
            x[i] = 0.0
    for _ in range(8):
        acc, f, margins = constrained_dynamics(crane, x, actuation, law, modes, exact_rope_reaction)
        # Break away the stuck axis with the largest violation, beyond its bound by at least
        # eps_f (the witness condition; keeps an axis whose bound is 0, possible under a large
        # friction perturbation, from "breaking away" under rounding noise of 1e-16 N).
        worst, worst_value, direction = -1, -EPS_F, STUCK
        for k in range(3):
            if modes[k] != STUCK:
                continue
            for d, margin in ((SLIP_POS, margins[2 * k]), (SLIP_NEG, margins[2 * k + 1])):
                if margin <= worst_value:
                    worst, worst_value, direction = k, margin, d
        if worst >= 0:
            modes[worst] = direction
            continue
        # An axis at zero velocity whose acceleration opposes its slip direction sticks.
        back = [k for k in range(3) if modes[k] != STUCK and x[VELOCITY_INDEX[k]] == 0.0
                and modes[k] * acc[k] < 0.0]
        if not back:
            break
        modes[back[0]] = STUCK
    return modes, x


class StickSlipCranePlant(LeafSystem):
    """The crane of eqs. (1)-(5) with per-axis stick-slip (mode in discrete state).

    Input ports
      * ``actuation``: [F_x, F_y, F_l] [N].
      * ``friction_law`` (abstract): the :class:`~.friction_law.CompiledFrictionLaw` of
        :class:`~.friction_law.FrictionLawSystem`, which the plant evaluates at its state.
    Output ports
      * ``state``: the 10-state (FORMAT.md order).
      * ``payload_position``: [x_p, y_p, z_p] [m].
      * ``mode``: [m_x, m_y, m_hoist] in {-1, 0, +1} (0 = stuck).
      * ``resolved_dynamics``: [state derivative (10), friction (3), margins (6)].
      * ``friction``: the friction forces actually applied [f_x, f_y, f_l] [N].
      * ``breakaway_margin``: per axis (C_pos - f, C_neg + f) [N] (1e30 while slipping).

    Within one context state, the ``resolved_dynamics`` port's cache serves the witnesses,
    knot checks and loggers; the derivatives solve anew at each integrator stage (see
    ``_evaluate``).
    """

    def __init__(self, crane: Crane, exact_rope_reaction: bool = False,
                 initial_payload: Sequence[float] = (0.0, 0.0, -0.45)):
        super().__init__()
        self.crane = crane
        self.exact_rope_reaction = bool(exact_rope_reaction)
        self.initial_payload = tuple(float(v) for v in initial_payload)
        self._actuation = self.DeclareVectorInputPort("actuation", 3)
        self._law = self.DeclareAbstractInputPort("friction_law", AbstractValue.Make(None))
        self._xc = self.DeclareContinuousState(BasicVector(rest_state(self.initial_payload)), 5, 5, 0)
        self._mode_index = self.DeclareDiscreteState(3)
        # The hot paths read the state and the modes through these ports (Drake's cached
        # copies): one Python-to-C++ call each instead of two.
        self._state = self.DeclareStateOutputPort("state", self._xc)
        self.DeclareVectorOutputPort("payload_position", 3, self._calc_payload,
                                     prerequisites_of_calc={self.xc_ticket()})
        self._mode = self.DeclareStateOutputPort("mode", self._mode_index)
        # The constrained dynamics [xdot (10), friction (3), margins (6)] (Drake's cache of
        # this port serves the witnesses, the knot check and the loggers; the derivatives
        # compute the same values directly, see DoCalcTimeDerivatives).
        self._resolved = self.DeclareVectorOutputPort("resolved_dynamics", 19, self._calc_resolved)
        self.DeclareVectorOutputPort("friction", 3, self._calc_friction)
        self.DeclareVectorOutputPort("breakaway_margin", 6, self._calc_margin)
        # One witness function per mode set: the minimum of the per-axis switch conditions
        # (see the module docstring).
        event = UnrestrictedUpdateEvent(self._on_switch)
        direction = WitnessFunctionDirection.kPositiveThenNonPositive
        self._witnesses: dict[tuple[int, ...], list] = {}
        for modes in itertools.product((STUCK, SLIP_POS, SLIP_NEG), repeat=3):
            self._witnesses[modes] = [self.MakeWitnessFunction(
                "switch from " + ", ".join(f"{name} {_MODE_NAMES[m]}" for name, m in zip(AXES, modes)),
                direction, self._switch_witness(modes), event)]
        self._constants = _crane_constants(crane)
        self._solve = None  # _resolved_into's compiled entry, made by the first _evaluate
        self.DeclareInitializationUnrestrictedUpdateEvent(self._on_initialize)
        # Mode changes of the last simulation: (time [s], old modes, new modes). A record kept
        # on the system (the runner clears it before a run, see ClearEvents), not state.
        self.events: list[tuple[float, tuple[int, ...], tuple[int, ...]]] = []

    # --- ports ---------------------------------------------------------------------------
    def get_actuation_input_port(self):
        return self._actuation

    def get_friction_law_input_port(self):
        return self._law

    def SetRestState(self, context, payload) -> None:
        """Rest with the payload at ``payload`` [m], all axes stuck."""
        context.SetContinuousState(rest_state(payload))
        context.SetDiscreteState(self._mode_index, np.zeros(3))

    # --- dynamics ------------------------------------------------------------------------
    def _modes(self, context) -> list[int]:
        return [int(m) for m in context.get_discrete_state(self._mode_index).value()]

    def _evaluate(self, context) -> np.ndarray:
        """The constrained dynamics at ``context`` as an array: state derivative (10), friction
        (3), break-away margins (6); a pure function of (state, modes, actuation, friction law).

        No memo: the compiled solve costs about as much as building and comparing a key of
        its inputs (an exact-equality memo of the last evaluation served 16 % of the calls and
        cost 1.3 % more instructions per run than it saved)."""
        x = self._state.Eval(context)
        modes = self._mode.Eval(context)
        F = self._actuation.Eval(context)
        value = np.empty(19)
        args = (self._constants, x, F, self._law.Eval(context).table, modes, self.exact_rope_reaction, value)
        if self._solve is None:  # the first call compiles (or loads) the solve for these types
            self._solve = compiled_entry(_resolved_into, *args)
        else:
            self._solve(*args)
        return value

    def _law_vector(self, context) -> list[float]:
        """The friction law's 12 values at this context's state (floats)."""
        return self._law.Eval(context).vector(context.get_continuous_state().CopyToVector()).tolist()

    def _calc_resolved(self, context, output) -> None:
        output.SetFromVector(self._evaluate(context))

    def _calc_friction(self, context, output) -> None:
        output.SetFromVector(self._resolved.Eval(context)[10:13])

    def _calc_margin(self, context, output) -> None:
        output.SetFromVector(self._resolved.Eval(context)[13:19])

    def _calc_payload(self, context, output) -> None:
        x_t, _, y_t, _, L, _, a, _, b, _ = context.get_continuous_state().CopyToVector().tolist()
        sa = math.sin(a)  # dynamics.payload_position on floats
        output.SetFromVector([x_t + L * sa * math.sin(b), y_t + L * math.cos(a), -L * sa * math.cos(b)])

    def DoCalcTimeDerivatives(self, context, derivatives) -> None:
        # Straight from the solve, not through the resolved_dynamics port: the integrator's
        # stage states are seen once, so Drake's cache of the port would not be reused.
        derivatives.SetFromVector(self._evaluate(context)[:10])

    # --- hybrid logic --------------------------------------------------------------------
    def _switch_witness(self, modes: tuple[int, ...]):
        """The witness function of mode set ``modes``: the minimum over the axes of
        ``+-v + eps_v`` (slipping +/-) and ``min(C_pos - f, C_neg + f) + eps_f`` (stuck)."""
        stuck = [13 + 2 * k for k in range(3) if modes[k] == STUCK]  # margins in the resolved vector
        slipping = [(2 * k, float(modes[k])) for k in range(3) if modes[k] != STUCK]  # velocity index

        def calc_with_stuck(context) -> float:
            # Through the resolved_dynamics port: its cached value serves the witness value at
            # the start of a step, the knot check and the loggers (its velocity entries are
            # the state's velocities, copied).
            r = self._resolved.Eval(context).tolist()
            w = min(min(r[i], r[i + 1]) for i in stuck) + EPS_F
            for i, sign in slipping:
                w = min(w, sign * r[i] + EPS_V)
            return w

        def calc_slipping(context) -> float:
            x = self._state.Eval(context).tolist()
            return min(sign * x[i + 1] for i, sign in slipping) + EPS_V

        return calc_with_stuck if stuck else calc_slipping

    def DoGetWitnessFunctions(self, context):
        # Keyed by ints; the discrete state holds the same values as floats (equal keys).
        return self._witnesses[tuple(self._mode.Eval(context).tolist())]

    def _apply(self, context, state) -> None:
        old = self._modes(context)
        modes, x = resolve_modes(self.crane, context.get_continuous_state_vector().CopyToVector(),
                                 self._actuation.Eval(context).tolist(), self._law_vector(context),
                                 old, self.exact_rope_reaction)
        state.get_mutable_continuous_state().SetFromVector(np.array(x))
        state.get_mutable_discrete_state(self._mode_index).SetFromVector(np.array(modes, dtype=float))
        if modes != old:
            self.events.append((float(context.get_time()), tuple(old), tuple(modes)))

    def _on_switch(self, context, event, state):
        self._apply(context, state)
        return EventStatus.Succeeded()

    def _on_initialize(self, context, state):
        self._apply(context, state)
        return EventStatus.Succeeded()

    def ClearEvents(self) -> None:
        """Forget the switch record (call before a new simulation)."""
        self.events = []

    def SwitchConditions(self, context) -> tuple[tuple[float, ...], list[float], list[float | None]]:
        """(modes, terms, rates): per axis the term of the active witness function (whose
        value is their minimum) and its time derivative where it is known exactly. Slipping
        +/-: ``+-v + eps_v`` and ``+-v'``; stuck: ``min(C_pos - f, C_neg + f) + eps_f`` and
        None. For the runner's switch forecast (``closed_loop.run_closed_loop``)."""
        modes = tuple(self._mode.Eval(context).tolist())
        r = self._resolved.Eval(context).tolist()
        terms: list[float] = []
        rates: list[float | None] = []
        for k, m in enumerate(modes):
            if m == STUCK:
                terms.append(min(r[13 + 2 * k], r[14 + 2 * k]) + EPS_F)
                rates.append(None)
            else:
                terms.append(m * r[2 * k] + EPS_V)
                rates.append(m * r[2 * k + 1])
        return modes, terms, rates

    def ResolveIfInconsistent(self, context) -> bool:
        """Re-check the modes in this system's ``context`` after an input jumped (the
        feedforward at a knot): a stuck axis pushed beyond its bound by eps_f or more breaks
        away now. Returns True if the state changed (the caller must re-initialize the
        Simulator so that it re-reads the active witnesses)."""
        if min(self._resolved.Eval(context).tolist()[13:19]) + EPS_F > 0.0:
            return False
        old = self._modes(context)
        modes, x = resolve_modes(self.crane, context.get_continuous_state_vector().CopyToVector(),
                                 self._actuation.Eval(context).tolist(), self._law_vector(context),
                                 old, self.exact_rope_reaction)
        if modes == old:
            return False
        context.SetContinuousState(np.array(x))
        context.SetDiscreteState(self._mode_index, np.array(modes, dtype=float))
        self.events.append((float(context.get_time()), tuple(old), tuple(modes)))
        return True
