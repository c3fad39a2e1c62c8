"""Initial guess (paper Sec. III-D): an RRT* payload path, smoothed into a rest-to-rest trajectory.

1. **Path**: OMPL's ``RRTstar`` in the payload's workspace (x in the trolley X travel, y in
   the trolley Y travel, z within the rope reach). A state is valid when the payload and
   the *hanging* rope above it (vertical segment to the trolley plane) clear every obstacle by
   the safety margin plus ``extra`` (room for the swing of the moving rope and the corner
   cutting of the smoothing). Deterministic: OMPL's RNG is seeded and the planner stops
   after a fixed number of iterations. The path is then shortcut greedily (deterministic).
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
import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.interpolate import BSpline

from ..flatness import crane_with_payload, flat_map
from ..friction import DEFAULT_V_EPS, FrictionLaws
from ..scenario import Scenario
from ..shapes import ObstacleTable, hanging_distance, obstacle_table, point_distance, segment_distance
from ..shapes.broad import Grid, cell_of, lower_bounds, rope_boxes
from .guess_timing import PLATEAU_RAMP, SMOOTHSTEP9, hoist_dry, plateau_derivs, vertical_stretch


class GuessFailed(RuntimeError):
    """No collision-free path or no admissible duration was found."""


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


# ---------------------------------------------------------------------------- validity
def hanging_clearance(scenario: Scenario, p: np.ndarray, payload_only: bool = False) -> np.ndarray:
    """Clearance [m] of payload points (..., 3) and the vertical rope above them, min over
    the obstacles. ``payload_only`` ignores the rope (only for demonstrating why the rope
    matters). Nearest bounds first; an obstacle whose bounds are farther from the points'
    box (and the rope's, up to z = 0) than every point's clearance so far cannot lower it."""
    p = np.asarray(p, dtype=float)
    best = np.full(p.shape[:-1], np.inf)
    if not scenario.obstacles or not best.size:
        return best
    flat = p.reshape(-1, 3)
    top = flat.copy()
    if not payload_only:
        top[:, 2] = 0.0
    box_lo = np.minimum(flat.min(axis=0), top.min(axis=0))[None]
    box_hi = np.maximum(flat.max(axis=0), top.max(axis=0))[None]
    bound = lower_bounds(scenario.obstacles, box_lo, box_hi)
    for k in np.argsort(bound, kind="stable"):
        if bound[k] >= np.max(best):
            break
        best = np.minimum(best, hanging_distance(scenario.obstacles[k], p, payload_only))
    return best


@njit(cache=True)
def _clearance_kernel(kinds: np.ndarray, prm: np.ndarray, hanging, grid, x: float, y: float, z: float,
                      payload_only: bool) -> float:
    """:func:`hanging_clearance` of one payload point [m] where it is below the ``grid``'s
    reach (above it: a value at least the reach), compiled over the obstacle table
    (``kinds``, ``prm``, the shapes' ``hanging`` kernels) and the obstacles listed in the
    point's cell of ``grid`` (``shapes.broad.Grid.arrays``; outside the grid every
    obstacle). RRT*'s validity check: OMPL calls it ~10^5 times a plan."""
    geometry, shape, start, items = grid
    best = math.inf
    cell = cell_of(geometry, shape, x, y)
    if cell < 0:
        for b in range(kinds.shape[0]):
            best = min(best, hanging[kinds[b]](x, y, z, prm[b], payload_only))
        return best
    for k in range(start[cell], start[cell + 1]):
        b = items[k]
        best = min(best, hanging[kinds[b]](x, y, z, prm[b], payload_only))
    return best


@njit(cache=True)
def _motion_kernel(kinds: np.ndarray, prm: np.ndarray, hanging, grid, a0: float, a1: float, a2: float,
                   b0: float, b1: float, b2: float, payload_only: bool, clearance: float, segment: float) -> bool:
    """OMPL's ``DiscreteMotionValidator::checkMotion(s1, s2)`` on a 3-D real vector space,
    compiled: the end state, then the states j / nd of the way from a to b for j = 1..nd-1,
    nd = ceil(|b - a| / segment) (``segment``: the space's longest valid segment [m]), each
    valid when :func:`_clearance_kernel` >= ``clearance`` [m]. The same states from the same
    floating-point operations (OMPL's distance and interpolation), so the same verdict; one
    call from OMPL per motion instead of one per state."""
    if _clearance_kernel(kinds, prm, hanging, grid, b0, b1, b2, payload_only) < clearance:
        return False
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    nd = int(math.ceil(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / segment))
    for j in range(1, nd):
        t = j / nd
        if _clearance_kernel(kinds, prm, hanging, grid, a0 + d0 * t, a1 + d1 * t, a2 + d2 * t,
                             payload_only) < clearance:
            return False
    return True


def _segment_valid(scenario: Scenario, a: np.ndarray, b: np.ndarray, clearance: float,
                   step: float = 0.002, payload_only: bool = False) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return bool(np.all(hanging_clearance(scenario, a + s * (b - a), payload_only) >= clearance))


def _workspace(scenario: Scenario) -> np.ndarray:
    """The RRT*'s box: the hanging payload's reach within the payload bounds [m]."""
    return scenario.limits.hanging_workspace()


# ---------------------------------------------------------------------------- RRT*
def planner_name(algorithm: str) -> str:
    """How messages name an OMPL planner ("RRT*" for ``RRTstar``)."""
    return "RRT*" if algorithm == "RRTstar" else algorithm


def _seed_ompl(seed: int) -> None:
    """Seed OMPL's random numbers (quietly) and let it report warnings only."""
    import ompl.util as ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL needs a non-zero seed
    finally:
        ou.setLogLevel(level)
    ou.setLogLevel(ou.LOG_WARN)


def _payload_space(scenario: Scenario):
    """OMPL's state space of the payload position: the box of :func:`_workspace` [m]."""
    import ompl.base as ob

    box = _workspace(scenario)
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(box[i, 0]))
        bounds.setHigh(i, float(box[i, 1]))
    space.setBounds(bounds)
    return space


