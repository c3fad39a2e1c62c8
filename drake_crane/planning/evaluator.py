"""Vectorized path-constraint evaluation for the trajectory NLP, with exact-enough Jacobians.

The optimizer's path constraints inside interval k (trolley and rope limits, actuator
forces, rope tension, obstacle clearance) depend only on that interval's local variables
``z_k = [y_k (12), w_k (3), c_k (1)]`` (normalized flat state at knot k, normalized snap,
time scale c = T / T0; see :mod:`drake_crane.planning.problem`). This module evaluates them
for many intervals at once with numpy:

1. the physical payload derivatives at sub-samples ``tau = sigma * h0`` follow exactly from
   the quartic piece (linear in y, w; powers of 1/c);
2. the flat map (:func:`drake_crane.flatness.flat_map`, same code as the plan's forces) gives
   trolley position, rope length and forces; its Jacobian w.r.t. the 15 payload derivatives
   of a sample is taken by central differences, all 15 directions stacked into one numpy
   pass;
3. the obstacle clearance of the rope segment (trolley -> payload) is the exact segment
   distance of the obstacle's shape module (``segment_closest``; a box's in closed form), its
   gradient by the envelope theorem (closest point held fixed);
4. the chain rule to the 16 local variables is an einsum.

Units: m, s, N. Derivative arrays have shape (..., 3, 5) = axis by order (FORMAT.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..flatness import crane_with_payload, flat_map
from ..formulas import shifted_dry, smooth_sign, smooth_viscous
from ..friction import FrictionLaws
from ..shapes import params, shape_of
from ..scenario import Scenario

FACTORIAL = np.array([1.0, 1.0, 2.0, 6.0, 24.0])
N_LOCAL = 16  # y (3 axes x 4 orders), w (3), c


def quartic_weights(tau: np.ndarray) -> np.ndarray:
    """M[s, i, j] = d(order-i derivative at tau_s)/d(order-j value at 0), j = 0..4 (j = 4 snap)."""
    tau = np.asarray(tau, dtype=float)
    M = np.zeros(tau.shape + (5, 5))
    for i in range(5):
        for j in range(i, 5):
            M[..., i, j] = tau ** (j - i) / FACTORIAL[j - i]
    return M


def sample_derivatives(Y: np.ndarray, W: np.ndarray, c: np.ndarray, M: np.ndarray):
    """Physical payload derivatives at sub-samples and their Jacobian w.r.t. the locals.

    ``Y`` (K, 3, 4) normalized knot derivatives, ``W`` (K, 3) normalized snap, ``c`` (K,);
    ``M`` (S, 5, 5) from :func:`quartic_weights` at the normalized sub-sample times.
    Returns D (K, S, 3, 5) and dD (K, S, 15, 16) with D flattened axis-major.
    """
    K = Y.shape[0]
    S = M.shape[0]
    full = np.concatenate([Y, W[:, :, None]], axis=2)  # (K, 3, 5) normalized orders 0..4
    Dn = np.einsum("sij,kaj->ksai", M, full)  # normalized derivatives at the samples
    inv = c[:, None] ** -np.arange(5.0)[None, :]  # (K, 5): 1 / c^i
    D = Dn * inv[:, None, None, :]
    dD = np.zeros((K, S, 3, 5, N_LOCAL))
    for a in range(3):
        # y_k columns of axis a: indices 4a..4a+3; snap column 12 + a.
        dD[:, :, a, :, 4 * a:4 * a + 4] = M[None, :, :, :4] * inv[:, None, :, None]
        dD[:, :, a, :, 12 + a] = M[None, :, :, 4] * inv[:, None, :]
    dD[..., 15] = -np.arange(5.0) * D / c[:, None, None, None]
    return D, dD.reshape(K, S, 15, N_LOCAL)


@dataclass
class PathSpec:
    """What the path constraints contain and where they are sampled (fractions of h)."""

    force_sigmas: tuple[float, ...] = (0.0, 0.5, 1.0)  # force rows; 0 and 1 = both knot sides
    limit_sigmas: tuple[float, ...] = (0.0,)  # x_t, y_t, L, z_p'' + g rows
    obstacle_sigmas: tuple[float, ...] = (0.0, 0.5)  # clearance rows
    obstacle_mode: str = "segment"  # "segment" (whole rope), "points" (paper's N_r), "payload"
    q_min_fraction: float = 0.25  # z_p'' + g >= q_min_fraction * g
    sign_shift: float = 5.0  # conservative dry-friction sign shift, in units of v_eps
    force_backoff: float = 0.002  # tighten force limits by this much [N] (between-sample margin)
    clearance_extra: float = 0.0  # require safety_margin + this [m]
    # Robust force rows: the dry friction of the plan's model may differ from the real one by
    # up to this fraction, pointwise (|C~(q) - C(q)| <= P C(q), per axis and direction); each
    # force-limit row holds for the worst C~ of that band (see ``dry_factors``).
    friction_uncertainty: float = 0.0
    # Payload-mass range (lo, hi) [kg] the force rows hold for (None: the crane's mass_payload).
    # Along a fixed flat path every force is affine in m_p (the trolley and rope motion do not
    # depend on it), so rows at both ends hold for every mass in between.
    payload_mass: tuple[float, float] | None = None

    def masses(self, nominal: float) -> tuple[float, ...]:
        """The payload masses [kg] the force rows are evaluated at: both ends of the range, or
        ``nominal`` alone."""
        if self.payload_mass is None:
            return (float(nominal),)
        lo, hi = (float(m) for m in self.payload_mass)
        return (lo,) if lo == hi else (lo, hi)

    def dry_factors(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((k_pos, k_neg) of the upper-limit rows, (k_pos, k_neg) of the lower-limit rows).

        The worst case of the band for an upper limit is the largest force: C~+ = (1 + P) C+
        when slipping toward +, and the smallest opposing magnitude C~- = max(0, 1 - P) C-
        when slipping toward -; the lower limit takes the mirror image. P = 0 gives (1, 1).
        """
        P = float(self.friction_uncertainty)
        big, small = 1.0 + P, max(0.0, 1.0 - P)
        return (big, small), (small, big)


