"""Initial guess (paper Sec. III-D): an RRT* payload path, smoothed into a rest-to-rest trajectory.

1. **Path** (:mod:`.guess_path`): OMPL's ``RRTstar`` in the payload's workspace, each state
   valid when the payload and the hanging rope above it clear every obstacle by the safety
   margin plus ``extra``; seeded and stopped after a fixed number of iterations, then
   shortcut greedily (deterministic).
2. **Smoothing**: the polyline, resampled every ``spacing`` metres, is the control polygon
   of a clamped quintic B-spline p(u) (C^4, so the snap is continuous), traversed with the
   degree-9 smoothstep u = beta(t / T) whose derivatives 1..4 vanish at both ends: the
   result is rest to rest with zero snap at start and end and keeps moving through every
   waypoint (no stops: ``tanh(v / v_eps)`` is hardest at v = 0).
3. **Duration**: the smallest T on a geometric grid for which the flat map of the guess
   keeps trolley, rope length and forces inside their limits (forces with a safety factor)
   and the moving rope and payload clear every obstacle by the margin.

Units: m, s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline

from ..flatness import crane_with_payload, flat_map
from ..friction import DEFAULT_V_EPS, FrictionLaws
from ..scenario import Scenario
from ..shapes import point_distance, segment_distance
from ..shapes.broad import lower_bounds, rope_boxes
from .guess_path import GuessFailed, hanging_clearance, planner_name, rrt_star_path, shortcut
from .guess_timing import PLATEAU_RAMP, SMOOTHSTEP9, hoist_dry, plateau_derivs, vertical_stretch


@dataclass
class Guess:
    """A smooth rest-to-rest payload trajectory and where it came from."""

    T: float  # duration [s]
    waypoints: np.ndarray  # (M, 3) shortcut RRT* path [m]
    rrt_path: np.ndarray  # (M0, 3) raw RRT* path [m]
    spline: BSpline  # p(u), u in [0, 1]
    ramp: float | None = None  # None: u = smoothstep9(t / T); else the plateau profile's ramp fraction

    def derivatives(self, t: np.ndarray) -> np.ndarray:
        """Payload derivatives (..., 3, 5) at times ``t`` [s] (orders 0..4)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        s = t / self.T
        b = _beta_derivs(s) if self.ramp is None else plateau_derivs(s, self.ramp)
        return _compose(self.spline, b, self.T)



# ---------------------------------------------------------------------------- smoothing
def _smoothstep9() -> np.ndarray:
    """Coefficients (ascending) of beta(s) = 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9.

    beta(0) = 0, beta(1) = 1 and derivatives 1..4 vanish at both ends.
    """
    return SMOOTHSTEP9.copy()


_BETA = _smoothstep9()


def _beta_derivs(s: np.ndarray) -> np.ndarray:
    """beta and its derivatives 1..4 w.r.t. s, shape (5,) + s.shape."""
    out = []
    c = _BETA.copy()
    for _ in range(5):
        out.append(np.polynomial.polynomial.polyval(s, c))
        c = np.polynomial.polynomial.polyder(c)
    return np.array(out)


def _compose(spline: BSpline, b: np.ndarray, T: float) -> np.ndarray:
    """Derivatives (..., 3, 5) in time of p(u(t / T)), by Faa di Bruno to order 4; ``b`` (5, ...)
    holds the profile u and its derivatives 1..4 w.r.t. t / T."""
    u = b[0]
    u1, u2, u3, u4 = (b[k] / T ** k for k in range(1, 5))
    P = [spline(u, nu=k) for k in range(5)]  # (..., 3) each
    d = np.empty(u.shape + (3, 5))
    d[..., 0] = P[0]
    d[..., 1] = P[1] * u1[..., None]
    d[..., 2] = P[2] * (u1 ** 2)[..., None] + P[1] * u2[..., None]
    d[..., 3] = P[3] * (u1 ** 3)[..., None] + 3 * P[2] * (u1 * u2)[..., None] + P[1] * u3[..., None]
    d[..., 4] = (P[4] * (u1 ** 4)[..., None] + 6 * P[3] * (u1 ** 2 * u2)[..., None]
                 + P[2] * (3 * u2 ** 2 + 4 * u1 * u3)[..., None] + P[1] * u4[..., None])
    return d


