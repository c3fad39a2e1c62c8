"""Scenario loading and validation (FORMAT.md): every kind of bad file is rejected with an
error naming the field; the shared scenarios load; built-ins equal the shared files; random
valid scenarios round-trip through YAML."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import yaml
from hypothesis import assume, given
from hypothesis import strategies as st

from drake_crane.errors import ScenarioError, UserInputError
from drake_crane.scenario import (Box, Planner, Scenario, builtin_path, builtin_scenarios, load_scenario,
                                  polynomial, scenario_from_text, scenario_to_text, validate)

BASE = yaml.safe_load(builtin_path("three_obstacles").read_text())


def mutated(change) -> str:
    data = copy.deepcopy(BASE)
    change(data)
    return yaml.safe_dump(data, sort_keys=False)


def setter(path, value):
    """Change that sets data[path...] = value (path items: keys or list indices)."""
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def deleter(path):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return change


def adder(box):
    return lambda data: data["obstacles"].append(box)


F = ("crane", "friction")
BAD = {
    # unknown fields at several depths
    "unknown top": (setter(("colour",), "red"), "colour"),
    "unknown crane": (setter(("crane", "mass_hook"), 1.0), "crane.mass_hook"),
    "unknown friction axis": (setter(F + ("z",), {}), "crane.friction.z"),
    "unknown friction x": (setter(F + ("x", "stiction"), 1.0), "crane.friction.x.stiction"),
    "unknown hoist": (setter(F + ("hoist", "viscous_pos"), 1.0), "crane.friction.hoist.viscous_pos"),
    "unknown limits": (setter(("limits", "speed"), [0, 1]), "limits.speed"),
    "unknown obstacle": (setter(("obstacles", 1, "color"), "red"), "obstacles[1].color"),
    "unknown planner": (setter(("planner", "solver"), "ipopt"), "planner.solver"),
    # missing fields
    "missing crane": (deleter(("crane",)), "crane"),
    "missing limits": (deleter(("limits",)), "limits"),
    "missing start": (deleter(("start",)), "start"),
    "missing goal": (deleter(("goal",)), "goal"),
    "missing obstacles": (deleter(("obstacles",)), "obstacles"),
    "missing payload mass": (deleter(("crane", "mass_payload")), "crane.mass_payload"),
    "missing gravity": (deleter(("crane", "gravity")), "crane.gravity"),
    "missing friction": (deleter(F), "crane.friction"),
    "missing friction y": (deleter(F + ("y",)), "crane.friction.y"),
    "missing dry_neg": (deleter(F + ("y", "dry_neg")), "crane.friction.y.dry_neg"),
    "missing hoist dry": (deleter(F + ("hoist", "dry")), "crane.friction.hoist.dry"),
    "missing force_x": (deleter(("limits", "force_x")), "limits.force_x"),
    "missing box z": (deleter(("obstacles", 0, "z")), "obstacles[0].z"),
    # wrong types
    "text mass": (setter(("crane", "mass_payload"), "heavy"), "crane.mass_payload"),
    "bool mass": (setter(("crane", "mass_rail"), True), "crane.mass_rail"),
    "scalar range": (setter(("limits", "trolley_x"), 0.5), "limits.trolley_x"),
    "text start": (setter(("start",), "here"), "start"),
    "null planner": (setter(("planner",), None), "planner"),
    "float rope_points": (setter(("planner", "rope_points"), 2.5), "planner.rope_points"),
    "null obstacles": (setter(("obstacles",), None), "obstacles"),
    "box not a mapping": (setter(("obstacles", 0), [1, 2]), "obstacles[0]"),
    # wrong list lengths
    "range of 3": (setter(("limits", "trolley_x"), [0.0, 0.5, 1.0]), "limits.trolley_x"),
    "range of 1": (setter(("limits", "force_hoist"), [-7.5]), "limits.force_hoist"),
    "dry of 4": (setter(F + ("x", "dry_pos"), [4.8, 18.0, -173.0, 456.0]), "crane.friction.x.dry_pos"),
    "dry of 6": (setter(F + ("y", "dry_neg"), [2.9, 0, 0, 0, 0, 0]), "crane.friction.y.dry_neg"),
    "start of 2": (setter(("start",), [0.05, 0.05]), "start"),
    "goal of 4": (setter(("goal",), [0.45, 0.55, -0.45, 0.0]), "goal"),
    "box x of 3": (setter(("obstacles", 0, "x"), [0.11, 0.17, 0.2]), "obstacles[0] (wall_a).x"),
    # min > max
    "rope min > max": (setter(("limits", "rope_length"), [0.7, 0.15]), "limits.rope_length"),
    "force min > max": (setter(("limits", "force_y"), [5.0, -5.0]), "limits.force_y"),
    "box min > max": (setter(("obstacles", 2, "z"), [-0.40, -0.75]), "obstacles[2] (block_c).z"),
    "zero rope": (setter(("limits", "rope_length"), [0.0, 0.7]), "limits.rope_length"),
    # masses, inertias, friction coefficients
    "zero payload mass": (setter(("crane", "mass_payload"), 0.0), "crane.mass_payload"),
    "negative rail mass": (setter(("crane", "mass_rail"), -1.0), "crane.mass_rail"),
    "zero trolley mass": (setter(("crane", "mass_trolley"), 0.0), "crane.mass_trolley"),
    "zero gravity": (setter(("crane", "gravity"), 0.0), "crane.gravity"),
    "nan mass": (setter(("crane", "mass_payload"), float("nan")), "crane.mass_payload"),
    "negative inertia x": (setter(("crane", "inertia_x"), -0.1), "crane.inertia_x"),
    "negative inertia hoist": (setter(("crane", "inertia_hoist"), -1e-3), "crane.inertia_hoist"),
    "negative viscous": (setter(F + ("x", "viscous_neg"), -1.0), "crane.friction.x.viscous_neg"),
    "negative hoist dry": (setter(F + ("hoist", "dry"), -1.0), "crane.friction.hoist.dry"),
    # dry friction negative inside the travel range only (ends positive: 0.1 at 0 and 0.5)
    "dry dips negative": (setter(F + ("x", "dry_pos"), [0.1, -4.0, 8.0, 0.0, 0.0]), "crane.friction.x.dry_pos"),
    "dry negative y": (setter(F + ("y", "dry_neg"), [-0.01, 0, 0, 0, 0]), "crane.friction.y.dry_neg"),
    # start / goal outside the workspace
    "start x outside": (setter(("start", 0), 0.6), "start"),
    "goal y outside": (setter(("goal", 1), -0.1), "goal"),
    "start too high": (setter(("start", 2), -0.1), "start"),
    "goal too low": (setter(("goal", 2), -0.8), "goal"),
    # start / goal in a box or within the safety margin (payload)
    "start inside box": (setter(("start",), [0.14, 0.10, -0.45]), "start"),
    "start within margin": (setter(("start",), [0.105, 0.10, -0.45]), "start"),
    "goal inside box": (setter(("goal",), [0.45, 0.35, -0.50]), "goal"),
    # the hanging rope above start / goal through or near a box
    "rope through box": (adder({"name": "shelf", "x": [0.0, 0.1], "y": [0.0, 0.1], "z": [-0.3, -0.2]}), "start"),
    "rope near box": (adder({"name": "lamp", "x": [0.455, 0.5], "y": [0.5, 0.6], "z": [-0.3, -0.2]}), "goal"),
    # hoist force range that cannot hold the payload (m_p g = 4.905 N)
    "hoist too weak": (setter(("limits", "force_hoist"), [-4.0, -2.0]), "limits.force_hoist"),
    "hoist only pulls hard": (setter(("limits", "force_hoist"), [-7.5, -5.0]), "limits.force_hoist"),
    # planner
    "one rope point": (setter(("planner", "rope_points"), 1), "planner.rope_points"),
    "zero dt": (setter(("planner", "dt"), 0.0), "planner.dt"),
    "negative margin": (setter(("planner", "safety_margin"), -0.01), "planner.safety_margin"),
    "duplicate box name": (setter(("obstacles", 1, "name"), "wall_a"), "obstacles[1] (wall_a).name"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenario_names_the_field(case):
    change, field = BAD[case]
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(mutated(change), source="bad.yaml")
    error = info.value
    assert error.field == field, str(error)
    assert f"field '{field}'" in str(error) and "bad.yaml" in str(error)
    assert isinstance(error, UserInputError) and error.exit_code == 2
    if "rope" in case and "box" in case:
        assert "rope" in error.problem
    if case in ("start inside box", "goal inside box"):
        assert "inside" in error.problem


@pytest.mark.parametrize("text", ["crane: [unclosed", "a: b: c", "start: {x: 1"])
def test_malformed_yaml(text):
    with pytest.raises(ScenarioError, match="malformed YAML"):
        scenario_from_text(text)


@pytest.mark.parametrize("text", ["", "just text", "- 1\n- 2"])
def test_top_level_must_be_a_mapping(text):
    with pytest.raises(ScenarioError, match="top level"):
        scenario_from_text(text)


ACCEPTED = {
    "no name": deleter(("name",)),
    "no planner": deleter(("planner",)),
    "partial planner": deleter(("planner", "dt")),
    "unnamed box": deleter(("obstacles", 0, "name")),
    "no obstacles": setter(("obstacles",), []),
    "integer numbers": setter(("crane", "mass_rail"), 2),
    "zero inertias": lambda d: d["crane"].update(inertia_x=0.0, inertia_y=0.0, inertia_hoist=0.0),
    "dry negative outside travel only": setter(F + ("x", "dry_pos"), [1.0, 1.0, 0.0, 0.0, 0.0]),
    "box just beyond the margin": adder({"x": [0.061, 0.1], "y": [0.0, 0.2], "z": [-0.3, -0.2]}),  # 11 mm
    "two rope points": setter(("planner", "rope_points"), 2),
    "exponent without a dot": setter(("planner", "snap_weight"), "1e-3"),  # YAML 1.1 reads it as text
}


@pytest.mark.parametrize("case", list(ACCEPTED))
def test_valid_variants_are_accepted(case):
    scenario = scenario_from_text(mutated(ACCEPTED[case]))
    assert isinstance(scenario, Scenario)
    if case == "no planner":
        assert scenario.planner == Planner()
    if case == "exponent without a dot":
        assert scenario.planner.snap_weight == 1e-3
    if case == "partial planner":
        assert scenario.planner.dt == 0.01 and scenario.planner.rope_points == 10


@pytest.mark.parametrize("name", ["three_obstacles", "hoist_over"])
def test_shared_scenarios_load(shared_scenarios_dir, name):
    path = shared_scenarios_dir / f"{name}.yaml"
    scenario = load_scenario(path)
    raw = yaml.safe_load(path.read_text())
    assert scenario.name == raw["name"] == name
    assert scenario.crane.mass_payload == raw["crane"]["mass_payload"]
    assert scenario.crane.friction.x.dry_pos == raw["crane"]["friction"]["x"]["dry_pos"]
    assert scenario.limits.force_hoist == raw["limits"]["force_hoist"]
    assert [b.name for b in scenario.obstacles] == [b["name"] for b in raw["obstacles"]]
    assert scenario.obstacles[0].z == raw["obstacles"][0]["z"]
    assert scenario.start == raw["start"] and scenario.goal == raw["goal"]
    assert scenario.planner == Planner(**raw["planner"])
    assert scenario.crane.mass_x == pytest.approx(
        raw["crane"]["inertia_x"] + raw["crane"]["mass_trolley"] + raw["crane"]["mass_rail"])
    assert scenario.source_text == path.read_text()


def test_builtin_scenarios_are_the_shared_files(shared_scenarios_dir):
    shared = sorted(p.stem for p in shared_scenarios_dir.glob("*.yaml"))
    assert builtin_scenarios() == shared
    for name in shared:
        assert builtin_path(name).read_bytes() == (shared_scenarios_dir / f"{name}.yaml").read_bytes(), name
        assert load_scenario(name) == load_scenario(shared_scenarios_dir / f"{name}.yaml")


def test_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="not a built-in"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="not a built-in"):
        load_scenario("no_such_builtin")


def test_polynomial_is_horner():
    c = [1.0, -2.0, 0.5, 3.0, -1.5]
    x = np.linspace(-1, 1, 9)
    np.testing.assert_allclose(polynomial(c, x), np.polynomial.polynomial.polyval(x, c), rtol=1e-14)


def test_text_of_a_modified_copy_describes_the_copy(three_obstacles):
    moved = dataclasses.replace(three_obstacles, goal=[0.45, 0.55, -0.40])
    assert moved.source_text == three_obstacles.source_text  # replace() keeps the text...
    assert scenario_from_text(scenario_to_text(moved)) == moved  # ...but it is not reused
    assert scenario_to_text(three_obstacles) == three_obstacles.source_text


def _rope_and_payload_clearance(point, lo, hi):
    """Distance of the vertical segment (x, y, 0)-(x, y, z) to a box (independent formula)."""
    x, y, z = point
    dx = max(0.0, lo[0] - x, x - hi[0])
    dy = max(0.0, lo[1] - y, y - hi[1])
    dz = max(0.0, z - hi[2], lo[2] - 0.0)  # the segment spans z in [z, 0]
    return float(np.sqrt(dx * dx + dy * dy + dz * dz))


@st.composite
def valid_scenarios(draw):
    base = load_scenario("three_obstacles")
    u = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))  # noqa: E731
    crane = base.crane
    f = crane.friction
    scale_dry = u(0.1, 3.0)
    axis = lambda a: dataclasses.replace(  # noqa: E731
        a, viscous_pos=u(0.0, 20.0), viscous_neg=u(0.0, 20.0),
        dry_pos=[c * scale_dry for c in a.dry_pos], dry_neg=[c * scale_dry for c in a.dry_neg])
    friction = dataclasses.replace(f, x=axis(f.x), y=axis(f.y),
                                   hoist=dataclasses.replace(f.hoist, viscous=u(0, 10), dry=u(0, 3)))
    crane = dataclasses.replace(crane, gravity=u(9.0, 10.0), mass_rail=u(0.1, 5.0), mass_trolley=u(0.1, 3.0),
                                mass_payload=u(0.05, 1.0), inertia_x=u(0.0, 2.0), inertia_y=u(0.0, 2.0),
                                inertia_hoist=u(0.0, 1.0), friction=friction)
    weight = crane.mass_payload * crane.gravity
    x_max, y_max = u(0.5, 0.5), u(0.6, 0.6)  # the dry polynomials are only checked on [0, 0.5]/[0, 0.6]
    l_min, l_max = u(0.1, 0.3), u(0.5, 1.0)
    limits = dataclasses.replace(base.limits, trolley_x=[0.0, x_max], trolley_y=[0.0, y_max],
                                 rope_length=[l_min, l_max], force_x=[-u(1, 20), u(1, 20)],
                                 force_y=[-u(1, 20), u(1, 20)],
                                 force_hoist=[-weight - u(0.1, 5), -weight + u(0.1, 5)])
    planner = Planner(dt=u(0.005, 0.03), snap_weight=u(1e-4, 0.01), safety_margin=u(0.0, 0.02),
                      rope_points=draw(st.integers(2, 30)))
    point = lambda: [u(0.0, x_max), u(0.0, y_max), -u(l_min, l_max)]  # noqa: E731
    start, goal = point(), point()
    boxes = []
    for i in range(draw(st.integers(0, 4))):
        lo = np.array([u(-0.1, 0.5), u(-0.1, 0.6), u(-1.0, -0.1)])
        size = np.array([u(0.01, 0.2), u(0.01, 0.2), u(0.01, 0.5)])
        hi = lo + size
        clear = min(_rope_and_payload_clearance(p, lo, hi) for p in (start, goal))
        assume(clear > planner.safety_margin + 1e-6)
        boxes.append(Box(name=draw(st.sampled_from(["", f"box{i}"])), x=[float(lo[0]), float(hi[0])],
                         y=[float(lo[1]), float(hi[1])], z=[float(lo[2]), float(hi[2])]))
    return Scenario(name=draw(st.text("abcxyz_ -", max_size=12)), crane=crane, limits=limits,
                    start=start, goal=goal, obstacles=boxes, planner=planner)


@given(scenario=valid_scenarios())
def test_random_valid_scenarios_round_trip(scenario):
    validate(scenario)  # the generated scenario is valid
    text = scenario_to_text(scenario)
    loaded = scenario_from_text(text)
    assert loaded == scenario
    assert scenario_to_text(loaded) == text
