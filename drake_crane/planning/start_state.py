"""The start of a plan from a measured crane state: the boundary rows at the first knot.

A crane state ``[x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta, beta']`` fixes the payload's
position p and velocity p' (:func:`~drake_crane.flatness.state_to_flat`), and the rope's unit
direction n (from the payload to the trolley, ``[-sa sb, -ca, sa cb]``) and its rate n'. The
rope pulls the payload along n, so p'' = g_vec + s n with s = tension / m_p free, and
differentiating, p''' = s' n + s n' with s' free. The flat start conditions are therefore

* p(0) = p, p'(0) = p' (6 rows),
* e_j . (p'' - g_vec) = 0 (j = 1, 2; e_1, e_2 orthonormal to n),
* e_j . (p''' - s n') = 0 with s = n . (p'' - g_vec),

and s, s' (the tension and its rate at t = 0) are the planner's to choose within the force
limits (the path rows at the first knot hold them). In the NLP's normalized time (y^(i) =
c^i r^(i), :mod:`.problem`) with k_j = e_j . n' these rows read

    y_1 - c p'                                   = 0   (3, linear)
    e_j . y_2 + g c^2 e_j . e_z                  = 0   (2)
    e_j . y_3 - k_j (c n . y_2 + g n_z c^3)      = 0   (2)

at knot 0; the positions are bounds. :class:`StartRows` gives the 7 non-position rows, their
Jacobian and their multiplier-weighted Hessian w.r.t. interval 0's 16 scaled locals, exactly.

Pinned tension (:meth:`StartState.pinned`, a replan's force continuity): the tension per
payload mass s0 and its rate s0' at t = 0 can be fixed too, and with them p''(0) and p'''(0);
the snap of interval 0, r0^(4), which with them decides the trolley accelerations and so the
forces at t = 0, can be fixed as well. With n . n' = 0 the extra rows read

    n . y_2 + g n_z c^2 - s0 c^2                 = 0   (1)
    n . y_3 - s0' c^3                            = 0   (1)
    (w_0 - c^4 r0^(4)) / (scale of w)            = 0   (3, with the snap)

Units: m, s, rad.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..dynamics import STATE_SIZE
from ..errors import UserInputError
from ..flatness import state_to_flat
from .evaluator import N_LOCAL

N_START_ROWS = 7
# The smallest vertical component n_z = sin(alpha) cos(beta) of a rope direction the planner
# accepts: the payload must hang below the trolley (the flat map divides by n_z).
MIN_ROPE_VERTICAL = 0.05


def rope_direction(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, n') of a crane state (10,): the rope's unit direction from the payload to the trolley
    and its time derivative [1/s]."""
    _, _, _, _, _, _, al, ald, be, bed = np.asarray(state, float)
    sa, ca, sb, cb = np.sin(al), np.cos(al), np.sin(be), np.cos(be)
    n = np.array([-sa * sb, -ca, sa * cb])
    n_dot = np.array([-(ca * sb * ald + sa * cb * bed), sa * ald, ca * cb * ald - sa * sb * bed])
    return n, n_dot


