"""The options objects of the commands, built once from the parsed arguments:
:func:`planner_options` (``plan``, ``run``, ``study``) and :func:`simulation_options`
(``simulate``). The values are checked by the options themselves; a bad one is a
:class:`UserInputError` naming the flag."""

from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

from ..errors import OptionError, UserInputError
from ..scenario import Scenario

if TYPE_CHECKING:  # imported where used: the planning and simulation packages take a second
    from ..planning.options import PlannerOptions
    from ..simulation.options import SimulationOptions

# Option fields whose flag is not the field's name with dashes.
_FLAGS = {"ipopt_options.max_iter": "--max-iterations", "initial_state": "--from-state", "pushes": "--push",
          "replan_hz": "--replan", "replan_budget": "--replan-budget"}


@contextlib.contextmanager
def flag_errors(flags: dict | None = None) -> Iterator[None]:
    """An :class:`OptionError` inside the block as a :class:`UserInputError` naming the flag
    (``flags``: field -> flag, for fields set by another flag than usual)."""
    try:
        yield
    except OptionError as e:
        flag = {**_FLAGS, **(flags or {})}.get(e.field, "--" + str(e.field).replace("_", "-"))
        raise UserInputError(e.problem, field=flag) from None


def payload_mass_range(text: str | None) -> list[float] | None:
    """``--payload-mass LO:HI`` as [lo, hi] [kg] (None if not given), 0 < LO <= HI."""
    if text is None:
        return None
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserInputError(f"must be a range LO:HI of payload masses in kg (e.g. 0.35:0.65), got {text!r}",
                             field="--payload-mass") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise UserInputError(f"must be a range LO:HI of payload masses with 0 < LO <= HI kg, got {text!r}",
                             field="--payload-mass")
    return [lo, hi]


def planner_options(args: argparse.Namespace, scenario: Scenario | None = None, **fields) -> PlannerOptions:
    """The PlannerOptions of a planning command (``--force-headroom``, ``--friction-uncertainty``,
    ``--payload-mass``, and ``fields`` a command adds), checked against ``scenario`` if given."""
    from ..planning.options import PlannerOptions

    with flag_errors():
        options = PlannerOptions(force_headroom=args.force_headroom, friction_uncertainty=args.friction_uncertainty,
                                 payload_mass=payload_mass_range(args.payload_mass), **fields)
        return options if scenario is None else options.check_for(scenario)


def simulation_options(args: argparse.Namespace) -> SimulationOptions:
    """The SimulationOptions of ``simulate`` (``--friction-variation``, ``--seed``,
    ``--rest-hold``, ``--settle-tol``, ``--payload-mass``, ``--feedforward``, ``--push``, ``--replan``,
    ``--replan-budget``, ``--retime``, ``--new-goal``, ``--sway-damping`` (unset without it: the
    retimer of ``--retime`` sets it up, :meth:`~drake_crane.simulation.options.SimulationOptions.resolved`),
    ``--realtime-rate`` with ``--meshcat``; without it the run is not paced)."""
    from ..simulation.disturbances import parse_goal_move, parse_push
    from ..simulation.options import SimulationOptions

    mass, mode = args.payload_mass, args.feedforward
    if mass is None and mode is not None:
        raise UserInputError("needs --payload-mass M (without it the feedforward is the plan's, for the "
                             "scenario's mass_payload)", field="--feedforward")
    rate = float(args.realtime_rate)
    if args.meshcat and not (math.isfinite(rate) and rate > 0.0):
        raise UserInputError(f"must be a positive number, got {args.realtime_rate}", field="--realtime-rate")
    pushes = [parse_push(text) for text in args.push or []]
    retime = getattr(args, "retime", None)
    if retime is not None and args.replan is not None:
        raise UserInputError("give either --replan HZ (replan the rest of the move) or --retime HZ (slow the "
                             "plan down along its path), not both", field="--retime")
    if args.replan is None:
        for flag, given in (("--replan-budget", args.replan_budget is not None),
                            ("--replan-enforce-budget", args.replan_enforce_budget),
                            ("--replan-learn-friction", getattr(args, "replan_learn_friction", False)),
                            ("--replan-force-bias", getattr(args, "replan_force_bias", False))):
            if given:
                raise UserInputError("needs --replan HZ", field=flag)
        if args.new_goal is not None:
            raise UserInputError("needs --replan HZ: only a replanner can follow a goal that moves during "
                                 "the run (the plan's own move ends at the scenario's goal)", field="--new-goal")
    new_goal = None if args.new_goal is None else parse_goal_move(args.new_goal)
    with flag_errors(None if retime is None else {"replan_hz": "--retime"}):
        return SimulationOptions(friction_variation=args.friction_variation, seed=int(args.seed),
                                 rest_hold=args.rest_hold, settle_tol=args.settle_tol, payload_mass=mass,
                                 feedforward=mode or ("lift" if mass is not None else None),
                                 realtime_rate=rate if args.meshcat else 0.0, pushes=pushes,
                                 replan_hz=args.replan if retime is None else retime,
                                 replan_budget=args.replan_budget, new_goal=new_goal,
                                 sway_damping=getattr(args, "sway_damping", None))


def positive(args, name: str, flag: str, upper: float = math.inf) -> float:
    """``args.<name>`` as a float in (0, upper], else a UserInputError naming ``flag``."""
    value = float(getattr(args, name))
    if not (math.isfinite(value) and 0.0 < value <= upper):
        bound = f" and at most {upper:g}" if math.isfinite(upper) else ""
        raise UserInputError(f"must be a positive number{bound}, got {value:g}", field=flag)
    return value
