"""Complete reachability check of the payload workspace at the safety margin (before any RRT*).

The initial guess moves the payload with its rope *hanging*: a payload point p is free when p
and the vertical rope segment above it, up to the trolley plane z = 0, clear every obstacle by the
margin (:func:`~.guess_path.hanging_clearance`, the RRT*'s validity test), within the
hanging payload's reach (trolley travel, rope length) cut by the scenario's optional payload
bounds (``limits.payload_x/y/z``, :meth:`~drake_crane.scenario.Limits.hanging_workspace`).
That free set is **closed upwards**: the rope of a higher payload is a part of the rope of a
lower one, so a free point stays free when it is hoisted. Every free point therefore reaches
the top slice z = -L_min (the shortest rope; lower if ``payload_z`` caps it) straight up, and
a path exists between start and goal if and only if one exists *in that slice*: the 3-D
question is a 2-D one, exactly.

In the slice each obstacle is its footprint with a clearance sqrt(d_xy^2 + g_z^2), where g_z
is the vertical gap between the obstacle and the rope [z_top, 0] (one under the hoisted
payload only counts if it is within the margin of it; the shape modules' ``slice_clearance``).
The slice is covered by a grid of ``resolution`` (default 1 mm; coarser for a workspace that
would need more than :data:`MAX_GRID_CELLS` cells at it, :func:`grid_resolution`); the
clearance is 1-Lipschitz in (x, y), so a cell can hold a free point only if its centre's
clearance is at least margin - r (r = half the cell diagonal). Cells are kept **optimistically** (every cell that might hold a free point) and
joined with 8-connectivity, which any continuous path respects: if start and goal fall in
different components, no collision-free hanging-rope path exists at that margin (a
certificate, no false "no path"). Passages within r of twice the margin are the grid's
undecided band: they count as open here, and the guess stage then reports a failed search
instead. The **conservative** grid (centre clearance >= margin + r) gives the converse: a
chain of its cells is a path that certainly clears the margin (segments between neighbouring
centres stay in the two cells). Each obstacle's clearance is computed only in the window of
cells within ``cap`` of its bounds (beyond, it is more than ``cap``), and the slice keeps the
smallest clearance capped at ``cap``: the check costs the obstacles near each cell.

Units: m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import PlanningFailed
from ..scenario import Scenario
from ..shapes import bounds, footprint_gap, params, shape_of

RESOLUTION = 0.001  # grid cell [m] of the check (the undecided band is +-0.7 mm of clearance)
CAP_BEYOND_MARGIN = 0.1  # [m] clearances above margin + this (+ r) are kept as that (above every search's)
# Most grid cells the check holds (its smallest-clearance array: 32 MB). The lab crane's
# 0.5 x 0.6 m at 1 mm is 0.3 million; a larger workspace gets a coarser grid (still a
# certificate: only the undecided band widens with the cell).
MAX_GRID_CELLS = 4_000_000
_EIGHT = np.ones((3, 3), dtype=bool)


def grid_resolution(scenario: Scenario, resolution: float = RESOLUTION) -> float:
    """The grid cell [m] of the check: ``resolution``, or coarser where the workspace would
    need more than :data:`MAX_GRID_CELLS` cells at it."""
    sx, sy = (max(float(hi - lo), resolution) for lo, hi in scenario.limits.hanging_workspace()[:2])
    return max(float(resolution), math.sqrt(sx * sy / MAX_GRID_CELLS))


@dataclass
class Slice:
    """The top slice z = -L_min of the hanging-rope workspace on a grid."""

    x: np.ndarray  # (nx,) cell centres [m]
    y: np.ndarray  # (ny,) cell centres [m]
    z_top: float  # payload height of the slice [m]
    best: np.ndarray  # (nx, ny) smallest clearance of the obstacles at the centres, at most ``cap`` [m]
    cap: float  # [m]
    half_diagonal: float  # r [m]
    names: list[str]  # obstacle names (those without a name: "obstacle k")
    obstacles: list  # the scenario's obstacles
    resolution: float = RESOLUTION  # the grid cell [m] (grid_resolution)

    def free(self, margin: float, optimistic: bool = True) -> np.ndarray:
        """Cells that may hold (optimistic) or only hold (conservative) free points."""
        return self.best >= margin - self.half_diagonal if optimistic else self.best >= margin + self.half_diagonal

    def window(self, k: int) -> tuple[slice, slice]:
        """The cells within ``cap`` of obstacle ``k``'s bounds."""
        lo, hi = bounds(self.obstacles[k])
        return (slice(int(np.searchsorted(self.x, lo[0] - self.cap)), int(np.searchsorted(self.x, hi[0] + self.cap, "right"))),
                slice(int(np.searchsorted(self.y, lo[1] - self.cap)), int(np.searchsorted(self.y, hi[1] + self.cap, "right"))))

    def clearance(self, k: int) -> tuple[tuple[slice, slice], np.ndarray]:
        """(window, clearance [m] of obstacle ``k`` in its window; beyond it, more than ``cap``)."""
        wx, wy = self.window(k)
        o = self.obstacles[k]
        return (wx, wy), shape_of(o).slice_clearance(self.x[wx], self.y[wy], self.z_top, params(o))

    def cell(self, p) -> tuple[int, int]:
        """Index of the cell whose centre is nearest the payload's (x, y)."""
        return int(np.argmin(np.abs(self.x - p[0]))), int(np.argmin(np.abs(self.y - p[1])))