def _configured_planner(si, algorithm: str, step: float, k_nearest: bool):
    """OMPL's planner ``algorithm`` on the space information ``si``: range ``step`` [m], the
    neighbourhoods of ``k_nearest``, a goal bias of 5 %."""
    import ompl.geometric as og

    planner = getattr(og, algorithm)(si)
    planner.setRange(step)
    # RRT* looks for a new node's parent and rewires among its neighbours. OMPL's default takes
    # the k nearest (k = ceil(k_rrt log n): 530 at 4000 nodes) and then drops every one farther
    # than the range (``step``); with ``setKNearest(False)`` it takes the nodes within
    # r = min(range, r_rrt (log n / n)^(1/3)). On the shared scenarios' workspace (0.165 m^3)
    # r_rrt's term stays above the 5 cm range up to about 10,000 nodes, and far fewer than k
    # nodes lie within 5 cm (about 13 at 4000 uniformly spread ones), so both consider the same
    # neighbours: the same tree and path (288 of 288 searches on both built-in scenarios and
    # the layouts of tests/layouts.py), at about a seventh of the cost (docs/PLANNING.md,
    # "The guess stage"; measured in docs/BENCHMARKS.md).
    if hasattr(planner, "setKNearest"):
        planner.setKNearest(k_nearest)
    if hasattr(planner, "setGoalBias"):
        planner.setGoalBias(0.05)
    return planner


