"""The simulator's options as one object: :class:`SimulationOptions`.

Built once (``drake-crane simulate`` builds it from its arguments, a script from keywords or
YAML) and carried whole to :func:`~.results.simulate_plan`, the diagram builder
(:func:`~.closed_loop.build_closed_loop`) and the runner. Loaded from YAML as Drake loads its
``SimulatorConfig`` (``yaml_load_typed``; :func:`load_simulation_options`). Every value is
checked in one place (:meth:`SimulationOptions.validate`); a bad one raises
:class:`~drake_crane.errors.OptionError` naming the field.

Two fields left unset (None) take their value from the run's replanner
(:meth:`SimulationOptions.resolved`, through the optional attributes of
:class:`~.replanning.Replan`): the settling time and the sway damping. So a retimed run is
set up in one place, the same from Python, the command line and the study.
"""

# No ``from __future__ import annotations``: Drake's YAML loader reads the field types.

import dataclasses
import math
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from ..errors import OptionError, replace_fields
from .disturbances import GoalMove, Push
from .feedforward import FEEDFORWARD_MODES
from .settling import DEFAULT_SETTLE_TOL
from .sway_damping import RETIME_GAIN
from .uncertainty import MAX_VARIATION

if TYPE_CHECKING:
    from .replanning import Replan

SETTLE = 3.0  #: The settling time after the plan's end [s] of a run that sets none.
ACCURACY = 1e-4  # the integrator's target accuracy (relative)
WITNESS_ISOLATION = 1e-5  # mode switches isolated to this [s]
MAX_STEP = 0.02  # [s]
SAMPLE_PERIOD = 0.01  # output sampling after the plan (and at most 1.25x this during it) [s]