@dataclass
class PathEvaluator:
    """Path constraints of one scenario and friction model, vectorized over intervals."""

    scenario: Scenario
    laws: FrictionLaws
    v_eps: float
    spec: PathSpec = field(default_factory=PathSpec)

    def __post_init__(self) -> None:
        s = self.scenario
        sp = self.spec
        self.sigmas = np.array(sorted(set(sp.force_sigmas) | set(sp.limit_sigmas) | set(sp.obstacle_sigmas)))

        def where(values):
            return [int(np.argmin(abs(self.sigmas - x))) for x in values]

        self.shapes = [(shape_of(b), params(b)) for b in s.obstacles]
        if sp.obstacle_mode not in ("segment", "points", "payload"):
            raise ValueError(f"unknown obstacle_mode {sp.obstacle_mode!r}")
        n_pts = s.planner.rope_points if sp.obstacle_mode == "points" else 1
        self.n_obstacle_rows = len(self.shapes) * n_pts
        lim = s.limits
        flo, fhi = lim.force_bounds()
        back = sp.force_backoff
        g = s.crane.gravity
        clearance = s.planner.safety_margin + sp.clearance_extra
        # Per-sample outputs: 0-2 F_up, 3-5 F_lo, 6 x_t, 7 y_t, 8 L, 9 q_z, 10.. clearances.
        # Rows: (sample index, output index, lower, upper, payload-mass index); the force rows
        # once per mass of ``spec.masses``, every other row (mass independent) once.
        self.masses = np.array(sp.masses(s.crane.mass_payload), float)
        rows = []
        for mi in range(len(self.masses)):
            for si in where(sp.force_sigmas):
                for a in range(3):
                    rows.append((si, a, -np.inf, fhi[a] - back, mi))
                for a in range(3):
                    rows.append((si, 3 + a, flo[a] + back, np.inf, mi))
        for si in where(sp.limit_sigmas):
            rows.append((si, 6, lim.trolley_x[0], lim.trolley_x[1], 0))
            rows.append((si, 7, lim.trolley_y[0], lim.trolley_y[1], 0))
            rows.append((si, 8, lim.rope_length[0], lim.rope_length[1], 0))
            rows.append((si, 9, sp.q_min_fraction * g, np.inf, 0))
        for si in where(sp.obstacle_sigmas):
            for j in range(self.n_obstacle_rows):
                rows.append((si, 10 + j, clearance, np.inf, 0))
        self.row_sample = np.array([r[0] for r in rows], dtype=int)
        self.row_output = np.array([r[1] for r in rows], dtype=int)
        self.lower = np.array([r[2] for r in rows])
        self.upper = np.array([r[3] for r in rows])
        self.row_mass = np.array([r[4] for r in rows], dtype=int)
        self.n_rows = len(rows)
        # The clearance rows and the obstacle (index in scenario.obstacles) of each.
        self.clearance_rows = np.flatnonzero(self.row_output >= 10)
        self.clearance_obstacle = (self.row_output[self.clearance_rows] - 10) // n_pts

    # -- flat map pieces on float arrays ------------------------------------------------
    def _flat_outputs(self, D: np.ndarray, mass: float | None = None) -> np.ndarray:
        """(..., 10) = [F_up (3), F_lo (3), x_t, y_t, L, q_z] from derivatives (..., 3, 5), for
        payload mass ``mass`` [kg] (default: the crane's)."""
        crane = self.scenario.crane if mass is None else crane_with_payload(self.scenario.crane, mass)
        fm = flat_map(crane, self.laws, D, smooth=True, v_eps=self.v_eps)
        base = fm.forces - fm.friction  # forces without friction
        st = fm.state
        pos = (st[..., 0], st[..., 2], st[..., 4])
        vel = (st[..., 1], st[..., 3], st[..., 5])
        shift = self.spec.sign_shift * self.v_eps
        out = []
        for sgn, (k_pos, k_neg) in zip((1.0, -1.0), self.spec.dry_factors()):
            for law, p, v in zip(self.laws.axes, pos, vel):
                visc = smooth_viscous(smooth_sign(v, 1.0 / self.v_eps), v, law.viscous_pos, law.viscous_neg)
                su = smooth_sign(v + sgn * shift, 1.0 / self.v_eps)
                c_pos, c_neg = law.dry_bounds(p)
                out.append(visc + shifted_dry(su, c_pos, c_neg, k_pos, k_neg))
        f = np.stack(out, axis=-1)  # (..., 6)
        forces = np.concatenate([base, base], axis=-1) + f
        qz = D[..., 2, 2] + crane.gravity
        return np.concatenate([forces, st[..., 0:1], st[..., 2:3], st[..., 4:5], qz[..., None]], axis=-1)

    def _obstacles(self, D: np.ndarray, trolley_xy: np.ndarray, dtrolley: np.ndarray | None):
        """Clearance rows (..., n_obstacle_rows) and their gradient w.r.t. D (..., rows, 15)."""
        p = D[..., :, 0]  # (..., 3)
        shape = p.shape[:-1]
        trolley = np.concatenate([trolley_xy, np.zeros(shape + (1,))], axis=-1)
        values = []
        grads = []
        mode = self.spec.obstacle_mode
        n_pts = self.scenario.planner.rope_points
        dp = np.zeros(shape + (3, 15))
        for a in range(3):
            dp[..., a, 5 * a] = 1.0
        dt3 = None
        if dtrolley is not None:
            dt3 = np.concatenate([dtrolley, np.zeros(shape + (1, 15))], axis=-2)  # (..., 3, 15)
        for kind, prm in self.shapes:
            if mode == "segment":
                d, s = kind.segment_closest(trolley, p, prm)
                pc = trolley + s[..., None] * (p - trolley)
                ws = [(1.0 - s, s)]
                ds = [(d, pc, kind.closest_point(pc, prm))]
            elif mode == "payload":
                q = kind.closest_point(p, prm)
                d = np.linalg.norm(p - q, axis=-1)
                ws = [(np.zeros(shape), np.ones(shape))]
                ds = [(d, p, q)]
            else:
                ws, ds = [], []
                for j in range(n_pts):
                    lam = j / (n_pts - 1)
                    pt = (1 - lam) * trolley + lam * p
                    q = kind.closest_point(pt, prm)
                    ws.append((np.full(shape, 1 - lam), np.full(shape, lam)))
                    ds.append((np.linalg.norm(pt - q, axis=-1), pt, q))
            for (wt, wp), (d, pc, q) in zip(ws, ds):
                values.append(d)
                if dt3 is not None:
                    with np.errstate(divide="ignore", invalid="ignore"):
                        n = np.where(d[..., None] > 0, (pc - q) / d[..., None], 0.0)
                    grad = np.einsum("...a,...ab->...b", n * wt[..., None], dt3) + \
                        np.einsum("...a,...ab->...b", n * wp[..., None], dp)
                    grads.append(grad)
        if not values:
            return np.zeros(shape + (0,)), np.zeros(shape + (0, 15))
        v = np.stack(values, axis=-1)
        g = np.stack(grads, axis=-2) if grads else None
        return v, g

    # -- public --------------------------------------------------------------------------
    def evaluate(self, Y: np.ndarray, W: np.ndarray, c: np.ndarray, h0: float,
                 jacobian: bool = True):
        """Rows (K, n_rows) and, if asked, Jacobians (K, n_rows, 16) w.r.t. the locals.

        ``Y`` (K, 3, 4), ``W`` (K, 3), ``c`` (K,) in physical units per normalized time;
        ``h0`` normalized interval length [s].
        """
        M = quartic_weights(self.sigmas * h0)
        D, dD = sample_derivatives(Y, W, c, M)  # (K, S, 3, 5), (K, S, 15, 16)
        K, S = D.shape[:2]
        if jacobian:
            flat = D.reshape(K, S, 15)
            step = 2e-6 * np.maximum(np.abs(flat), np.array([0.1, 0.1, 1.0, 10.0, 100.0] * 3))
            pert = np.broadcast_to(flat, (31, K, S, 15)).copy()
            idx = np.arange(15)
            pert[1 + idx, :, :, idx] += step.transpose(2, 0, 1)
            pert[16 + idx, :, :, idx] -= step.transpose(2, 0, 1)
            bases, dflats = [], []
            for m in self.masses:
                out = self._flat_outputs(pert.reshape(31, K, S, 3, 5), m)  # (31, K, S, 10)
                bases.append(out[0])
                dflat = (out[1:16] - out[16:31]) / (2.0 * step.transpose(2, 0, 1)[..., None])  # (15, K, S, 10)
                dflats.append(np.moveaxis(dflat, 0, -1))  # (K, S, 10, 15)
            obst, dobst = self._obstacles(D, bases[0][..., 6:8], dflats[0][..., 6:8, :])
        else:
            bases = [self._flat_outputs(D, m) for m in self.masses]
            obst, _ = self._obstacles(D, bases[0][..., 6:8], None)
        # (K, n_masses, S, n_out); the positions and clearances do not depend on the mass.
        per_sample = np.stack([np.concatenate([b, obst], axis=-1) for b in bases], axis=1)
        rows = per_sample[:, self.row_mass, self.row_sample, self.row_output]
        if not jacobian:
            return rows, None
        Js = np.stack([np.matmul(np.concatenate([df, dobst], axis=-2), dD) for df in dflats], axis=1)
        return rows, Js[:, self.row_mass, self.row_sample, self.row_output]