def rrt_star_path(scenario: Scenario, seed: int = 0, *, extra: float = 0.02, iterations: int = 4000,
                  step: float = 0.05, payload_only: bool = False, algorithm: str = "RRTstar",
                  compiled_motions: bool = True, k_nearest: bool = False) -> np.ndarray:
    """Collision-free payload path (M, 3) from start to goal with OMPL's RRT* (seeded).

    ``algorithm`` names another OMPL geometric planner (the guess stage's retries use
    ``"RRTConnect"``, which stops at its first path: narrow passages). ``compiled_motions``:
    each motion is checked by :func:`_motion_kernel` in one call instead of OMPL's discrete
    motion validator calling the state check per state (the same verdicts; False: OMPL's own,
    the reference of the tests). ``k_nearest``: RRT* rewires over OMPL's default k-nearest
    neighbourhoods instead of the nodes within ``step`` (the same paths here, slower)."""
    import ompl.base as ob
    import ompl.geometric as og

    clearance = scenario.planner.safety_margin + extra
    start = np.asarray(scenario.start, float)
    goal = np.asarray(scenario.goal, float)
    if _segment_valid(scenario, start, goal, clearance, payload_only=payload_only):
        return np.stack([start, goal])
    _seed_ompl(seed)
    space = _payload_space(scenario)
    ss = og.SimpleSetup(space)

    table = obstacle_table(scenario.obstacles)
    grid = Grid.build(scenario.obstacles, scenario.limits.trolley_x, scenario.limits.trolley_y, clearance).arrays()
    kinds, prm, hanging = table.kind, table.prm, table.hanging

    def valid(state) -> bool:
        return _clearance_kernel(kinds, prm, hanging, grid, state[0], state[1], state[2], payload_only) >= clearance

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    validator = None
    if compiled_motions:
        validator = _compiled_motion_validator_class()(si, space, table, grid, clearance, payload_only)
        si.setMotionValidator(validator)
    s0 = space.allocState()
    s1 = space.allocState()
    for i in range(3):
        s0[i] = float(start[i])
        s1[i] = float(goal[i])
    ss.setStartAndGoalStates(s0, s1)
    si.setStateValidityCheckingResolution(0.002)
    planner = _configured_planner(si, algorithm, step, k_nearest)
    ss.setPlanner(planner)
    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > iterations

    try:
        ss.solve(ob.PlannerTerminationCondition(done))
    finally:
        if validator is not None:
            validator.release()
    if not ss.haveExactSolutionPath():
        raise GuessFailed(f"{planner_name(algorithm)} found no collision-free payload path in {iterations} iterations "
                          f"(clearance {clearance * 1000:.0f} mm)")
    path = ss.getSolutionPath()
    pts = np.array([[path.getState(i)[j] for j in range(3)] for i in range(path.getStateCount())])
    pts[0], pts[-1] = start, goal
    return pts


@functools.cache
def _compiled_motion_validator_class() -> type:
    """An OMPL ``MotionValidator`` whose ``checkMotion(s1, s2)`` is :func:`_motion_kernel` (the
    class is made on first use so that importing this module does not import OMPL)."""
    import ompl.base as ob

    class CompiledMotionValidator(ob.MotionValidator):
        def __init__(self, si, space, table: ObstacleTable, grid: tuple, clearance: float, payload_only: bool):
            super().__init__(si)
            self.space, self.table, self.grid = space, table, grid
            self.clearance, self.payload_only = clearance, payload_only
            self.segment = 0.0  # the space's longest valid segment [m], known once it is set up

        def checkMotion(self, s1, s2, *last_valid) -> bool:
            if last_valid:
                raise NotImplementedError("checkMotion with a last valid state")
            if not self.segment:
                if self.space.getValidSegmentCountFactor() != 1:
                    raise RuntimeError("the state space counts valid segments with a factor")
                self.segment = self.space.getLongestValidSegmentLength()
            t = self.table
            return _motion_kernel(t.kind, t.prm, t.hanging, self.grid, s1[0], s1[1], s1[2], s2[0], s2[1], s2[2],
                                  self.payload_only, self.clearance, self.segment)

        def release(self) -> None:
            """Drop the reference to the state space (OMPL's objects own this validator)."""
            self.space = None

    return CompiledMotionValidator


def shortcut(scenario: Scenario, path: np.ndarray, clearance: float,
             payload_only: bool = False) -> np.ndarray:
    """Greedy deterministic shortcutting: from each waypoint jump to the farthest visible one."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not _segment_valid(scenario, path[i], path[j], clearance,
                                               payload_only=payload_only):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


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
