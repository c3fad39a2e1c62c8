"""The guess stage: a complete reachability check, then initial-guess attempts that adapt.

1. :func:`~.reachability.require_path`: if no hanging-rope payload path exists at the safety
   margin, :class:`~drake_crane.errors.PlanningFailed` now, naming what closes the way
   (milliseconds; no RRT* runs).
2. The first attempt is the guess the planner always made (:data:`FIRST`: RRT*, margin +
   20 mm, 4000 iterations), so layouts it solves keep their guess, plan and time.
3. Only if it fails (no path found, or no duration keeps the smoothed path inside the
   limits), :data:`RETRIES` in order: OMPL's RRTConnect (bidirectional, stops at its first
   path; on the layouts of tests/layouts.py, seeds 0-2, it found a path at margin + 4 mm in
   0.01-2.1 s, where RRT* with the same 20,000 iterations took 96-138 s on the 4 cm slot), a
   budget of 20,000 iterations, less extra clearance (10, 4, then 1 mm above the margin),
   finer control polygons (keeping the corners a tight passage needs) and a guess that may
   enter the margin by up to 5 mm (the NLP starts from it and repairs it; the dense
   re-check still decides success).
   An attempt whose search clearance (margin + extra) the check proves closes the way is
   skipped (one more labelling of the check's grid, about 10 ms).
4. If every attempt fails although a path exists, :class:`~.guess_path.GuessFailed` says so
   (different from the "no path" answer), with the widest way's clearance and each attempt.

Units: m.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..friction import DEFAULT_V_EPS, FrictionLaws
from ..scenario import Scenario
from .guess_path import GuessFailed, planner_name
from .initial_guess import SPACINGS, Guess, make_initial_guess
from .reachability import RESOLUTION, grid_resolution, may_connect, require_path, top_slice, widest_way


@dataclass(frozen=True)
class Attempt:
    """One try of the initial guess."""

    algorithm: str  # OMPL geometric planner
    extra: float  # clearance above the margin the path search keeps [m]
    iterations: int  # the search's budget
    clearance_slack: float  # the smoothed guess's clearance above the margin (< 0: inside) [m]
    spacings: tuple[float, ...] = SPACINGS  # control-polygon spacings tried [m]

    def describe(self) -> str:
        return (f"{planner_name(self.algorithm)}, {self.iterations} iterations, margin + {self.extra * 1000:g} mm, "
                f"guess clearance margin {self.clearance_slack * 1000:+g} mm")


FIRST = Attempt("RRTstar", 0.02, 4000, 0.004)
_FINE = SPACINGS + (0.007, 0.005)
RETRIES = (
    Attempt("RRTConnect", 0.01, 20000, 0.002, _FINE),
    Attempt("RRTConnect", 0.004, 20000, 0.0, _FINE),
    Attempt("RRTConnect", 0.001, 20000, -0.005, _FINE),
)


def find_guess(scenario: Scenario, laws: FrictionLaws, seed: int = 0, *, v_eps: float = DEFAULT_V_EPS,
               progress=None, retry: bool = True, complete_check: bool = True,
               resolution: float = RESOLUTION, masses: tuple[float, ...] | None = None) -> Guess:
    """The initial guess of :func:`~.planner.plan_trajectory` (see the module).

    ``retry=False`` makes only the first attempt and ``complete_check=False`` skips the
    reachability check (both for tests that show what they do); ``masses`` [kg]: the payload
    masses the guess's forces must hold for (a ``--payload-mass`` range; default: the crane's)."""
    say = progress or (lambda *_: None)
    sl = None
    if complete_check:
        sl = top_slice(scenario, resolution)
        require_path(scenario, resolution, sl)
    failures = []
    margin = scenario.planner.safety_margin
    for k, attempt in enumerate((FIRST,) + (RETRIES if retry else ())):
        if sl is not None and not may_connect(sl, scenario, margin + attempt.extra):
            # The check proves this search's clearance closes the way: skip it.
            failures.append(f"{attempt.describe()}: skipped, no hanging-rope path keeps "
                            f"margin + {attempt.extra * 1000:g} mm (complete check)")
            say(f"guess attempt {k + 1} skipped: {failures[-1]}")
            continue
        try:
            guess = make_initial_guess(scenario, laws, seed, v_eps=v_eps, progress=say, extra=attempt.extra,
                                       rrt_iterations=attempt.iterations, algorithm=attempt.algorithm,
                                       clearance_slack=attempt.clearance_slack, spacings=attempt.spacings,
                                       masses=masses)
        except GuessFailed as e:
            failures.append(f"{attempt.describe()}: {e}")
            say(f"guess attempt {k + 1} ({attempt.describe()}) failed: {e}")
            continue
        if k:
            say(f"guess attempt {k + 1} succeeded ({attempt.describe()})")
        return guess
    raise GuessFailed(search_failed_message(scenario, failures, complete_check, resolution))


def search_failed_message(scenario: Scenario, failures: list[str], checked: bool,
                          resolution: float = RESOLUTION) -> str:
    """Why no guess: a path exists (the check said so) but every attempt failed; what to try."""
    margin = scenario.planner.safety_margin
    tried = "; ".join(f"({i + 1}) {f}" for i, f in enumerate(failures))
    if not checked:
        return f"every attempt failed: {tried}"
    wide = widest_way(scenario, resolution)
    resolution = grid_resolution(scenario, resolution)
    return (f"a collision-free hanging-rope payload path exists at safety_margin {margin * 1000:g} mm "
            f"(complete check, {resolution * 1000:g} mm grid; its narrowest passage leaves "
            f"{wide * 1000:.1f} mm of clearance, {(wide - margin) * 1000:.1f} mm beyond the margin), but the "
            f"search found no usable guess: {tried}; try another --seed, widen the narrowest passage or "
            f"lower planner.safety_margin")
