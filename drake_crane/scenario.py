"""Scenario dataclasses (FORMAT.md) and their loading with ``pydrake.common.yaml``: the
structure checks here (unknown, missing and mistyped fields), the physical checks in
``scenario_checks.py`` (:func:`validate`).

A scenario is a crane (masses, inertias, friction), its limits, a rest-to-rest task
(start and goal payload positions) among obstacles (one shape module each, registered in
:mod:`drake_crane.shapes`: boxes, vertical cylinders), and planner settings. Units are SI: m, s, kg, N.
"""



import dataclasses
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml as pyyaml
from pydrake.common.yaml import yaml_load_typed

from .errors import ScenarioError
from .polynomial import polynomial  # noqa: F401  (re-exported: scenario.polynomial)
from .scenario_checks import validate
from .shapes import SHAPES, Box, Cylinder, from_entry  # noqa: F401  (re-exported: scenario.Box, .Cylinder)

NAN = float("nan")


class _StrictLoader(getattr(pyyaml, "CSafeLoader", pyyaml.SafeLoader)):
    """PyYAML's safe loader (libyaml's parser where installed: a cell of thousands of
    obstacles), but a key given twice in one mapping is an error (PyYAML and
    ``yaml_load_typed`` silently keep the last value)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise pyyaml.constructor.ConstructorError(
                    None, None, f"key '{key}' is given twice (first at line {seen[key] + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


@dataclass
class AxisFriction:
    """Friction of a travel axis (X or Y): direction-dependent viscous and dry parts."""

    viscous_pos: float = NAN  # D+ [N s/m], used for v > 0
    viscous_neg: float = NAN  # D- [N s/m], used for v < 0
    dry_pos: list[float] = field(default_factory=list)  # C+(pos) coefficients c0..c4 [N]
    dry_neg: list[float] = field(default_factory=list)  # C-(pos) coefficients c0..c4 [N]


@dataclass
class HoistFriction:
    """Friction of the hoist: constant viscous and dry coefficients."""

    viscous: float = NAN  # D_l [N s/m]
    dry: float = NAN  # C_l [N]


@dataclass
class Friction:
    x: AxisFriction = field(default_factory=AxisFriction)
    y: AxisFriction = field(default_factory=AxisFriction)
    hoist: HoistFriction = field(default_factory=HoistFriction)


@dataclass
class Crane:
    """Physical parameters of the crane (paper, Section II)."""

    gravity: float = NAN  # g [m/s^2]
    mass_rail: float = NAN  # m_r [kg]
    mass_trolley: float = NAN  # m_t [kg]
    mass_payload: float = NAN  # m_p [kg]
    inertia_x: float = NAN  # J_x [kg]
    inertia_y: float = NAN  # J_y [kg]
    inertia_hoist: float = NAN  # J_l [kg]
    friction: Friction = field(default_factory=Friction)

    @property
    def mass_x(self) -> float:
        """Effective mass moved by F_x, J_x + m_t + m_r [kg]."""
        return self.inertia_x + self.mass_trolley + self.mass_rail

    @property
    def mass_y(self) -> float:
        """Effective mass moved by F_y, J_y + m_t [kg]."""
        return self.inertia_y + self.mass_trolley


@dataclass
class Limits:
    trolley_x: list[float] = field(default_factory=list)  # [min, max] x_t [m]
    trolley_y: list[float] = field(default_factory=list)  # [min, max] y_t [m]
    rope_length: list[float] = field(default_factory=list)  # [min, max] L [m]
    force_x: list[float] = field(default_factory=list)  # [min, max] F_x [N]
    force_y: list[float] = field(default_factory=list)  # [min, max] F_y [N]
    force_hoist: list[float] = field(default_factory=list)  # [min, max] F_l [N]
    # Optional: where the payload may go, e.g. a real cell's walls (None: no bound on that axis).
    payload_x: list[float] | None = None  # [min, max] x_p [m]
    payload_y: list[float] | None = None  # [min, max] y_p [m]
    payload_z: list[float] | None = None  # [min, max] z_p [m]

    def force_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) actuator-force bounds [F_x, F_y, F_l] [N]."""
        rows = np.array([self.force_x, self.force_y, self.force_hoist], dtype=float)
        return rows[:, 0], rows[:, 1]

    def payload_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds of the payload position [x_p, y_p, z_p] [m] (+-inf where the
        scenario gives none)."""
        lower, upper = np.full(3, -np.inf), np.full(3, np.inf)
        for axis, name in enumerate(PAYLOAD_BOUNDS):
            bound = getattr(self, name)
            if bound is not None:
                lower[axis], upper[axis] = bound
        return lower, upper

    def hanging_workspace(self) -> np.ndarray:
        """[[x lo, hi], [y lo, hi], [z lo, hi]] [m] of a payload hanging below the trolley:
        the trolley's travel and the rope's reach, within the payload bounds."""
        reach = np.array([self.trolley_x, self.trolley_y, [-self.rope_length[1], -self.rope_length[0]]], float)
        lower, upper = self.payload_bounds()
        return np.stack([np.maximum(reach[:, 0], lower), np.minimum(reach[:, 1], upper)], axis=1)


PAYLOAD_BOUNDS = ("payload_x", "payload_y", "payload_z")  # the optional fields of Limits


@dataclass
class Planner:
    dt: float = 0.01  # knot spacing target [s]
    snap_weight: float = 0.001  # lambda [s^7/m^2]
    safety_margin: float = 0.01  # epsilon [m]
    rope_points: int = 10  # N_r, points on the rope incl. both ends


@dataclass
class Scenario:
    """A crane, its limits, a start and a goal at rest, the obstacles and the planner's settings.

    The fields mirror the YAML file (docs/FORMAT.md, "Scenario"); make one with
    :func:`load_scenario` or :func:`scenario_from_text`, which validate it.

    Attributes:
        name: Free text, used in reports.
        crane: Masses [kg], inertias [kg], gravity [m/s^2] and friction.
        limits: Travel [m], rope length [m] and actuator forces [N], each as ``[min, max]``.
        start: The payload's position at rest at the start, ``[x, y, z]`` [m] (z < 0: below the
            trolley plane).
        goal: The payload's position at rest at the goal [m].
        obstacles: The obstacles, each the dataclass of its shape (``drake_crane.shapes``:
            a box's ``x``, ``y``, ``z`` as ``[min, max]`` [m], a cylinder's ``center``,
            ``radius`` and ``z``), with an optional ``name``.
        planner: Knot spacing ``dt`` [s], ``snap_weight`` lambda [s^7/m^2], ``safety_margin``
            [m] and ``rope_points``.
        source_text: The YAML text the scenario was read from.
    """

    name: str = ""
    crane: Crane = field(default_factory=Crane)
    limits: Limits = field(default_factory=Limits)
    start: list[float] = field(default_factory=list)  # payload at rest [m]
    goal: list[float] = field(default_factory=list)  # payload at rest [m]
    obstacles: list = field(default_factory=list)  # shape dataclasses (drake_crane.shapes)
    planner: Planner = field(default_factory=Planner)
    source_text: str = field(default="", repr=False, compare=False)  # YAML it came from


# The scenario without its obstacles, as yaml_load_typed reads it (the obstacles' types
# depend on their ``shape`` field, which it cannot select by).
_ScenarioBody = dataclasses.make_dataclass(
    "_ScenarioBody", [(f.name, f.type, field(default=f.default, default_factory=f.default_factory))
                      for f in dataclasses.fields(Scenario) if f.name not in ("obstacles", "source_text")])

_REQUIRED_TOP = ("crane", "limits", "start", "goal", "obstacles")


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped inside the package.

    Returns:
        The names, sorted (``["hoist_over", "three_obstacles"]``); each is accepted by
        :func:`load_scenario` and by every command that takes a scenario.
    """
    folder = resources.files("drake_crane") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def builtin_path(name: str) -> Path:
    """Path of a built-in scenario YAML."""
    return Path(str(resources.files("drake_crane") / "scenarios" / f"{name}.yaml"))


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load and validate a scenario from a YAML file or a built-in scenario name.

    Args:
        path_or_name: A path to a scenario YAML file (docs/FORMAT.md, "Scenario"), or the name
            of a built-in scenario (:func:`builtin_scenarios`). An existing file wins over a
            built-in name.

    Returns:
        The validated scenario; SI units throughout (m, s, kg, N).

    Raises:
        ScenarioError: (a :class:`~drake_crane.errors.UserInputError`) the file does not exist
            and is not a built-in name, cannot be read, is not valid YAML, or a field is
            missing, unknown, of the wrong length or physically invalid. The message names the
            file, the field and the problem.
    """
    text_source = str(path_or_name)
    path = Path(text_source)
    if not path.exists() and text_source in builtin_scenarios():
        path = builtin_path(text_source)
    if not path.exists():
        raise ScenarioError(
            f"no such file, and not a built-in scenario (built-ins: {', '.join(builtin_scenarios())})",
            source=text_source)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"cannot read: {e.strerror or e}", source=str(path)) from None
    except UnicodeDecodeError as e:  # e.g. a plan file given where a scenario belongs
        raise ScenarioError(f"not a text (YAML) file: {e.reason} at byte {e.start}", source=str(path)) from None
    return scenario_from_text(text, source=str(path))


def scenario_from_text(text: str, source: str = "<scenario>") -> Scenario:
    """Parse YAML text into a validated :class:`Scenario`.

    Args:
        text: The scenario as YAML (docs/FORMAT.md, "Scenario").
        source: How error messages name the text (a file name, say).

    Returns:
        The validated scenario; ``source_text`` keeps ``text``.

    Raises:
        ScenarioError: (a :class:`~drake_crane.errors.UserInputError`) malformed YAML, a
            duplicated key, or a field that is missing, unknown or invalid, named with
            ``source``.
    """
    try:
        raw = pyyaml.load(text, Loader=_StrictLoader)
    except pyyaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = " ".join(str(x) for x in (getattr(e, "context", None), getattr(e, "problem", None)) if x)
        raise ScenarioError(f"malformed YAML{where}: {what or e}", source=source) from None
    if not isinstance(raw, dict):
        raise ScenarioError("the top level must be a mapping of fields", source=source)
    _check_unknown(raw, Scenario, "", source)
    _check_required(raw, source)
    try:
        scenario = _typed(text, raw)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ScenarioError(_clean_yaml_error(str(e)), source=source) from None
    scenario.source_text = text
    validate(scenario, source=source)
    return scenario


def scenario_to_text(scenario: Scenario) -> str:
    """The YAML text of a scenario (its source text if it has one and still describes it).

    A copy changed with ``dataclasses.replace`` keeps the original ``source_text``; that
    text is only returned while it still loads to an equal scenario, else the fields are
    written out.
    """
    if scenario.source_text:
        try:
            if _typed(scenario.source_text, pyyaml.load(scenario.source_text, Loader=_StrictLoader)) == scenario:
                return scenario.source_text
        except (RuntimeError, ValueError, TypeError, AssertionError, pyyaml.YAMLError):
            pass
    data = dataclasses.asdict(scenario)
    data.pop("source_text")
    for name in PAYLOAD_BOUNDS:  # optional: written only when given
        if data["limits"][name] is None:
            data["limits"].pop(name)
    return pyyaml.safe_dump(data, sort_keys=False)


def _typed(text: str, raw: dict) -> Scenario:
    """The scenario from its checked YAML: everything but the obstacles by ``yaml_load_typed``
    (the obstacles read as an empty list), each obstacle by its shape module's dataclass."""
    rest = {key: value for key, value in raw.items() if key != "obstacles"}
    body = yaml_load_typed(schema=_ScenarioBody, data=pyyaml.safe_dump(rest))
    return Scenario(**{f.name: getattr(body, f.name) for f in dataclasses.fields(_ScenarioBody)},
                    obstacles=[from_entry(entry) for entry in raw["obstacles"]])