@dataclass(frozen=True)
class StartState:
    """What a crane state fixes at the start of a plan: payload position and velocity, rope
    direction and its rate, and the plane orthogonal to the rope."""

    state: np.ndarray  # (10,) the crane state
    position: np.ndarray  # (3,) payload [m]
    velocity: np.ndarray  # (3,) payload [m/s]
    n: np.ndarray  # (3,) rope direction, payload -> trolley
    n_dot: np.ndarray  # (3,) [1/s]
    e: np.ndarray  # (2, 3) orthonormal to n
    gravity: float  # [m/s^2]
    # Pinned (module docstring, :meth:`pinned`): (s0 [m/s^2], s0' [m/s^3]) and the snap (3,) [m/s^4].
    tension: tuple[float, float] | None = None
    snap: np.ndarray | None = None

    @classmethod
    def from_state(cls, state: np.ndarray, gravity: float) -> "StartState":
        """From a crane state (10,); ``ValueError`` if it is not 10 finite values or the rope
        does not hang below the trolley (n_z < :data:`MIN_ROPE_VERTICAL`)."""
        s = np.asarray(state, float).reshape(-1)
        if s.shape != (STATE_SIZE,) or not np.all(np.isfinite(s)):
            raise ValueError(f"a crane state is {STATE_SIZE} finite values, got {state!r}")
        n, n_dot = rope_direction(s)
        if n[2] < MIN_ROPE_VERTICAL:
            raise ValueError(f"the rope does not hang below the trolley (vertical component of its direction "
                             f"sin(alpha) cos(beta) = {n[2]:.3g} < {MIN_ROPE_VERTICAL:g})")
        pv = state_to_flat(s)
        e1 = np.cross([0.0, 1.0, 0.0], n)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        return cls(state=s, position=pv[:, 0].copy(), velocity=pv[:, 1].copy(), n=n, n_dot=n_dot,
                   e=np.stack([e1, e2]), gravity=float(gravity))

    @property
    def at_rest(self) -> bool:
        """Whether every rate is zero and the rope hangs vertically (the state of a crane at rest)."""
        return bool(np.all(self.state[1::2] == 0.0) and self.state[6] == 0.5 * np.pi and self.state[8] == 0.0)

    def pinned(self, derivatives: np.ndarray, snap: bool = False) -> "StartState":
        """This start with the tension per payload mass and its rate pinned to those of the payload
        ``derivatives`` (3, 5) [orders 0..4] (:func:`tension_of`; e.g. the plan in effect at
        that instant), and with ``snap`` its snap too. A start at rest fixes all its flat
        values anyway (:mod:`.problem`) and leaves the pins unused."""
        d = np.asarray(derivatives, float)
        return dataclasses.replace(self, tension=tension_of(d, self.gravity), snap=d[:, 4].copy() if snap else None)

    def flat(self, tension: float | None = None, tension_rate: float = 0.0) -> np.ndarray:
        """A flat start (3, 4) [axis, order 0..3] that meets the rows, with s = ``tension`` /
        m_p [m/s^2] (default: g / n_z, which keeps z_p'' = 0) and its rate ``tension_rate``
        [m/s^3]."""
        s = self.gravity / self.n[2] if tension is None else float(tension)
        g_vec = np.array([0.0, 0.0, -self.gravity])
        return np.stack([self.position, self.velocity, g_vec + s * self.n,
                         tension_rate * self.n + s * self.n_dot], axis=1)


def tension_of(derivatives: np.ndarray, gravity: float) -> tuple[float, float]:
    """(s, s'): the rope's pull per payload mass |p'' - g_vec| [m/s^2] and its rate [m/s^3] of
    payload ``derivatives`` (3, >= 4) [orders 0..3]."""
    d = np.asarray(derivatives, float)
    pull = d[:, 2] + np.array([0.0, 0.0, gravity])
    s = float(np.linalg.norm(pull))
    return s, float(pull @ d[:, 3]) / s


