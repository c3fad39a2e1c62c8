"""The planner's options as one object: :class:`PlannerOptions` (with its :class:`StageTuning`).

Built once (``drake-crane plan`` builds it from its arguments, a script from keywords or YAML)
and carried whole to the stages of :func:`~.planner.plan_trajectory`. Loaded from and written
to YAML as Drake loads its ``SimulatorConfig`` (``yaml_load_typed`` / ``yaml_dump_typed``)::

    options = load_planner_options("planner.yaml")   # fields it lacks keep their defaults
    text = yaml_dump_typed(PlannerOptions(friction_uncertainty=0.3))

Every value is checked in one place (:meth:`PlannerOptions.validate`, and against a scenario
in :meth:`PlannerOptions.check_for`); a bad one raises :class:`~drake_crane.errors.OptionError`
naming the field.
"""

# No ``from __future__ import annotations``: Drake's YAML loader reads the field types.

import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from ..dynamics import STATE_SIZE
from ..errors import OptionError, replace_fields
from ..friction import DEFAULT_V_EPS
from ..scenario import Scenario
from .mass_range import check_payload_mass
from .mesh import MAX_INTERVALS
from .precheck import MAX_FRICTION_UNCERTAINTY

SOLVERS = ("ipopt-mumps", "ipopt", "snopt")
# IPOPT through its C interface with MUMPS, dual warm starts and the exact Hessian in the fine
# stages (:mod:`.ipopt_c`); without its library the planner says so and uses "ipopt".
DEFAULT_SOLVER = "ipopt-mumps"

# Scales of the decision variables by derivative order (position, velocity, acceleration,
# jerk, snap), in m, m/s, ..., measured on the shared scenarios' optima.
DEFAULT_SCALES = np.array([0.3, 0.3, 1.0, 2.0, 30.0])

IpoptValue = typing.Union[int, float, str]  # an IPOPT option's value


@dataclass
class StageTuning:
    """How the stages of a plan are run (docs/PLANNING.md gives the measurements behind each)."""

    # Iteration limit of the cold first stage (an ``ipopt_options`` ``max_iter`` overrides it):
    # a stop there at a feasible iterate still starts the warm stages.
    cold_max_iter: int = 400
    # A payload-mass range's cold stage: variables scaled so that the guess's largest
    # velocity, acceleration, jerk and snap are these (a nominal CM cold start's), stopped at
    # its first acceptable point, within ``range_cold_max_iter`` iterations; if that does not
    # converge, the cold stage runs as a nominal plan's.
    range_cold_targets: list[float] = field(default_factory=lambda: [1.25, 1.5, 4.3, 3.3])
    range_cold_max_iter: int = 250
    # The cold stage's mesh covers ``*_mesh_ratio`` x the guess's duration; the coarse levels
    # are multiples of dt. A range's guess is timed by its slowest hoist speeds, so T shrinks
    # less: its cold stage runs over the guess's own duration, at a coarser level first.
    nominal_mesh_ratio: float = 0.5
    nominal_levels: list[int] = field(default_factory=lambda: [8, 4, 2])
    range_mesh_ratio: float = 1.0
    range_levels: list[int] = field(default_factory=lambda: [16, 8, 4, 2])
    # A long plan's warm coarse levels less than this factor coarser than its knots are skipped.
    level_over_fine: float = 1.25
    # Keyword arguments of :func:`~.mesh.screen_rows` for the screened stages (empty: its defaults).
    screening: dict[str, typing.Union[int, float]] = field(default_factory=dict)
    # Whether the warm stages of the MUMPS path start from the previous stage's multipliers.
    dual_start: bool = True
    # Whether the dual-started fine stages use IPOPT's exact-Hessian Newton method instead of
    # L-BFGS (convexified on band and range plans).
    exact_hessian: bool = True
    # [m] the NLP's clearance rows cover the obstacles whose bounds come this near the rope
    # along the guess (the dense re-check covers all; see :mod:`.nearby`).
    obstacle_reach: float = 0.15

    def validate(self) -> "StageTuning":
        """Itself, if every value is in range; else :class:`~drake_crane.errors.OptionError` naming the field."""
        _positive_int(self.cold_max_iter, "tuning.cold_max_iter")
        _positive_int(self.range_cold_max_iter, "tuning.range_cold_max_iter")
        _positives(self.range_cold_targets, "tuning.range_cold_targets", 4)
        for name in ("nominal_mesh_ratio", "range_mesh_ratio", "level_over_fine", "obstacle_reach"):
            _positives([getattr(self, name)], f"tuning.{name}", 1)
        for name in ("nominal_levels", "range_levels"):
            _levels(getattr(self, name), f"tuning.{name}")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0 for v in self.screening.values()):
            raise OptionError("tuning.screening", f"must be numbers >= 0, got {self.screening!r}")
        return self