def _obstacle_schema(entry, path: str, source: str):
    """The shape module's dataclass an obstacle entry names (``shape``, default box)."""
    shape = entry.get("shape", "box") if isinstance(entry, dict) else "box"
    if shape not in SHAPES:
        raise ScenarioError(f"unknown shape {shape!r} (known: {', '.join(SHAPES)})", field=f"{path}.shape",
                            source=source)
    return SHAPES[shape].SCHEMA


def _check_unknown(raw, schema, prefix: str, source: str) -> None:
    """Unknown fields are errors that name their full path (e.g. ``crane.friction.x.foo``)."""
    if not isinstance(raw, dict):
        return
    known = typing.get_type_hints(schema)
    known.pop("source_text", None)
    for key, value in raw.items():
        path = f"{prefix}{key}"
        if key not in known:
            raise ScenarioError(f"unknown field (known here: {', '.join(known)})", field=path, source=source)
        kind = known[key]
        _check_type(value, kind, path, source)
        if dataclasses.is_dataclass(kind):
            _check_unknown(value, kind, path + ".", source)
        elif key == "obstacles" and isinstance(value, list):
            for i, entry in enumerate(value):
                shape = _obstacle_schema(entry, f"obstacles[{i}]", source)
                _check_type(entry, shape, f"obstacles[{i}]", source)
                _check_unknown(entry, shape, f"obstacles[{i}].", source)


