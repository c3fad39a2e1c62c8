"""Disturbances of a simulated run: pushes on the payload (``--push T:VX:VY[:VZ]``) and a
goal the operator moves during the run (``--new-goal T:X:Y:Z``, :class:`GoalMove`; with
replanning only: the replans from the first tick at or after T plan to rest at the new goal).

A push is an instantaneous change ``dv`` [m/s] of the payload's velocity at time ``T`` [s].
How it maps onto the crane's state (:func:`pushed_state`):

* The trolley does not jump: it is driven (position-controlled, and far heavier than the
  payload), so x_t' and y_t' keep their values and the positions do not change.
* The payload sits at ``p = trolley + L u`` with the rope direction
  ``u = (sa sb, ca, -sa cb)``. Its velocity relative to the trolley is
  ``L' u + L alpha' e_a + L sa beta' e_b`` with ``e_a = (ca sb, -sa, -ca cb)`` and
  ``e_b = (cb, 0, sb)``; ``u, e_a, e_b`` are orthonormal (spherical coordinates), so a change
  ``dv`` splits exactly into ``dL' = u . dv``, ``d alpha' = e_a . dv / L`` and
  ``d beta' = e_b . dv / (L sa)``, and the payload's velocity changes by exactly ``dv``.
* The part along the rope moves the rope: the model's rope is inextensible and taut, so
  the payload can only move along it by paying the rope out or in. The hoist's dry friction
  cannot hold against a push (a bounded force transmits no impulse): a stuck hoist slips in
  the direction of the push and its friction then brakes it as usual (the plant's mode
  logic). A push towards the trolley reels the rope in at that speed, where a real rope
  would go slack (the model has no slack rope): keep pushes across the rope, as a push on a
  hanging load mostly is (a horizontal push on a rope swung by theta has a part
  ``sin(theta) |dv|`` along it).

The plant applies each push in an unrestricted update event at ``T`` exactly
(``StickSlipCranePlant``, ``pushes``), and re-resolves the stick/slip modes there.
"""

# No ``from __future__ import annotations``: Push is a field of SimulationOptions, whose YAML
# loader reads the field types.

import math
import typing
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ..errors import UserInputError


def _timed_vector_problem(time: float, values: Sequence[float], whose: str, what: str, kind: str) -> str | None:
    """What is wrong with a disturbance at ``time`` [s] carrying three ``values`` (None: nothing)."""
    if not (math.isfinite(time) and time >= 0.0):
        return f"{whose} time must be a finite time >= 0 s, got {time}"
    if len(values) != 3 or not all(math.isfinite(float(v)) for v in values):
        return f"{whose} {what} must be three finite {kind}, got {list(values)}"
    return None


@dataclass
class Push:
    """A push on the payload: an instantaneous change of its velocity (``simulate --push``;
    in YAML ``{time: 1.5, velocity: [0.1, 0, 0]}``).

    Attributes:
        time: When [s] (simulated time, >= 0).
        velocity: The change of the payload's velocity (x, y, z) [m/s].

    Raises:
        ValueError: a negative or non-finite time, or not three finite velocity components.
    """

    time: float = 0.0
    velocity: typing.List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        self.velocity = [float(v) for v in self.velocity]
        problem = self.problem()
        if problem:
            raise ValueError(problem)

    def problem(self) -> str | None:
        """What is wrong with this push (None: nothing)."""
        return _timed_vector_problem(self.time, self.velocity, "a push's", "velocity", "numbers (m/s)")


