"""``drake-crane plan``: optimize a trajectory for a scenario and write the plan file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import PlanningFailed, UserInputError
from ..files import check_output_path, save_plan
from ..scenario import Scenario, load_scenario
from .options import planner_options

if TYPE_CHECKING:
    from ..planning.options import PlannerOptions


def plan_options(args: argparse.Namespace, scenario: Scenario) -> PlannerOptions:
    """The PlannerOptions of ``plan``: the planning options, ``--solver``, ``--max-iterations``
    and ``--from-state``."""
    ipopt = {} if args.max_iterations is None else {"max_iter": args.max_iterations}
    state = None if args.from_state is None else read_state(args.from_state)
    return planner_options(args, scenario, solver=args.solver, ipopt_options=ipopt, initial_state=state)


def read_state(path: str) -> list[float]:
    """The crane state (10 values) of a ``--from-state`` JSON file; :class:`UserInputError`
    naming the file (and the field) if it is unreadable, not JSON or not the 10 finite state
    values."""
    from ..planning.start_state import parse_state

    try:
        text = Path(path).read_text()
    except OSError as e:
        raise UserInputError(f"cannot read it: {e.strerror or e}", source=path, field="--from-state") from None
    try:
        values = json.loads(text)
    except json.JSONDecodeError as e:
        raise UserInputError(f"not JSON: {e.msg} at line {e.lineno}, column {e.colno}", source=path) from None
    return parse_state(values, path).tolist()


def run_plan(args: argparse.Namespace) -> int:
    """Plan, print the summary, write the plan only if it is a verified success."""
    scenario = load_scenario(args.scenario)
    check_output_path(args.output, suffixes=(".npz",))  # before minutes of planning, not after
    # The planner (about a second to import) only once the scenario and the output passed.
    from ..planning.guess_path import GuessFailed
    from ..planning.mass_range import describe_range
    from ..planning.planner import plan_trajectory

    progress = None if args.quiet else print
    options = plan_options(args, scenario)
    band, masses = options.friction_uncertainty, options.payload_mass
    try:
        result = plan_trajectory(scenario, args.model, options, seed=int(args.seed), progress=progress)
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
    if options.initial_state is not None:
        print(f"from state = {args.from_state} (payload at {result.plan.derivatives_at(0.0)[:, 0].round(4).tolist()} m)")
    print(f"solver status = {result.status}")
    print(result.recheck.summary())
    if not result.success:
        worst = "; ".join(c.line().strip() for c in result.recheck.failures) or "none"
        raise PlanningFailed(f"no verified plan (solver status: {result.status}, converged: "
                             f"{result.converged}; violated constraints: {worst}); no file written")
    path = save_plan(args.output, result.plan)
    print(f"wrote {path}")
    return 0
