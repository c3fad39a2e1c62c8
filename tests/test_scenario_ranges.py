"""Every number of a scenario has a range (docs/FORMAT.md, "Ranges"): each numeric field of
hoist_over.yaml set in turn to 0, -1, 1e-9, 1e9 and nan either loads cleanly or is refused
with exit 2 naming the field and the limit, at once and before anything is written; and the
planner's work sizes stay bounded whatever a Scenario object holds.

Independent evidence: the refusals go through the real CLI (``plan``) with its exit code and
output file; the work sizes are counted from the knot spacing and the reachability grid.
"""

from __future__ import annotations

import copy
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from drake_crane import cli
from drake_crane.errors import ScenarioError
from drake_crane.planning.mesh import MAX_INTERVALS, knot_spacing
from drake_crane.planning.reachability import MAX_GRID_CELLS, RESOLUTION, grid_resolution, top_slice
from drake_crane.scenario import builtin_path, scenario_from_text
from drake_crane.scenario_checks import RANGES

BASE = yaml.safe_load(builtin_path("hoist_over").read_text())
VALUES = (0, -1, 1e-9, 1e9, float("nan"))


def numeric_leaves(node, path=()):
    """(path, dotted field name) of every number in the YAML tree (list items one by one)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numeric_leaves(value, path + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from numeric_leaves(value, path + (i,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        parts = []
        for p in path:
            if isinstance(p, int):
                if parts and parts[-1] == "obstacles":
                    parts[-1] = f"obstacles[{p}]"
                continue
            parts.append(p)
        yield path, ".".join(parts)


LEAVES = list(numeric_leaves(BASE))


def changed(path, value) -> str:
    data = copy.deepcopy(BASE)
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = int(value) if path[-1] == "rope_points" and math.isfinite(value) else value
    return yaml.safe_dump(data, sort_keys=False)


def test_every_numeric_field_is_covered():
    assert len(LEAVES) == 61  # the issue's 305 cases: 61 numbers x 5 values


@pytest.mark.parametrize("value", VALUES, ids=[repr(v) for v in VALUES])
@pytest.mark.parametrize("leaf", LEAVES, ids=[f"{name}@{path[-1]}" for path, name in LEAVES])
def test_a_number_loads_or_is_refused_naming_the_field(tmp_path: Path, capsys, leaf, value):
    path, name = leaf
    text = changed(path, value)
    start = time.perf_counter()
    try:
        scenario = scenario_from_text(text, source="case.yaml")
    except ScenarioError as e:
        # The field itself or, for a consequence, a message that names it: a travel end that
        # leaves the start outside it or the friction negative on it; a box face moved onto
        # the start (the box by its name).
        field = re.sub(r" \(.*\)", "", e.field or "")
        named = name.startswith(field) or name in str(e)
        if name.startswith("obstacles[0]"):
            named = named or "box 'wall'" in str(e)
        assert named, (name, str(e))
    else:
        # A clean load: every number in its range.
        assert time.perf_counter() - start < 2.0
        p = scenario.planner
        assert RANGES["planner.dt"].lo <= p.dt <= RANGES["planner.dt"].hi
        assert RANGES["planner.snap_weight"].lo <= p.snap_weight <= RANGES["planner.snap_weight"].hi
        assert p.rope_points <= RANGES["planner.rope_points"].hi
        return
    # Refused: the CLI exits 2 naming the file and the field, at once, and writes nothing.
    scenario_file = tmp_path / "case.yaml"
    scenario_file.write_text(text)
    out = tmp_path / "plan.npz"
    start = time.perf_counter()
    code = cli.main(["plan", str(scenario_file), "--model", "CM", "-o", str(out)])
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert code == 2, err
    assert str(scenario_file) in err and "field '" in err, err
    assert elapsed < 2.0, elapsed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.yaml"]


@pytest.mark.parametrize("field, text, limit", [
    ("planner.dt", "  dt: 1.0e-7\n", "[0.001, 0.1] s"),
    ("planner.dt", "  dt: 0.05\n", "at most 0.0388 s"),  # 15.5 intervals over the 0.777 s swing
    ("planner.rope_points", "  rope_points: 100000000\n", "[2, 100]"),
    ("planner.snap_weight", "  snap_weight: 0.0\n", "[0.0001, 1]"),
    ("planner.snap_weight", "  snap_weight: 1.0e+9\n", "[0.0001, 1]"),
])
def test_the_issue_cases_name_field_and_limit(field, text, limit):
    base = builtin_path("hoist_over").read_text()
    key = text.split(":")[0]
    bad = re.sub(rf"^{key}:.*\n", text, base, flags=re.M)
    assert bad != base
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(bad, source="hoist_over.yaml")
    assert info.value.field == field and limit in str(info.value), str(info.value)


def test_the_knot_spacing_bounds_every_stage_whatever_dt():
    # Any dt (a Scenario built in Python is not validated): no stage has more than
    # MAX_INTERVALS intervals. The planner's cold stage uses this spacing for mesh_ratio x T.
    for dt in (1e-9, 1e-7, 1e-3, 0.01):
        for T in (0.5, 3.0, 17.0, 1e4):
            h = knot_spacing(dt, T)
            assert round(T / h) <= MAX_INTERVALS and h >= dt


def test_the_reachability_grid_is_bounded_and_unchanged_for_the_lab_crane():
    lab = scenario_from_text(builtin_path("three_obstacles").read_text())
    assert grid_resolution(lab) == RESOLUTION
    big = copy.deepcopy(lab)
    big.limits.trolley_x, big.limits.trolley_y = [-100.0, 100.0], [-100.0, 100.0]
    resolution = grid_resolution(big)
    sl = top_slice(big)
    cells = sl.best.size
    assert resolution > RESOLUTION and cells <= 1.01 * MAX_GRID_CELLS
    assert np.isclose(sl.resolution, resolution)
