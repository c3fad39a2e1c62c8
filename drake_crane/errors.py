"""Error types shared by every command.

The CLI maps them to exit codes: :class:`UserInputError` -> 2 (the user's file or
arguments are wrong), :class:`PlanningFailed` -> 1 (the problem was well posed but no
verified plan was found). Anything else is a bug.
"""

from __future__ import annotations

import dataclasses


class DrakeCraneError(Exception):
    """Base class of the errors the CLI reports without a traceback."""

    exit_code = 1


class UserInputError(DrakeCraneError, ValueError):
    """Bad user input: names the file (if any), the field and the problem (CLI exit 2).

    Args:
        message: The problem.
        field: The field or option at fault.
        source: The file (or other source) at fault.
    """

    exit_code = 2

    def __init__(self, message: str, *, field: str | None = None, source: str | None = None):
        self.field = field
        self.source = source
        parts = []
        if source:
            parts.append(str(source))
        if field:
            parts.append(f"field '{field}'")
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.problem = message


class ScenarioError(UserInputError):
    """A scenario file that does not follow FORMAT.md or is not physically valid."""


class PlanFileError(UserInputError):
    """A plan or simulation file that is unreadable, incomplete or mismatched."""


class PlanningFailed(DrakeCraneError):
    """The optimizer did not converge or the dense re-check rejected its result."""

    exit_code = 1


class OptionError(UserInputError):
    """A planner or simulation option out of range (:class:`~drake_crane.planning.options.PlannerOptions`,
    :class:`~drake_crane.simulation.options.SimulationOptions`): ``field`` is the option's name,
    ``problem`` what is wrong with its value. The commands report it under the flag's name."""

    def __init__(self, option: str, problem: str):
        super().__init__(problem, field=option)


def replace_fields(options, changes: dict, kind: str):
    """A copy of the options dataclass ``options`` with ``changes`` (field names);
    ``TypeError`` naming the unknown fields, ``kind`` naming the options in the message
    (e.g. "planner": "unknown planner option(s): ... (fields of PlannerOptions)")."""
    unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(options)})
    if unknown:
        raise TypeError(f"unknown {kind} option(s): {', '.join(unknown)} (fields of {type(options).__name__})")
    return dataclasses.replace(options, **changes)