@dataclass
class Reachability:
    """The check's verdict and what the messages need."""

    reachable: bool
    margin: float  # [m]
    resolution: float  # [m]
    closing: list[str]  # what closes the way (empty if reachable)
    largest_margin: float  # the largest margin with a certain path (conservative grid) [m]

    def describe(self) -> str:
        """One line for the progress output."""
        verdict = "a" if self.reachable else "no"
        return (f"reachability: {verdict} hanging-rope payload path at the {self.margin * 1000:g} mm margin "
                f"(complete check, {self.resolution * 1000:g} mm grid)")


def top_slice(scenario: Scenario, resolution: float = RESOLUTION, cap: float | None = None) -> Slice:
    """The smallest clearance of the hoisted payload and its rope over the obstacles on the grid
    of the top slice (cells of :func:`grid_resolution`), capped at ``cap`` [m] (default: the
    margin + ``CAP_BEYOND_MARGIN`` + half the cell diagonal)."""
    box = scenario.limits.hanging_workspace()  # the payload bounds cut the reach
    resolution = grid_resolution(scenario, resolution)
    z_top = float(box[2, 1])
    axes = []
    for lo, hi in box[:2]:
        n = max(1, int(math.ceil((hi - lo) / resolution - 1e-9)))
        h = (hi - lo) / n
        axes.append((lo + h * (np.arange(n) + 0.5), h))
    (x, hx), (y, hy) = axes
    r = 0.5 * math.hypot(hx, hy)
    cap = scenario.planner.safety_margin + CAP_BEYOND_MARGIN + r if cap is None else cap
    sl = Slice(x=x, y=y, z_top=z_top, best=np.full((len(x), len(y)), cap), cap=cap, half_diagonal=r,
               names=[o.name or f"obstacle {k}" for k, o in enumerate(scenario.obstacles)],
               obstacles=list(scenario.obstacles), resolution=resolution)
    for k in range(len(scenario.obstacles)):
        window, c = sl.clearance(k)
        sl.best[window] = np.minimum(sl.best[window], c)
    return sl


def _connected(sl: Slice, free: np.ndarray, a, b) -> bool:
    labels, _ = ndimage.label(free, structure=_EIGHT)
    la, lb = labels[sl.cell(a)], labels[sl.cell(b)]
    return bool(la != 0 and la == lb)


def may_connect(sl: Slice, scenario: Scenario, clearance: float) -> bool:
    """False only if no hanging-rope path from start to goal keeps ``clearance`` [m] (the
    optimistic grid; a search at that clearance cannot succeed). About 10 ms."""
    return _connected(sl, sl.free(clearance), scenario.start, scenario.goal)


def _largest(sl: Slice, scenario: Scenario, optimistic: bool, hi: float, tol: float = 1e-4) -> float:
    """Largest margin in [0, hi] at which start and goal connect (bisection; 0 if none)."""
    lo = 0.0
    if not _connected(sl, sl.free(lo, optimistic), scenario.start, scenario.goal):
        return 0.0
    if _connected(sl, sl.free(hi, optimistic), scenario.start, scenario.goal):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _connected(sl, sl.free(mid, optimistic), scenario.start, scenario.goal):
            lo = mid
        else:
            hi = mid
    return lo