class StartRows:
    """The start rows of :mod:`.start_state`'s docstring as functions of interval 0's 16
    scaled locals ``V`` (the NLP's ``[y_0 (12, axis-major orders 0..3), w_0 (3), c_0]`` divided
    by ``col_scale``): values, Jacobian (count, 16) and the Hessian of ``mult . rows`` (16, 16).
    ``count`` rows: the 7 of the state, then the pinned tension's 2 and the pinned snap's 3
    (:meth:`StartState.pinned`)."""

    def __init__(self, start: StartState, col_scale: np.ndarray):
        self.start = start
        self.col_scale = np.asarray(col_scale, float)
        self.k = start.e @ start.n_dot  # (2,) k_j = e_j . n'
        self.g = start.gravity
        self.count = N_START_ROWS + (0 if start.tension is None else 2) + (0 if start.snap is None else 3)

    def _unscaled(self, V: np.ndarray):
        u = np.asarray(V, float) * self.col_scale
        Y = u[:12].reshape(3, 4)  # axis by order
        return Y[:, 1], Y[:, 2], Y[:, 3], u[12:15], float(u[15])

    def _pins(self) -> tuple[int | None, int | None]:
        """The first row of the pinned tension's and of the pinned snap's rows (None: not pinned)."""
        tension = None if self.start.tension is None else N_START_ROWS
        snap = None if self.start.snap is None else N_START_ROWS + (0 if tension is None else 2)
        return tension, snap

    def values(self, V: np.ndarray) -> np.ndarray:
        """The ``count`` rows at ``V`` (zero when the start meets the state and the pins)."""
        st, g, k = self.start, self.g, self.k
        y1, y2, y3, w, c = self._unscaled(V)
        rows = [y1 - c * st.velocity, st.e @ y2 + g * c * c * st.e[:, 2],
                st.e @ y3 - k * (c * (st.n @ y2) + g * st.n[2] * c ** 3)]
        if st.tension is not None:
            s0, s1 = st.tension
            rows.append([st.n @ y2 + (g * st.n[2] - s0) * c * c, st.n @ y3 - s1 * c ** 3])
        if st.snap is not None:
            rows.append((w - c ** 4 * st.snap) / self.col_scale[12])
        return np.concatenate(rows)

    def jacobian(self, V: np.ndarray) -> np.ndarray:
        """(count, 16) d rows / d V."""
        st, g, k = self.start, self.g, self.k
        _, y2, _, _, c = self._unscaled(V)
        J = np.zeros((self.count, N_LOCAL))
        for a in range(3):
            J[a, 4 * a + 1] = 1.0
            J[3:5, 4 * a + 2] = st.e[:, a]
            J[5:7, 4 * a + 3] = st.e[:, a]
            J[5:7, 4 * a + 2] = -k * c * st.n[a]
        J[0:3, 15] = -st.velocity
        J[3:5, 15] = 2.0 * g * c * st.e[:, 2]
        J[5:7, 15] = -k * (st.n @ y2 + 3.0 * g * st.n[2] * c * c)
        tension, snap = self._pins()
        if tension is not None:
            s0, s1 = st.tension
            J[tension, 2:12:4] = st.n
            J[tension + 1, 3:12:4] = st.n
            J[tension, 15] = 2.0 * (g * st.n[2] - s0) * c
            J[tension + 1, 15] = -3.0 * s1 * c * c
        if snap is not None:
            sw = self.col_scale[12]
            J[snap:snap + 3, 12:15] = np.eye(3) / sw
            J[snap:snap + 3, 15] = -4.0 * c ** 3 * st.snap / sw
        return J * self.col_scale

    def hessian(self, V: np.ndarray, mult: np.ndarray) -> np.ndarray:
        """(16, 16) sum_r mult_r d2 row_r / dV2 (the velocity rows are linear)."""
        st, g, k = self.start, self.g, self.k
        _, _, _, _, c = self._unscaled(V)
        mult = np.asarray(mult, float)
        H = np.zeros((N_LOCAL, N_LOCAL))
        weight = mult[5:7] @ k  # sum_j mult_j k_j of the jerk rows
        for a in range(3):
            H[4 * a + 2, 15] = H[15, 4 * a + 2] = -weight * st.n[a]
        H[15, 15] = 2.0 * g * (mult[3:5] @ st.e[:, 2]) - 6.0 * weight * g * st.n[2] * c
        tension, snap = self._pins()
        if tension is not None:
            s0, s1 = st.tension
            H[15, 15] += 2.0 * (g * st.n[2] - s0) * mult[tension] - 6.0 * s1 * c * mult[tension + 1]
        if snap is not None:
            H[15, 15] -= 12.0 * c * c * (mult[snap:snap + 3] @ st.snap) / self.col_scale[12]
        return H * np.outer(self.col_scale, self.col_scale)


def parse_state(values: dict, source: str) -> np.ndarray:
    """A crane state (10,) from a mapping of the export's column names (``x_t``, ``x_t_dot``,
    ..., ``beta_dot``); :class:`~drake_crane.errors.UserInputError` naming ``source`` and the
    field for a missing, extra or non-finite value."""
    if not isinstance(values, dict):
        raise UserInputError(f"must be a JSON object with the fields {', '.join(STATE_FIELDS)}", source=source)
    for name in values:
        if name not in STATE_FIELDS:
            raise UserInputError(f"unknown field (a crane state has {', '.join(STATE_FIELDS)})", field=str(name),
                                 source=source)
    out = np.empty(STATE_SIZE)
    for i, name in enumerate(STATE_FIELDS):
        if name not in values:
            raise UserInputError("missing", field=name, source=source)
        v = values[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise UserInputError(f"must be a finite number, got {v!r}", field=name, source=source)
        out[i] = float(v)
    return out


# The state's field names in state order, as the reference table (``export``) names them.
STATE_FIELDS = ("x_t", "x_t_dot", "y_t", "y_t_dot", "L", "L_dot", "alpha", "alpha_dot", "beta", "beta_dot")