@dataclass
class SimulationOptions:
    """How :func:`~.results.simulate_plan` runs a plan (docs/SIMULATION.md explains each).

    Attributes:
        settle: Simulated time after the plan's end [s] (None: :data:`SETTLE`, plus the
            replanner's ``longest_extension`` if it has one: the slowest move it may make
            still gets its settling time).
        accuracy: The integrator's target accuracy (relative).
        max_step: The integrator's largest step [s].
        witness_isolation: Mode switches (stick, slip) are isolated to this [s].
        sample_period: Period of the logged samples after the plan's end [s].
        switch_forecast: Stop short of predicted mode switches (fewer integrator steps, the
            same isolation).
        realtime_rate: Pace the run to this multiple of real time (0: as fast as possible).
        exact_rope_reaction: The exact rope reaction ``P - J_l L''`` in the plant and the
            feedforward (docs/PAPER_NOTES.md; None: as the plan was made).
        friction_variation: The simulated dry friction differs from the scenario's by up to this
            fraction at every position (seeded smooth random profiles, 0..1.5) ...
        seed: ... with this seed.
        rest_hold: Hold each axis's integrator within this error band [m] after the plan's end
            (None: the paper's PI).
        payload_mass: The simulated crane carries this payload [kg] (None: the scenario's
            ``mass_payload``) ...
        feedforward: ... with the feedforward ``"lift"`` (recomputed for that mass, the default)
            or ``"plan"`` (the plan's own: the operator does not know the load).
        settle_tol: Settling in crane terms: the half-width [m] of the band around the goal
            that the payload, and its swing, must stay in to the end of the run (metrics
            ``settling``, the verdict).
        gains_source: Where the gains came from, recorded in the simulation file (None: said
            from the gains).
        pushes: Pushes on the payload (:class:`~.disturbances.Push`).
        replan_hz: Replan at this rate [1/s] (None: no replanning) ...
        replan_budget: ... counting a replan over this CPU time [s] as a miss (None: one period).
        new_goal: The operator moves the goal during the run (:class:`~.disturbances.GoalMove`;
            needs ``replan_hz``): the replans plan to it, the goal metrics use it.
        sway_damping: Shift the trolleys' references against the payload's sway with this
            gain [s] (:class:`~.sway_damping.SwayDamping`; 0: off, the paper's loop; None:
            off, unless the replanner ``wants_sway_damping``, then
            :data:`~.sway_damping.RETIME_GAIN`).

    Every value is checked on construction (:meth:`validate`); the unset ones are filled in
    for a run by :meth:`resolved`.
    """

    settle: typing.Optional[float] = None
    accuracy: float = ACCURACY
    max_step: float = MAX_STEP
    witness_isolation: float = WITNESS_ISOLATION
    sample_period: float = SAMPLE_PERIOD
    switch_forecast: bool = True
    realtime_rate: float = 0.0
    exact_rope_reaction: typing.Optional[bool] = None
    friction_variation: float = 0.0
    seed: int = 0
    rest_hold: typing.Optional[float] = None
    payload_mass: typing.Optional[float] = None
    feedforward: typing.Optional[str] = None
    settle_tol: float = DEFAULT_SETTLE_TOL
    gains_source: typing.Optional[str] = None
    # Pushes on the payload: instantaneous changes of its velocity (disturbances.py).
    pushes: typing.List[Push] = dataclasses.field(default_factory=list)
    # Replanning in the loop at this rate [1/s] (None: off; the replanner is simulate_plan's
    # ``replan`` callable, replanning.py), and the CPU time per replan [s] beyond which a
    # replan counts as a miss (None: one period; counted, not enforced).
    replan_hz: typing.Optional[float] = None
    replan_budget: typing.Optional[float] = None
    # The operator moves the goal during the run (replanning only; disturbances.GoalMove).
    new_goal: typing.Optional[GoalMove] = None
    sway_damping: typing.Optional[float] = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> "SimulationOptions":
        """Itself, if every value is in range; else :class:`~drake_crane.errors.OptionError` naming the field."""
        p = _number(self.friction_variation)
        if not (math.isfinite(p) and 0.0 <= p <= MAX_VARIATION):
            raise OptionError("friction_variation", f"must be between 0 and {MAX_VARIATION} (a fraction of the "
                                                    f"nominal dry friction), got {self.friction_variation}")
        if self.rest_hold is not None and not (_number(self.rest_hold) > 0.0 and math.isfinite(_number(self.rest_hold))):
            raise OptionError("rest_hold", f"must be a positive distance in metres, got {self.rest_hold}")
        if self.payload_mass is not None and not (_number(self.payload_mass) > 0.0
                                                  and math.isfinite(_number(self.payload_mass))):
            raise OptionError("payload_mass", f"must be a positive payload mass in kg, got {self.payload_mass}")
        if self.feedforward not in (None, *FEEDFORWARD_MODES):
            raise OptionError("feedforward", f"must be one of {', '.join(FEEDFORWARD_MODES)}, "
                                             f"got {self.feedforward!r}")
        for name in ("accuracy", "max_step", "witness_isolation", "sample_period", "settle_tol"):
            value = _number(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise OptionError(name, f"must be a positive number, got {getattr(self, name)}")
        for name in ("settle", "realtime_rate"):
            if name == "settle" and self.settle is None:  # unset: resolved() fills it in
                continue
            value = _number(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise OptionError(name, f"must be a number >= 0, got {getattr(self, name)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise OptionError("seed", f"must be a non-negative integer, got {self.seed!r}")
        for push in self.pushes:
            problem = push.problem() if isinstance(push, Push) else f"must be Push entries, got {push!r}"
            if problem:
                raise OptionError("pushes", problem)
        for name, what in (("replan_hz", "a positive rate in Hz"), ("replan_budget", "a positive time in s")):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(_number(value)) and _number(value) > 0.0):
                raise OptionError(name, f"must be {what}, got {value}")
        if self.sway_damping is not None and not (math.isfinite(_number(self.sway_damping))
                                                  and _number(self.sway_damping) >= 0.0):
            raise OptionError("sway_damping", f"must be a gain in seconds >= 0 (0: off), got {self.sway_damping}")
        if self.new_goal is not None:
            problem = (self.new_goal.problem() if isinstance(self.new_goal, GoalMove)
                       else f"must be a GoalMove, got {self.new_goal!r}")
            if problem is None and self.replan_hz is None:
                problem = "needs replanning (replan_hz): only a replanner can follow a moved goal"
            if problem:
                raise OptionError("new_goal", problem)
        return self

    def resolved(self, replan: "Replan | None" = None) -> "SimulationOptions":
        """The options a run with the replan callable ``replan`` (None: none) uses: ``settle``
        and ``sway_damping``, if unset (None), from the replanner's optional attributes
        (:class:`~.replanning.Replan`): ``settle`` :data:`SETTLE` plus its
        ``longest_extension`` [s], ``sway_damping`` :data:`~.sway_damping.RETIME_GAIN` if it
        ``wants_sway_damping``. Values the caller set are kept (``sway_damping=0``: off)."""
        changes = {}
        if self.settle is None:
            extension = getattr(replan, "longest_extension", None)
            changes["settle"] = SETTLE if extension is None else SETTLE + float(extension)
        if self.sway_damping is None and bool(getattr(replan, "wants_sway_damping", False)):
            changes["sway_damping"] = RETIME_GAIN
        return self.replace(**changes)

    def replace(self, **changes) -> "SimulationOptions":
        """A copy with ``changes``; ``TypeError`` naming an unknown field."""
        return replace_fields(self, changes, "simulation")


def load_simulation_options(path: "str | Path | None" = None, *, data: str | None = None) -> SimulationOptions:
    """SimulationOptions from a YAML file (or the YAML text ``data``); absent fields keep their
    defaults. Every value is checked (:meth:`SimulationOptions.validate`)."""
    if data is None:
        data = Path(path).read_text()
    return yaml_load_typed(schema=SimulationOptions, data=data, defaults=SimulationOptions()).validate()


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")
