"""Differential flatness of the crane: payload position is the flat output (paper Sec. II-C).

From the payload position and its derivatives up to the 4th (snap) follow the whole
plant state, the trolley and hoist accelerations, the rope tension and the actuator
forces, friction included (eq. 16). With q = [x_p'', y_p'', z_p'' + g] (docs/PAPER_NOTES.md, Misprints 4):

    L   = -z_p |q| / q_z,   x_t = x_p - z_p q_x / q_z,   y_t = y_p - z_p q_y / q_z,
    alpha = atan2(sqrt(q_x^2 + q_z^2), -q_y),   beta = atan2(-q_x, q_z).

Derivatives are carried exactly by a second-order :class:`Jet` (value, first and second
time derivative), so one implementation serves numpy arrays (vectorized over samples)
and Drake scalars (AutoDiffXd, Expression) in object arrays alike.

Array layout: ``derivatives`` has shape (..., 3, 5): axis (x, y, z) by order 0..4 [m, m/s,
m/s^2, m/s^3, m/s^4]. :func:`flat_derivatives` builds it from the plan's 12-vector flat
state and 3-vector snap.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .dynamics import net_hoist_force, rope_reaction
from .formulas import jet_div, jet_mul, trolley_jets
from .friction import DEFAULT_V_EPS, FrictionLaws
from .scenario import Crane


@dataclass(frozen=True)
class Jet:
    """A quantity with its first two time derivatives; exact arithmetic (the Leibniz rules of
    :mod:`drake_crane.formulas`)."""

    v: object  # value
    d: object  # first derivative
    dd: object  # second derivative

    @staticmethod
    def lift(value) -> "Jet":
        return value if isinstance(value, Jet) else Jet(value, 0.0 * value, 0.0 * value)

    def __add__(self, o):
        o = Jet.lift(o)
        return Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o):
        return self + (-Jet.lift(o))

    def __rsub__(self, o):
        return Jet.lift(o) - self

    def __mul__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.v * o, self.d * o, self.dd * o)
        return Jet(*jet_mul(self.v, self.d, self.dd, o.v, o.d, o.dd))

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Jet):
            return self * (1.0 / o)
        return Jet(*jet_div(self.v, self.d, self.dd, o.v, o.d, o.dd))

    def sin(self) -> "Jet":
        s, c = np.sin(self.v), np.cos(self.v)
        return Jet(s, c * self.d, c * self.dd - s * self.d * self.d)

    def cos(self) -> "Jet":
        s, c = np.sin(self.v), np.cos(self.v)
        return Jet(c, -s * self.d, -s * self.dd - c * self.d * self.d)


def flat_derivatives(flat: np.ndarray, snap: np.ndarray) -> np.ndarray:
    """(..., 3, 5) derivative array from flat states (..., 12) and snaps (..., 3)."""
    flat = np.asarray(flat)
    snap = np.asarray(snap)
    return np.concatenate([flat.reshape(flat.shape[:-1] + (3, 4)), snap[..., None]], axis=-1)


@dataclass
class FlatMap:
    """Everything the flat output determines, each of shape (...) or (..., k)."""

    state: np.ndarray  # (..., 10) plant state
    x_t_ddot: object  # trolley X acceleration [m/s^2]
    y_t_ddot: object  # trolley Y acceleration [m/s^2]
    L_ddot: object  # rope acceleration [m/s^2]
    alpha_ddot: object  # [rad/s^2]
    beta_ddot: object  # [rad/s^2]
    tension: object  # rope tension J_l L'' - (F_l - f_l) [N], > 0 for a taut rope
    friction: np.ndarray  # (..., 3) friction forces [f_x, f_y, f_l] [N]
    forces: np.ndarray  # (..., 3) actuator forces [F_x, F_y, F_l] [N]

    @property
    def trolley(self) -> np.ndarray:
        """Trolley position (..., 3) [m]."""
        s = self.state
        return np.stack([s[..., 0], s[..., 2], 0.0 * s[..., 0]], axis=-1)


def crane_with_payload(crane: Crane, mass: float) -> Crane:
    """``crane`` carrying a payload of ``mass`` [kg] instead of its ``mass_payload``.

    Along a fixed flat output only the forces change with the payload mass, affinely
    (:func:`flat_map`: P = F_l - f_l = J_l L'' + m_p (...), F_x and F_y add P times the rope
    direction, the friction follows the motion); the rope tension is m_p times a factor of the
    motion, so its sign does not depend on m_p."""
    return dataclasses.replace(crane, mass_payload=float(mass))


def trolley_coordinates(derivatives: np.ndarray, gravity: float):
    """Jets of (x_t, y_t, L, alpha, beta) from the flat output's derivatives (..., 3, 5)
    (:func:`drake_crane.formulas.trolley_jets`, the formulas of the module docstring)."""
    d = derivatives
    jets = trolley_jets([d[..., a, i] for a in range(3) for i in range(5)], gravity)
    return tuple(Jet(*jets[3 * k:3 * k + 3]) for k in range(5))


def flat_map(crane: Crane, laws: FrictionLaws, derivatives: np.ndarray, *, smooth: bool = True,
             v_eps: float = DEFAULT_V_EPS, exact_rope_reaction: bool = False) -> FlatMap:
    """States, accelerations, tension and actuator forces from the flat output.

    ``derivatives``: (..., 3, 5) payload derivatives. ``smooth`` selects the friction form
    (tanh for the optimizer, exact sign for analysis). ``exact_rope_reaction`` must match
    the plant the forces are meant for (paper form by default).
    """
    x_t, y_t, L, alpha, beta = trolley_coordinates(derivatives, crane.gravity)
    J_l = crane.inertia_hoist
    sa, ca, sb, cb = np.sin(alpha.v), np.cos(alpha.v), np.sin(beta.v), np.cos(beta.v)
    f_x, f_y, f_l = laws.forces(x_t.v, x_t.d, y_t.v, y_t.d, L.v, L.d, smooth=smooth, v_eps=v_eps)
    P = net_hoist_force(crane, L.v, L.dd, x_t.dd, y_t.dd, alpha.d, beta.d, sa, ca, sb, cb)
    reaction = rope_reaction(crane, P, L.dd, exact_rope_reaction)
    F_x = crane.mass_x * x_t.dd + f_x + reaction * sa * sb
    F_y = crane.mass_y * y_t.dd + f_y + reaction * ca
    F_l = P + f_l
    state = np.stack([x_t.v, x_t.d, y_t.v, y_t.d, L.v, L.d, alpha.v, alpha.d, beta.v, beta.d], axis=-1)
    return FlatMap(state=state, x_t_ddot=x_t.dd, y_t_ddot=y_t.dd, L_ddot=L.dd,
                   alpha_ddot=alpha.dd, beta_ddot=beta.dd, tension=J_l * L.dd - P,
                   friction=np.stack([f_x, f_y, f_l], axis=-1),
                   forces=np.stack([F_x, F_y, F_l], axis=-1))


def payload_jets(coordinates) -> tuple[Jet, Jet, Jet]:
    """Reverse map: payload (x_p, y_p, z_p) jets from jets of (x_t, y_t, L, alpha, beta)."""
    x_t, y_t, L, alpha, beta = coordinates
    sa, ca, sb, cb = alpha.sin(), alpha.cos(), beta.sin(), beta.cos()
    return x_t + L * sa * sb, y_t + L * ca, -(L * sa * cb)


def state_to_flat(state: np.ndarray, accelerations: np.ndarray | None = None) -> np.ndarray:
    """Reverse map: payload position, velocity and acceleration (..., 3, 3) [axis, order].

    ``state`` is (..., 10); ``accelerations`` (..., 5) = (x_t'', y_t'', L'', alpha'', beta'')
    (zeros if omitted, which leaves the acceleration column meaningless).
    """
    s = np.asarray(state)
    acc = np.zeros(s.shape[:-1] + (5,)) if accelerations is None else np.asarray(accelerations)
    coords = tuple(Jet(s[..., 2 * i], s[..., 2 * i + 1], acc[..., i]) for i in range(5))
    jets = payload_jets(coords)
    return np.stack([np.stack([j.v, j.d, j.dd], axis=-1) for j in jets], axis=-2)
