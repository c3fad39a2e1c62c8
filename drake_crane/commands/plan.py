"""``drake-crane plan``: optimize a trajectory for a scenario and write the plan file."""

from __future__ import annotations

import argparse

from ..errors import PlanningFailed, UserInputError
from ..files import check_output_path, save_plan
from ..scenario import load_scenario
from ..planning.initial_guess import GuessFailed
from ..planning.mass_range import describe_range
from ..planning.planner import DEFAULT_SOLVER, plan_trajectory
from .options import check_force_headroom, check_friction_uncertainty, check_payload_mass_option


def run_plan(args: argparse.Namespace) -> int:
    """Plan, print the summary, write the plan only if it is a verified success."""
    scenario = load_scenario(args.scenario)
    check_output_path(args.output, suffixes=(".npz",))  # before minutes of planning, not after
    quiet = bool(getattr(args, "quiet", False))
    progress = None if quiet else print
    max_iter = getattr(args, "max_iterations", None)
    if max_iter is not None and max_iter < 1:
        raise UserInputError(f"must be a positive integer, got {max_iter}", field="--max-iterations")
    options = None if max_iter is None else {"max_iter": int(max_iter)}
    headroom = check_force_headroom(scenario, getattr(args, "force_headroom", 0.0))
    band = check_friction_uncertainty(getattr(args, "friction_uncertainty", 0.0))
    masses = check_payload_mass_option(scenario, getattr(args, "payload_mass", None))
    try:
        result = plan_trajectory(scenario, args.model, seed=int(args.seed), progress=progress,
                                 solver=getattr(args, "solver", DEFAULT_SOLVER), options=options,
                                 force_headroom=headroom, friction_uncertainty=band, payload_mass=masses)
    except GuessFailed as e:
        raise PlanningFailed(f"no initial guess: {e}") from None
    print(f"T = {result.T:.4f} s")
    print(f"solve time = {result.solve_time:.2f} s (total {result.total_time:.2f} s)")
    print(f"iterations = {result.iterations}")
    print(f"knots = {result.knots}")
    if band > 0:
        print(f"friction uncertainty = {band:g} (robust to dry friction within +-{band:.0%} of the {args.model} model's)")
    if masses is not None:
        print(f"payload mass = {describe_range(masses)} (nominal {scenario.crane.mass_payload:g} kg, "
              "the mass of the stored feedforward)")
    print(f"solver status = {result.status}")
    print(result.recheck.summary())
    if not result.success:
        worst = "; ".join(c.line().strip() for c in result.recheck.failures) or "none"
        raise PlanningFailed(f"no verified plan (solver status: {result.status}, converged: "
                             f"{result.converged}; violated constraints: {worst}); no file written")
    path = save_plan(args.output, result.plan)
    print(f"wrote {path}")
    return 0