@dataclass
class GoalMove:
    """The operator moves the goal (``simulate --new-goal``; in YAML ``{time: 2.0, goal: [0.4,
    0.3, -0.5]}``): from ``time`` on the replans plan to rest at ``goal``, and the run's goal
    metrics (final error, settling) use it.

    Attributes:
        time: When [s] (simulated time, >= 0).
        goal: The new goal, the payload's position at rest (x, y, z) [m].

    Raises:
        ValueError: a negative or non-finite time, or not three finite coordinates.
    """

    time: float = 0.0
    goal: typing.List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        self.goal = [float(v) for v in self.goal]
        problem = self.problem()
        if problem:
            raise ValueError(problem)

    def problem(self) -> str | None:
        """What is wrong with this goal move (None: nothing)."""
        return _timed_vector_problem(self.time, self.goal, "the new goal's", "position", "coordinates (m)")


def parse_goal_move(text: str, field: str = "--new-goal") -> GoalMove:
    """``T:X:Y:Z`` as a :class:`GoalMove`, else a :class:`UserInputError` naming ``field``."""
    parts = str(text).split(":")
    try:
        if len(parts) != 4:
            raise ValueError
        values = [float(v) for v in parts]
    except ValueError:
        raise UserInputError(f"must be T:X:Y:Z (the time in s and the new goal in m, e.g. 2.0:0.4:0.3:-0.5), "
                             f"got {text!r}", field=field) from None
    if not all(math.isfinite(v) for v in values) or values[0] < 0.0:
        raise UserInputError(f"must be a time >= 0 s and three finite coordinates, got {text!r}", field=field)
    return GoalMove(values[0], values[1:])


def parse_push(text: str, field: str = "--push") -> Push:
    """``T:VX:VY[:VZ]`` (s, m/s; VZ defaults to 0) as a :class:`Push`; a bad text raises
    :class:`UserInputError` naming ``field`` and the problem."""
    parts = str(text).split(":")
    if len(parts) not in (3, 4):
        raise UserInputError(f"expected T:VX:VY or T:VX:VY:VZ (time in s, velocity change in m/s), got {text!r}",
                             field=field)
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UserInputError(f"expected numbers in T:VX:VY[:VZ], got {text!r}", field=field) from None
    if not all(math.isfinite(v) for v in values):
        raise UserInputError(f"expected finite numbers, got {text!r}", field=field)
    if values[0] < 0.0:
        raise UserInputError(f"the time must be >= 0 s, got {values[0]:g} in {text!r}", field=field)
    return Push(values[0], values[1:] + [0.0] * (4 - len(values)))


def check_push_times(pushes: Iterable[Push], end_time: float, field: str = "--push") -> None:
    """:class:`UserInputError` for a push after the end of the run (``end_time`` [s])."""
    for push in pushes:
        if push.time > end_time:
            raise UserInputError(f"the push at {push.time:g} s comes after the end of the run "
                                 f"({end_time:g} s: the plan's end plus the settling time)", field=field)


def merged_pushes(pushes: Iterable[Push]) -> list[tuple[float, np.ndarray]]:
    """(time, summed velocity change) per distinct push time, in time order."""
    out: dict[float, np.ndarray] = {}
    for push in pushes:
        out[float(push.time)] = out.get(float(push.time), np.zeros(3)) + np.asarray(push.velocity, float)
    return sorted(out.items())


def pushed_state(state: Sequence[float], velocity_change: Sequence[float]) -> np.ndarray:
    """The 10-state right after the payload's velocity changed by ``velocity_change`` [m/s]:
    L', alpha' and beta' change (see the module docstring), everything else is kept."""
    x = np.array(state, dtype=float)
    dv = np.asarray(velocity_change, dtype=float)
    L, a, b = x[4], x[6], x[8]
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    if L <= 0.0 or abs(sa) < 1e-9:
        raise ValueError(f"cannot push a payload on a rope of length {L:g} m at alpha {a:g} rad "
                         "(the swing angles are singular there)")
    u = np.array([sa * sb, ca, -sa * cb])
    e_a = np.array([ca * sb, -sa, -ca * cb])
    e_b = np.array([cb, 0.0, sb])
    x[5] += float(u @ dv)
    x[7] += float(e_a @ dv) / L
    x[9] += float(e_b @ dv) / (L * sa)
    return x
