"""``ReferenceCranePlant``: the 5-DOF overhead crane of eqs. (1)-(5) as a Drake ``LeafSystem``,
with friction as an input: the reference plant the tests check the physics on (a
MultibodyPlant oracle, linearization, flatness round trips). The simulator's plant is
:class:`~drake_crane.simulation.stick_slip.StickSlipCranePlant`; nothing in the package
imports this one.

Input ports
  * ``actuation``: [F_x, F_y, F_l] actuator forces [N] (F_l along increasing L).
  * ``friction``: [f_x, f_y, f_l] friction forces [N], opposing motion (subtracted).
Output ports
  * ``state``: [x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta, beta'].
  * ``payload_position``: [x_p, y_p, z_p] [m].

Supports scalar conversion (float, AutoDiffXd, Expression), so it can be linearized
with ``pydrake.systems.primitives.Linearize`` and inspected symbolically.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from .dynamics import STATE_SIZE, payload_position, rest_state, state_derivative
from .scenario import Crane


@TemplateSystem.define("ReferenceCranePlant_")
def ReferenceCranePlant_(T):

    class Impl(LeafSystem_[T]):
        """Overhead crane; ``exact_rope_reaction`` selects the exact form of eqs. (1)-(2) (docs/PAPER_NOTES.md)."""

        def _construct(self, crane: Crane, exact_rope_reaction: bool = False,
                       initial_payload=(0.0, 0.0, -0.45), converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self.crane = crane
            self.exact_rope_reaction = bool(exact_rope_reaction)
            self.initial_payload = tuple(float(v) for v in initial_payload)
            self._actuation = self.DeclareVectorInputPort("actuation", 3)
            self._friction = self.DeclareVectorInputPort("friction", 3)
            state_index = self.DeclareContinuousState(
                BasicVector_[T](rest_state(self.initial_payload).tolist()), 5, 5, 0)
            self.DeclareStateOutputPort("state", state_index)
            self.DeclareVectorOutputPort("payload_position", 3, self._calc_payload,
                                         prerequisites_of_calc={self.all_state_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.crane, other.exact_rope_reaction,
                            other.initial_payload, converter=converter)

        def get_actuation_input_port(self):
            return self._actuation

        def get_friction_input_port(self):
            return self._friction

        def SetRestState(self, context, payload) -> None:
            """Put the crane at rest with the payload at ``payload`` [m]."""
            context.SetContinuousState(rest_state(payload))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self._actuation.Eval(context)
            f = self._friction.Eval(context)
            xdot = state_derivative(self.crane, x, u, f, exact_rope_reaction=self.exact_rope_reaction)
            derivatives.get_mutable_vector().SetFromVector(np.array(xdot))

        def _calc_payload(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(np.array(payload_position(x[0], x[2], x[4], x[6], x[8])))

    return Impl


ReferenceCranePlant = ReferenceCranePlant_[None]
"""The float instantiation (``ReferenceCranePlant_[float]``)."""

__all__ = ["ReferenceCranePlant", "ReferenceCranePlant_", "STATE_SIZE"]