@dataclass
class PlannerOptions:
    """Everything :func:`~.planner.plan_trajectory` plans with besides the scenario and the model.

    Attributes:
        solver: ``"ipopt-mumps"`` (IPOPT's C interface with MUMPS and dual warm starts; without
            its library the planner says so and uses ``"ipopt"``), ``"ipopt"`` (Drake's
            ``IpoptSolver`` with SPRAL) or ``"snopt"``; the plan records which ran.
        ipopt_options: IPOPT options on top of the planner's, for every stage (for example
            ``{"max_iter": 200}``).
        coarse_options: IPOPT options for the warm coarse stages only, on top of the above.
        v_eps: Smoothing velocity of the friction model's sign, ``tanh(v / v_eps)`` [m/s].
        mesh_ratio: The cold stage's mesh covers this multiple of the guess's duration (None:
            the tuning's nominal or payload-mass-range value).
        coarse_levels: The coarse levels' knot spacings as multiples of dt (None: the tuning's).
        remesh_tolerance: The fine solve is re-meshed while its knot spacing is more than this
            fraction from dt ...
        max_remesh: ... at most this many times.
        scales: Scales of the decision variables by derivative order: position [m], velocity
            [m/s], acceleration [m/s^2], jerk [m/s^3], snap [m/s^4].
        screen: Keep only the near-active path rows in the fine solve.
        coarse_screen: The same in the warm coarse stages.
        max_intervals: A plan longer than ``max_intervals`` x dt is planned, and re-checked, on
            knots T / ``max_intervals`` apart (a *long* plan).
        force_headroom: Every actuator-force limit tightened by this much [N], leaving control
            authority to the feedback; below half of the narrowest force range.
        friction_uncertainty: Robust to any dry friction within +-P of the model's, pointwise,
            per axis and direction (0 <= P < 1.5; 0: nominal).
        payload_mass: Plan for every payload mass in ``[lo, hi]`` [kg], which must contain the
            scenario's ``mass_payload`` (None: that mass only).
        tuning: How the stages are run (:class:`StageTuning`).

    Every value is checked on construction (:meth:`validate`); docs/PLANNING.md explains what
    each does.
    """

    solver: str = DEFAULT_SOLVER
    ipopt_options: dict[str, IpoptValue] = field(default_factory=dict)
    coarse_options: dict[str, IpoptValue] = field(default_factory=dict)
    v_eps: float = DEFAULT_V_EPS
    mesh_ratio: typing.Optional[float] = None
    coarse_levels: typing.Optional[list[int]] = None
    remesh_tolerance: float = 0.08
    max_remesh: int = 3
    scales: list[float] = field(default_factory=lambda: DEFAULT_SCALES.tolist())
    screen: bool = True
    coarse_screen: bool = True
    max_intervals: int = MAX_INTERVALS
    force_headroom: float = 0.0
    friction_uncertainty: float = 0.0
    payload_mass: typing.Optional[list[float]] = None
    # Plan from this crane state instead of rest at the scenario's start: the 10 values
    # [x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta, beta'] [m, m/s, rad, rad/s]
    # (docs/FORMAT.md); the rope tension and its rate at t = 0 are the planner's to choose.
    initial_state: typing.Optional[list[float]] = None
    tuning: StageTuning = field(default_factory=StageTuning)

    def __post_init__(self):
        self.validate()

    def validate(self) -> "PlannerOptions":
        """Itself, if every value is in range (values normalized: lists of floats, ...); else
        :class:`~drake_crane.errors.OptionError` naming the field. The checks that need the scenario are in
        :meth:`check_for`."""
        if self.solver not in SOLVERS:
            raise OptionError("solver", f"must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if not (isinstance(self.max_intervals, (int, np.integer)) and self.max_intervals >= 8):
            raise OptionError("max_intervals", f"must be an integer >= 8, got {self.max_intervals!r}")
        P = self.friction_uncertainty
        try:
            P = float(P)
        except (TypeError, ValueError):
            P = float("nan")
        if not math.isfinite(P) or not 0.0 <= P < MAX_FRICTION_UNCERTAINTY:
            raise OptionError("friction_uncertainty",
                              f"must be a fraction of the model's dry friction in [0, {MAX_FRICTION_UNCERTAINTY:g}) "
                              f"(e.g. 0.3 for +-30 %), got {self.friction_uncertainty}")
        self.friction_uncertainty = P
        self.ipopt_options = _ipopt_options(self.ipopt_options, "ipopt_options")
        self.coarse_options = _ipopt_options(self.coarse_options, "coarse_options")
        _positives([self.v_eps], "v_eps", 1)
        if self.mesh_ratio is not None:
            _positives([self.mesh_ratio], "mesh_ratio", 1)
        if self.coarse_levels is not None:
            self.coarse_levels = _levels(self.coarse_levels, "coarse_levels")
        if not (math.isfinite(self.remesh_tolerance) and self.remesh_tolerance >= 0.0):
            raise OptionError("remesh_tolerance", f"must be a fraction >= 0, got {self.remesh_tolerance}")
        if not (isinstance(self.max_remesh, (int, np.integer)) and self.max_remesh >= 0):
            raise OptionError("max_remesh", f"must be an integer >= 0, got {self.max_remesh!r}")
        self.scales = _positives(self.scales, "scales", 5)
        if self.payload_mass is not None:
            try:
                self.payload_mass = [float(m) for m in self.payload_mass]
            except (TypeError, ValueError):
                raise OptionError("payload_mass", f"must be a pair [lo, hi] of masses in kg, "
                                                  f"got {self.payload_mass!r}") from None
        if self.initial_state is not None:
            try:
                state = [float(v) for v in np.asarray(self.initial_state, dtype=object).reshape(-1)]
            except (TypeError, ValueError):
                state = []
            if len(state) != STATE_SIZE or not all(math.isfinite(v) for v in state):
                raise OptionError("initial_state", f"must be {STATE_SIZE} finite numbers (the crane state), "
                                                   f"got {self.initial_state!r}")
            self.initial_state = state
        self.tuning.validate()
        return self

    def check_for(self, scenario: Scenario) -> "PlannerOptions":
        """Itself, checked against ``scenario``: the force headroom leaves force to plan with
        and the payload-mass range contains the scenario's mass_payload; else
        :class:`~drake_crane.errors.OptionError`."""
        headroom = self.force_headroom
        lim = scenario.limits
        narrowest = min(hi - lo for lo, hi in (lim.force_x, lim.force_y, lim.force_hoist))
        try:
            value = float(headroom)
        except (TypeError, ValueError):
            value = float("nan")
        if not math.isfinite(value) or value < 0.0 or value >= 0.5 * narrowest:
            raise OptionError("force_headroom", f"must be a number of newtons >= 0 and below half of the "
                                                f"narrowest force range ({0.5 * narrowest:g} N here), got {headroom}")
        try:
            check_payload_mass(scenario, self.payload_mass)
        except ValueError as e:
            raise OptionError("payload_mass", str(e)) from None
        return self

    def replace(self, **changes) -> "PlannerOptions":
        """A copy with ``changes`` (field names), checked; ``TypeError`` naming an unknown field."""
        return replace_fields(self, changes, "planner")

    @property
    def stages(self) -> tuple[float, tuple[int, ...]]:
        """(mesh_ratio, coarse_levels) of the plan's stages: the given ones, else the tuning's for
        a nominal plan or a payload-mass range."""
        t = self.tuning
        ratio, levels = ((t.range_mesh_ratio, t.range_levels) if self.payload_mass is not None
                         else (t.nominal_mesh_ratio, t.nominal_levels))
        return (float(ratio if self.mesh_ratio is None else self.mesh_ratio),
                tuple(levels if self.coarse_levels is None else self.coarse_levels))


def load_planner_options(path: "str | Path | None" = None, *, data: str | None = None) -> PlannerOptions:
    """PlannerOptions from a YAML file (or the YAML text ``data``); absent fields keep their
    defaults. Every value is checked (:meth:`PlannerOptions.validate`)."""
    if data is None:
        data = Path(path).read_text()
    options = yaml_load_typed(schema=PlannerOptions, data=data, defaults=PlannerOptions())
    return options.validate()


def _ipopt_options(options, name: str) -> dict:
    """IPOPT options as a dict, numbers given as text (YAML reads 1e-8 as text) as floats;
    ``max_iter`` a positive integer."""
    out = {}
    for key, value in dict(options or {}).items():
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                pass
        out[str(key)] = value
    if "max_iter" in out:
        _positive_int(out["max_iter"], f"{name}.max_iter")
    return out


def _positive_int(value, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise OptionError(name, f"must be a positive integer, got {value}")


def _positives(values, name: str, count: int | None) -> list[float]:
    """``values`` as floats, each finite and > 0 (``count`` of them, if given)."""
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise OptionError(name, f"must be positive numbers, got {values!r}") from None
    if count is not None and len(out) != count:
        raise OptionError(name, f"must be {count} positive number(s), got {values!r}")
    if not all(math.isfinite(v) and v > 0.0 for v in out):
        raise OptionError(name, f"must be positive numbers, got {values!r}")
    return out


def _levels(levels, name: str) -> list[int]:
    """Coarse levels: positive integers (multiples of dt)."""
    try:
        out = [int(k) for k in levels]
    except (TypeError, ValueError):
        out = []
    if list(levels) != out or not all(k >= 1 for k in out):
        raise OptionError(name, f"must be positive integers (multiples of dt), got {levels!r}")
    return out
