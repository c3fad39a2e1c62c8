"""``drake-crane plan``: optimize a trajectory for a scenario and write the plan file."""

from __future__ import annotations

import argparse
import math

from ..errors import PlanningFailed, UserInputError
from ..io import check_output_path, save_plan
from ..scenario import Scenario, load_scenario
from .initial_guess import GuessFailed
from .planner import plan_trajectory
from .precheck import MAX_FRICTION_UNCERTAINTY


def check_force_headroom(scenario: Scenario, value) -> float:
    """``--force-headroom`` [N] as a float: finite, >= 0 and below half of the narrowest
    actuator-force range (else no force is left to plan with)."""
    headroom = float(value or 0.0)
    lim = scenario.limits
    narrowest = min(hi - lo for lo, hi in (lim.force_x, lim.force_y, lim.force_hoist))
    if not math.isfinite(headroom) or headroom < 0.0 or headroom >= 0.5 * narrowest:
        raise UserInputError(f"must be a number of newtons >= 0 and below half of the narrowest force "
                             f"range ({0.5 * narrowest:g} N here), got {value}", field="--force-headroom")
    return headroom


def check_friction_uncertainty(value) -> float:
    """``--friction-uncertainty`` P as a float in [0, 1.5) (the band |C~ - C| <= P C)."""
    try:
        P = float(value or 0.0)
    except (TypeError, ValueError):
        P = float("nan")
    if not math.isfinite(P) or not 0.0 <= P < MAX_FRICTION_UNCERTAINTY:
        raise UserInputError(f"must be a fraction of the model's dry friction in [0, {MAX_FRICTION_UNCERTAINTY:g}) "
                             f"(e.g. 0.3 for +-30 %), got {value}", field="--friction-uncertainty")
    return P


def run_plan(args: argparse.Namespace) -> int:
    """Plan, print the summary, write the plan only if it is a verified success."""
    scenario = load_scenario(args.scenario)
    check_output_path(args.output)  # before minutes of planning, not after
    quiet = bool(getattr(args, "quiet", False))
    progress = None if quiet else print
    max_iter = getattr(args, "max_iterations", None)
    if max_iter is not None and max_iter < 1:
        raise UserInputError(f"must be a positive integer, got {max_iter}", field="--max-iterations")
    options = None if max_iter is None else {"max_iter": int(max_iter)}
    headroom = check_force_headroom(scenario, getattr(args, "force_headroom", 0.0))
    band = check_friction_uncertainty(getattr(args, "friction_uncertainty", 0.0))
    try:
        result = plan_trajectory(scenario, args.model, seed=int(args.seed), progress=progress,
                                 solver=getattr(args, "solver", "ipopt"), options=options,
                                 force_headroom=headroom, friction_uncertainty=band)
    except GuessFailed as e:
        raise PlanningFailed(f"no initial guess: {e}") from None
    print(f"T = {result.T:.4f} s")
    print(f"solve time = {result.solve_time:.2f} s (total {result.total_time:.2f} s)")
    print(f"iterations = {result.iterations}")
    print(f"knots = {result.knots}")
    if band > 0:
        print(f"friction uncertainty = {band:g} (robust to dry friction within +-{band:.0%} of the {args.model} model's)")
    print(f"solver status = {result.status}")
    print(result.recheck.summary())
    if not result.success:
        worst = "; ".join(c.line().strip() for c in result.recheck.failures) or "none"
        raise PlanningFailed(f"no verified plan (solver status: {result.status}, converged: "
                             f"{result.converged}; violated constraints: {worst}); no file written")
    path = save_plan(args.output, result.plan)
    print(f"wrote {path}")
    return 0