def _closing(sl: Slice, scenario: Scenario, margin: float, labels: np.ndarray) -> list[str]:
    """The obstacle pairs (or obstacle and workspace bound) that border both the start's and the
    goal's component and leave less than the rope and payload need, cheapest to open first."""
    lim = scenario.limits
    r = sl.half_diagonal
    near = 2.0 * r + 1e-12
    sides = []  # per component: the elements that border it
    for p in (scenario.start, scenario.goal):
        comp = labels == labels[sl.cell(p)]
        edge = comp & ~ndimage.binary_erosion(comp, structure=_EIGHT, border_value=0)
        border = set()
        for k in range(len(sl.names)):
            window, c = sl.clearance(k)
            if np.any(edge[window] & (c - margin <= near)):
                border.add(k)
        for name, axis, side in (("x_min", 0, 0), ("x_max", 0, -1), ("y_min", 1, 0), ("y_max", 1, -1)):
            strip = np.zeros_like(comp)
            index = [slice(None), slice(None)]
            index[axis] = side
            strip[tuple(index)] = True
            if np.any(comp & strip):
                border.add(name)
        sides.append(border)
    shared = sides[0] & sides[1] or sides[0]
    obstacles = scenario.obstacles
    box = lim.hanging_workspace()
    travel = (lim.trolley_x, lim.trolley_y)
    bound = {f"{a}_{end}": (axis, box[axis, k],
                            f"limits.trolley_{a}" if box[axis, k] == travel[axis][k] else f"limits.payload_{a}")
             for axis, a in enumerate("xy") for k, end in enumerate(("min", "max"))}

    def reach(k: int) -> float:  # horizontal clearance an obstacle needs at the slice
        gz = shape_of(obstacles[k]).vertical_gap(params(obstacles[k]), sl.z_top)
        return math.sqrt(max(0.0, margin * margin - gz * gz))

    found = []
    items = sorted(shared, key=str)
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            if isinstance(a, str) and isinstance(b, str):
                continue
            if isinstance(a, str):
                a, b = b, a
            A = obstacles[a]
            if isinstance(b, str):
                axis, value, field = bound[b]
                lo, hi = bounds(A)
                span = (lo[axis], hi[axis])
                gap = max(0.0, span[0] - value) if b.endswith("min") else max(0.0, value - span[1])
                need = reach(a)
                what = (f"{sl.names[a]} and the workspace bound {b[0]} = {value:g} m ({field}) leave "
                        f"{gap * 1000:.1f} mm")
            else:
                gap = footprint_gap(A, obstacles[b])
                need = reach(a) + reach(b)
                what = f"{sl.names[a]} and {sl.names[b]} leave a {gap * 1000:.1f} mm gap"
            if gap < need:
                found.append((gap <= 0.0, need - gap, f"{what}, where the hanging rope and payload "
                                                      f"need {need * 1000:.1f} mm at the {margin * 1000:g} mm margin"))
    # Gaps first, cheapest to open first; obstacles that touch (a wall built against the
    # bound) only if nothing else closes the way.
    found.sort()
    return [text for shut, _, text in found if not shut] or [text for _, _, text in found]


def check_reachability(scenario: Scenario, resolution: float = RESOLUTION,
                       margin: float | None = None, sl: Slice | None = None) -> Reachability:
    """Whether a hanging-rope payload path from start to goal exists at ``margin`` (default the
    scenario's safety margin) [m]; complete to the grid's ``resolution`` (see the module).
    ``sl``: the :func:`top_slice` of ``scenario`` at ``resolution``, if already computed."""
    margin = float(scenario.planner.safety_margin if margin is None else margin)
    sl = top_slice(scenario, resolution) if sl is None else sl
    free = sl.free(margin)
    labels, _ = ndimage.label(free, structure=_EIGHT)
    ls, lg = labels[sl.cell(scenario.start)], labels[sl.cell(scenario.goal)]
    reachable = bool(ls != 0 and ls == lg)
    closing = [] if reachable else _closing(sl, scenario, margin, labels)
    largest = 0.0 if reachable else _largest(sl, scenario, False, margin)
    return Reachability(reachable=reachable, margin=margin, resolution=sl.resolution, closing=closing,
                        largest_margin=largest)


def widest_way(scenario: Scenario, resolution: float = RESOLUTION) -> float:
    """The largest clearance [m] a hanging-rope path from start to goal can keep everywhere
    (optimistic grid, to the resolution): what the narrowest passage on the best way leaves."""
    sl = top_slice(scenario, resolution, cap=np.inf)
    top = float(np.max(sl.best)) if len(sl.names) else 1.0
    return _largest(sl, scenario, True, top)


def no_path_message(result: Reachability) -> str:
    """The "no path" answer: what closes the way, the gap against the margin, what to change."""
    m = result.margin * 1000
    parts = [f"no collision-free payload path exists at safety_margin {m:g} mm, found before the "
             f"initial guess (complete check of the hanging-rope workspace on a "
             f"{result.resolution * 1000:g} mm grid; solver status: not started)"]
    if result.closing:
        parts.append("the way from the start to the goal is closed: " + "; ".join(result.closing[:3]))
    if result.largest_margin > 0:
        parts.append(f"widen the gap, move an obstacle, or lower planner.safety_margin to "
                     f"{math.floor(result.largest_margin * 1e4) / 10:g} mm or less (a path exists there)")
    else:
        parts.append("widen the gap or move an obstacle (no margin opens it)")
    return ": ".join(parts[:2]) + "; " + "; ".join(parts[2:]) if len(parts) > 2 else ": ".join(parts)


def require_path(scenario: Scenario, resolution: float = RESOLUTION, sl: Slice | None = None) -> Reachability:
    """:func:`check_reachability`, raising :class:`PlanningFailed` with :func:`no_path_message`
    when no path exists."""
    result = check_reachability(scenario, resolution, sl=sl)
    if not result.reachable:
        raise PlanningFailed(no_path_message(result))
    return result