def smooth_path(waypoints: np.ndarray, spacing: float = 0.01, degree: int = 5,
                stretch: tuple[float, float] = (1.0, 1.0)) -> BSpline:
    """Clamped B-spline p(u), u in [0, 1], whose control polygon is the resampled polyline.

    The parameter runs about uniformly over the control points, so ``stretch`` (up, down)
    slows the rising (falling) parts down: their vertical extent counts that many times in a
    segment's number of points."""
    pts = [waypoints[0]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        e = b - a
        k = stretch[0] if e[2] > 0 else stretch[1]
        n = max(1, int(np.ceil(np.hypot(np.hypot(e[0], e[1]), k * e[2]) / spacing)))
        for k in range(1, n + 1):
            pts.append(a + (b - a) * k / n)
    ctrl = np.array(pts)
    # At least degree + 1 control points; repeat the ends (keeps rest-to-rest clamping).
    while len(ctrl) < degree + 1:
        ctrl = np.concatenate([ctrl[:1], ctrl, ctrl[-1:]])
    n = len(ctrl)
    inner = np.linspace(0.0, 1.0, n - degree + 1)
    knots = np.concatenate([np.zeros(degree), inner, np.ones(degree)])
    return BSpline(knots, ctrl, degree)


# ---------------------------------------------------------------------------- duration
def guess_violations(scenario: Scenario, laws: FrictionLaws, guess: Guess, *, v_eps: float,
                     force_factor: float = 0.9, samples_per_second: int = 400,
                     payload_only: bool = False, clearance: bool = True,
                     masses: tuple[float, ...] | None = None, clearance_slack: float = 0.004) -> dict:
    """Worst limit violations of a guess (<= 0 means satisfied), for choosing its duration.

    ``clearance=False`` leaves out the (costly) obstacle clearance; the moving rope must clear
    every obstacle by the margin plus ``clearance_slack`` [m] (negative: a guess that may enter
    the margin by that much, which the NLP then repairs); ``masses`` [kg] are the payload
    masses the forces must hold for (default: the crane's)."""
    n = max(50, int(guess.T * samples_per_second))
    t = np.linspace(0.0, guess.T, n)
    d = guess.derivatives(t)
    lim = scenario.limits
    lo, hi = lim.force_bounds()
    force = -np.inf
    dry = hoist_dry(scenario, laws)
    for m in masses or (scenario.crane.mass_payload,):
        fm = flat_map(crane_with_payload(scenario.crane, m), laws, d, smooth=True, v_eps=v_eps)
        # Force limits are shrunk about the holding point so the guess leaves room for the
        # optimizer; for a payload-mass range the hoist's about the break-away forces hold -+ C_l
        # (at a range end the dry friction may take most of the room: 1 of 1.12 N at 0.65 kg).
        hold = np.array([0.0, 0.0, -m * scenario.crane.gravity])
        low_ref, high_ref = hold.copy(), hold.copy()
        if masses is not None:
            low_ref[2], high_ref[2] = max(lo[2], hold[2] - dry), min(hi[2], hold[2] + dry)
        lo_s = low_ref + force_factor * (lo - low_ref)
        hi_s = high_ref + force_factor * (hi - high_ref)
        F = fm.forces
        force = max(force, float(np.max(np.maximum(F - hi_s, lo_s - F))))
    st = fm.state
    out = {
        "force": force,
        "trolley_x": float(np.max(np.maximum(st[:, 0] - lim.trolley_x[1], lim.trolley_x[0] - st[:, 0]))),
        "trolley_y": float(np.max(np.maximum(st[:, 2] - lim.trolley_y[1], lim.trolley_y[0] - st[:, 2]))),
        "rope_length": float(np.max(np.maximum(st[:, 4] - lim.rope_length[1], lim.rope_length[0] - st[:, 4]))),
        "tension": float(np.max(0.5 * scenario.crane.gravity - (d[:, 2, 2] + scenario.crane.gravity))),
    }
    if not clearance:
        return out
    clearance = np.inf
    payload = d[..., 0]
    trolley = np.stack([st[:, 0], st[:, 2], np.zeros(n)], axis=-1)
    # Nearest bounds first: an obstacle whose bounds are farther from the rope's chunk boxes
    # than the clearance so far cannot lower it.
    bound = lower_bounds(scenario.obstacles, *rope_boxes(payload if payload_only else trolley, payload))
    for k in np.argsort(bound, kind="stable"):
        if bound[k] >= clearance:
            break
        obstacle = scenario.obstacles[k]
        if payload_only:
            dist = point_distance(obstacle, payload)
        else:
            dist, _ = segment_distance(obstacle, trolley, payload)
        clearance = min(clearance, float(np.min(dist)))
    out["clearance"] = scenario.planner.safety_margin + clearance_slack - clearance
    return out


SPACINGS = (0.10, 0.07, 0.05, 0.035, 0.025, 0.015, 0.01)  # control-polygon spacings tried [m]


def make_initial_guess(scenario: Scenario, laws: FrictionLaws, seed: int = 0, *,
                       v_eps: float = DEFAULT_V_EPS, extra: float = 0.02,
                       rrt_iterations: int = 4000, progress=None,
                       payload_only: bool = False, masses: tuple[float, ...] | None = None,
                       algorithm: str = "RRTstar", clearance_slack: float = 0.004,
                       spacings: tuple[float, ...] = SPACINGS) -> Guess:
    """RRT* path -> shortcut -> quintic B-spline -> smallest admissible duration.

    ``payload_only`` ignores the rope in every clearance check (the formulation the paper
    improves on; used to show that the rope matters); ``masses`` [kg]: the payload masses the
    guess's forces must hold for (default: the crane's). ``algorithm``, ``extra`` [m],
    ``rrt_iterations``, ``clearance_slack`` [m] (see :func:`guess_violations`) and
    ``spacings`` [m] are what the guess stage's retries change (:mod:`.guess_stage`).
    """
    clearance = scenario.planner.safety_margin + extra
    raw = rrt_star_path(scenario, seed, extra=extra, iterations=rrt_iterations, payload_only=payload_only,
                        algorithm=algorithm)
    waypoints = shortcut(scenario, raw, clearance, payload_only=payload_only)
    # The coarsest control polygon whose (hanging) curve keeps half of the extra clearance:
    # coarser polygons round the corners more, so the guess needs less acceleration; finer
    # ones keep the corners a tight passage needs.
    spline = None
    # A payload-mass range slows the hoist down (hoisting the heavy end, lowering the light
    # one): the vertical moves get proportionally more control points, so the uniform time
    # scaling below spends its time there instead of slowing the whole path down.
    stretch = (1.0, 1.0) if masses is None else vertical_stretch(scenario, laws, masses)
    for spacing in spacings:
        spline = smooth_path(waypoints, spacing=spacing, stretch=stretch)
        curve = spline(np.linspace(0.0, 1.0, 2000))
        if np.min(hanging_clearance(scenario, curve, payload_only)) >= \
                scenario.planner.safety_margin + 0.5 * extra:
            break
    length = float(np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)))
    T0 = max(0.5, length / 1.0)
    T_max = max(60.0, 10.0 * T0)
    guess, v = _shortest_duration(scenario, laws, Guess(T0, waypoints, raw, spline), T_max, v_eps=v_eps,
                                  payload_only=payload_only, masses=masses, clearance_slack=clearance_slack)
    if masses is not None:
        # The slow moves of a range make a long plan: a profile at constant speed between short
        # ramps is up to half as long as smoothstep9's for the same peak speed (but needs more
        # acceleration in its ramps); the shorter of the two starts the first (cold) stage
        # nearer the optimum, on a smaller mesh.
        limit = T_max if guess is None else guess.T
        plateau, _ = _shortest_duration(scenario, laws, Guess(T0, waypoints, raw, spline, PLATEAU_RAMP), limit,
                                        v_eps=v_eps, payload_only=payload_only, masses=masses,
                                        clearance_slack=clearance_slack)
        if plateau is not None and (guess is None or plateau.T < guess.T):
            guess = plateau
    if guess is None:
        worst = {k: round(x, 4) for k, x in v.items() if x > 0}
        raise GuessFailed(f"no duration up to {T_max:.0f} s makes the smoothed {planner_name(algorithm)} path "
                          f"respect the limits (violations at the longest: {worst})")
    if progress:
        profile = "" if guess.ramp is None else f", constant-speed profile (ramps {guess.ramp:.0%})"
        progress(f"guess: {planner_name(algorithm)} {len(raw)} states -> {len(waypoints)} waypoints, "
                 f"path {length:.3f} m, T = {guess.T:.3f} s{profile}")
    return guess


def _shortest_duration(scenario: Scenario, laws: FrictionLaws, guess: Guess, T_max: float, *,
                       v_eps: float, payload_only: bool, masses,
                       clearance_slack: float = 0.004) -> tuple[Guess | None, dict]:
    """The shortest duration on the grid T0, 1.08 T0, ... up to ``T_max`` for which ``guess``'s
    path (T0 = ``guess.T``) respects the limits: (that guess, {}) or (None, the violations at
    the longest)."""
    T = guess.T
    growth = 1.08
    v: dict = {}
    while T <= T_max:
        trial = dataclasses.replace(guess, T=T)
        # The clearance (most of the cost) only where everything else holds: same verdict.
        v = guess_violations(scenario, laws, trial, v_eps=v_eps, payload_only=payload_only,
                             clearance=False, masses=masses, clearance_slack=clearance_slack)
        if max(v.values()) <= 0.0 or T * growth > T_max:  # a pass, or the last grid point
            v = guess_violations(scenario, laws, trial, v_eps=v_eps, payload_only=payload_only,
                                 masses=masses, clearance_slack=clearance_slack)
        if max(v.values()) <= 0.0:
            return trial, {}
        T *= growth
    return None, v