def _is_number(value) -> bool:
    if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as text; the loader converts it
        try:
            float(value)
        except ValueError:
            return False
        return True
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_type(value, kind, path: str, source: str) -> None:
    """The YAML value has the schema's type (yaml_load_typed's own errors name no path)."""
    if dataclasses.is_dataclass(kind):
        ok, expected = isinstance(value, dict), "a mapping of fields"
    elif kind is float:
        ok, expected = _is_number(value), "a number"
    elif kind is int:
        ok, expected = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif kind is str:
        ok, expected = isinstance(value, str), "a text string"
    elif kind == list[float]:
        ok = isinstance(value, list) and all(_is_number(v) for v in value)
        expected = "a list of numbers"
    elif kind == list[float] | None:  # optional: a list of numbers, or null (none)
        ok = value is None or (isinstance(value, list) and all(_is_number(v) for v in value))
        expected = "a list of numbers (or leave the field out)"
    elif kind is list:
        ok, expected = isinstance(value, list), "a list of obstacles (use [] for none)"
    else:  # pragma: no cover - every schema field is one of the above
        return
    if not ok:
        raise ScenarioError(f"must be {expected}, got {value!r}", field=path, source=source)


def _check_required(raw: dict, source: str) -> None:
    """Required fields must be present (yaml_load_typed would silently use defaults)."""
    schema = {
        "crane": {f.name: None for f in dataclasses.fields(Crane)},
        "limits": {f.name: None for f in dataclasses.fields(Limits) if f.name not in PAYLOAD_BOUNDS},
    }
    for key in _REQUIRED_TOP:
        if key not in raw:
            raise ScenarioError("missing required field", field=key, source=source)
    for section, fields in schema.items():
        value = raw[section]
        if not isinstance(value, dict):
            raise ScenarioError("must be a mapping", field=section, source=source)
        for name in fields:
            if name not in value:
                raise ScenarioError("missing required field", field=f"{section}.{name}", source=source)
    friction = raw["crane"]["friction"]
    if not isinstance(friction, dict):
        raise ScenarioError("must be a mapping", field="crane.friction", source=source)
    for axis, names in (("x", AxisFriction), ("y", AxisFriction), ("hoist", HoistFriction)):
        if axis not in friction or not isinstance(friction[axis], dict):
            raise ScenarioError("missing required mapping", field=f"crane.friction.{axis}", source=source)
        for f in dataclasses.fields(names):
            if f.name not in friction[axis]:
                raise ScenarioError("missing required field",
                                    field=f"crane.friction.{axis}.{f.name}", source=source)
    if not isinstance(raw["obstacles"], list):
        raise ScenarioError("must be a list of obstacles (use [] for none)", field="obstacles", source=source)
    for i, entry in enumerate(raw["obstacles"]):
        if not isinstance(entry, dict):
            raise ScenarioError("must be a mapping", field=f"obstacles[{i}]", source=source)
        shape = SHAPES[entry.get("shape", "box")]
        for key in shape.REQUIRED:
            if key not in entry:
                raise ScenarioError("missing required field", field=f"obstacles[{i}].{key}", source=source)


def _clean_yaml_error(message: str) -> str:
    return message.replace("YAML node", "field").strip()
