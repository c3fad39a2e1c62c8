"""Study axes: ``--vary AXIS=V1,V2,...`` and the scenario variants they make.

A *variant* is one point of the cartesian product of the given axes: a scenario copy with
some fields changed (``force_scale``, ``safety_margin``, ``mass_payload``,
``snap_weight``) and/or a planning setting (``friction_uncertainty``, which changes the
plans, not the crane). Each variant has a stable, readable folder name built from its
values (``force_scale_1.25``, ``force_scale_2__safety_margin_0.02``), so running the same
study again finds the same folders.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

from ..errors import ScenarioError, UserInputError
from ..planning.precheck import MAX_FRICTION_UNCERTAINTY
from ..scenario import Scenario, scenario_from_text, scenario_to_text

BASE_VARIANT = "base"  # the name of the only variant of a study without --vary


def _scale_forces(s: Scenario, k: float) -> None:
    """Widen every actuator range about its holding force by ``k``: F_x, F_y limits times k;
    hoist [h - k (h - lo), h + k (hi - h)] with h = -m_p g."""
    lim = s.limits
    lim.force_x = [k * v for v in lim.force_x]
    lim.force_y = [k * v for v in lim.force_y]
    h = -s.crane.mass_payload * s.crane.gravity
    lo, hi = lim.force_hoist
    lim.force_hoist = [h - k * (h - lo), h + k * (hi - h)]


def _set(path: str) -> Callable[[Scenario, float], None]:
    section, name = path.split(".")

    def apply(s: Scenario, value: float) -> None:
        setattr(getattr(s, section), name, float(value))
    return apply


@dataclass(frozen=True)
class Axis:
    name: str
    meaning: str  # one line for --help and the docs
    minimum: float  # smallest allowed value
    strict: bool  # minimum excluded
    apply: Callable[[Scenario, float], None] | None  # None: a planning setting, not a field
    order: int  # application order (mass before force_scale: h depends on m_p)
    maximum: float = math.inf  # exclusive upper bound


AXES: dict[str, Axis] = {a.name: a for a in (
    Axis("mass_payload", "payload mass m_p [kg] (crane.mass_payload)", 0.0, True,
         _set("crane.mass_payload"), 0),
    Axis("force_scale", "every actuator range widened about its holding force by this factor",
         0.0, True, _scale_forces, 1),
    Axis("safety_margin", "obstacle clearance epsilon [m] (planner.safety_margin)", 0.0, False,
         _set("planner.safety_margin"), 2),
    Axis("snap_weight", "snap weight lambda [s^7/m^2] (planner.snap_weight)", 0.0, False,
         _set("planner.snap_weight"), 3),
    Axis("friction_uncertainty", "planned-for dry-friction band P (plan --friction-uncertainty)",
         0.0, False, None, 4, maximum=MAX_FRICTION_UNCERTAINTY),
)}


def format_value(value: float) -> str:
    """A value as it appears in folder names and tables: shortest exact-enough form."""
    return f"{value:g}"


def parse_vary(items: list[str] | None) -> list[tuple[str, list[float]]]:
    """``["force_scale=1,1.5", ...]`` -> ``[("force_scale", [1.0, 1.5]), ...]`` (validated)."""
    axes: list[tuple[str, list[float]]] = []
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not values.strip():
            raise UserInputError(f"expected AXIS=V1,V2,..., got {item!r}", field="--vary")
        if name not in AXES:
            raise UserInputError(f"unknown axis '{name}' (axes: {', '.join(sorted(AXES))})", field="--vary")
        if name in (n for n, _ in axes):
            raise UserInputError(f"axis '{name}' is given twice", field="--vary")
        axis = AXES[name]
        parsed: list[float] = []
        for text in values.split(","):
            try:
                v = float(text)
            except ValueError:
                raise UserInputError(f"{name}: {text.strip()!r} is not a number", field="--vary") from None
            low_ok = v > axis.minimum if axis.strict else v >= axis.minimum
            if not (math.isfinite(v) and low_ok and v < axis.maximum):
                bound = f"{'>' if axis.strict else '>='} {axis.minimum:g}"
                if math.isfinite(axis.maximum):
                    bound += f" and < {axis.maximum:g}"
                raise UserInputError(f"{name}: values must be {bound}, got {text.strip()}", field="--vary")
            if format_value(v) in (format_value(p) for p in parsed):
                raise UserInputError(f"{name}: value {format_value(v)} is given twice", field="--vary")
            parsed.append(v)
        axes.append((name, parsed))
    return axes


@dataclass
class Variant:
    """One scenario at one point of the axes: its folder, its scenario and planning setting."""

    scenario_key: str  # the scenario's folder name (unique in the study)
    name: str  # the variant's folder name, or BASE_VARIANT
    values: dict[str, float]  # axis -> value (empty for the base variant)
    scenario: Scenario
    friction_uncertainty: float  # P the plans are made for
    folder: str = ""  # relative to the study folder
    extras: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The name progress lines use: the folder, or the scenario's name when the results go
        straight into the output folder (``drake-crane run``)."""
        return self.folder if self.folder not in ("", ".") else (self.scenario.name or self.scenario_key)

    @property
    def axis_label(self) -> str:
        return ";".join(self.values) if self.values else ""

    @property
    def value_label(self) -> str:
        return ";".join(format_value(v) for v in self.values.values()) if self.values else ""


def variant_name(values: dict[str, float]) -> str:
    if not values:
        return BASE_VARIANT
    return "__".join(f"{n}_{format_value(v)}" for n, v in values.items())


def make_variants(scenario: Scenario, scenario_key: str, axes: list[tuple[str, list[float]]],
                  friction_uncertainty: float) -> list[Variant]:
    """Every point of the cartesian product of ``axes`` for ``scenario`` (validated)."""
    names = [n for n, _ in axes]
    out = []
    for combo in itertools.product(*[vals for _, vals in axes]):
        values = dict(zip(names, combo))
        s = copy.deepcopy(scenario)
        for name in sorted(values, key=lambda n: AXES[n].order):
            if AXES[name].apply is not None:
                AXES[name].apply(s, values[name])
        name = variant_name(values)
        text = scenario_to_text(s)
        try:
            s = scenario_from_text(text, source=f"{scenario_key}/{name}")
        except ScenarioError as e:  # e.g. a payload the hoist range cannot hold
            raise UserInputError(f"variant {name} of scenario {scenario_key}: {e}", field="--vary") from None
        p = values.get("friction_uncertainty", friction_uncertainty)
        folder = scenario_key if not values else f"{scenario_key}/{name}"
        out.append(Variant(scenario_key, name, values, s, float(p), folder))
    return out
