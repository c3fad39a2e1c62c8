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

Pushes (``pushes``, ``disturbances.py``): each push is a periodic unrestricted update event
whose offset is the push's time and whose period (``PUSH_PERIOD``) exceeds any run, i.e. an
event at that time exactly, once (Drake has no one-shot timed event). Its handler changes
the velocities (``disturbances.pushed_state``), gives the hoist the mode of its new
velocity and re-resolves the modes.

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
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (BasicVector, EventStatus, LeafSystem, UnrestrictedUpdateEvent,
                                       WitnessFunctionDirection)

from ..dynamics import rest_state
from ..scenario import Crane
from .disturbances import Push, merged_pushes, pushed_state
from .stick_slip_kernels import _crane_constants, _resolved_into, compiled_entry
from .stick_slip_modes import _MODE_NAMES, AXES, EPS_F, EPS_V, SLIP_NEG, SLIP_POS, STUCK, resolve_modes

PUSH_PERIOD = 1e9  # [s] period of a push's event: longer than any run, so it fires once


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

    ``pushes``: :class:`~.disturbances.Push` es applied at their times (see the module
    docstring; pushes at the same time add up).

    Within one context state, the ``resolved_dynamics`` port's cache serves the witnesses,
    knot checks and loggers; the derivatives solve anew at each integrator stage (see
    ``_evaluate``).
    """

    def __init__(self, crane: Crane, exact_rope_reaction: bool = False,
                 initial_payload: Sequence[float] = (0.0, 0.0, -0.45), pushes: Sequence[Push] = ()):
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
        self.push_times: tuple[float, ...] = ()
        merged = merged_pushes(pushes)
        if merged:  # the time of the last push applied (a push's event again at that time is a no-op)
            self._last_push = self.DeclareDiscreteState(BasicVector([-math.inf]))
        for time, velocity in merged:
            self.DeclarePeriodicUnrestrictedUpdateEvent(PUSH_PERIOD, time, self._push_handler(velocity))
            self.push_times += (time,)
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

    def _push_handler(self, velocity: np.ndarray):
        def on_push(context, state):
            t = float(context.get_time())
            if t <= context.get_discrete_state(self._last_push).value()[0]:
                return EventStatus.DidNothing()  # the event again after the runner re-initialized
            state.get_mutable_discrete_state(self._last_push).SetFromVector([t])
            old = self._modes(context)
            x = pushed_state(context.get_continuous_state_vector().CopyToVector(), velocity)
            modes = list(old)
            v = x[5]
            if v != context.get_continuous_state_vector()[5]:  # the hoist goes the way the push moves the rope
                modes[2] = SLIP_POS if v > 0.0 else SLIP_NEG if v < 0.0 else STUCK
            law = self._law.Eval(context).vector(x).tolist()
            modes, x = resolve_modes(self.crane, x, self._actuation.Eval(context).tolist(), law, modes,
                                     self.exact_rope_reaction)
            state.get_mutable_continuous_state().SetFromVector(np.array(x))
            state.get_mutable_discrete_state(self._mode_index).SetFromVector(np.array(modes, dtype=float))
            if modes != old:
                self.events.append((t, tuple(old), tuple(modes)))
            return EventStatus.Succeeded()

        return on_push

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
        None. For the runner's switch forecast (``runner.run_closed_loop``)."""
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
