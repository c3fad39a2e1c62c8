"""The initial guess's payload path (paper Sec. III-D, step 1; :mod:`.initial_guess` smooths
and times it): OMPL's ``RRTstar`` in the payload's workspace (x in the trolley X travel, y in
the trolley Y travel, z within the rope reach), then shortcut greedily.

A state is valid when the payload and the *hanging* rope above it (vertical segment to the
trolley plane) clear every obstacle by the safety margin plus ``extra`` (room for the swing
of the moving rope and the corner cutting of the smoothing): :func:`hanging_clearance`, and
its compiled copy that OMPL calls (:func:`_clearance_kernel`, one call per state;
:func:`_motion_kernel`, one call per motion). Deterministic: OMPL's RNG is seeded, the
planner stops after a fixed number of iterations and the shortcut is greedy.

Units: m.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ..scenario import Scenario
from ..shapes import ObstacleTable, hanging_distance, obstacle_table
from ..shapes.broad import Grid, cell_of, lower_bounds


class GuessFailed(RuntimeError):
    """No collision-free path or no admissible duration was found."""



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

