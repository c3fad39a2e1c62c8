"""Reliability: the CLI's single error path, end to end.

Every class of user mistake gives exit status 2 and one message naming the file, the field
and the problem, and writes no output file; planning that fails gives status 1 with the
solver status and the violated constraints (where and when); ``simulate`` refuses a failed
or mismatched plan unless ``--force``. Python-level scenario validation messages are
covered by ``test_foundation_scenario.py``; here they are checked through
``drake_crane.cli.main`` (and, twice, through the installed ``drake-crane`` script).

Default-run cost: a few seconds (one 1-2 s planning run, cut short with --max-iterations;
the rest fails before planning or simulates a ~2 s polynomial test plan).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.files import Simulation, load_plan, load_simulation, save_plan, save_simulation
from drake_crane.scenario import builtin_path, load_scenario, scenario_from_text

from crane_test_data import make_plan

BASE = builtin_path("three_obstacles").read_text()

# An obstacle-free variant of the built-in crane: quick to plan and to simulate.
OPEN_FLOOR = BASE.split("start:")[0] + """start: [0.10, 0.10, -0.45]
goal: [0.25, 0.20, -0.45]
obstacles: []
planner:
  dt: 0.02
  snap_weight: 0.001
  safety_margin: 0.01
  rope_points: 10
"""

BEAM = """  - name: beam
    x: [0.40, 0.50]
    y: [0.50, 0.60]
    z: [-0.30, -0.05]
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


# (id, scenario text, field named in the message, words of the problem)
BAD_SCENARIOS = [
    ("malformed_yaml", edit("  gravity: 9.81\n", "  gravity: [9.81\n"), None, "malformed YAML at line 7, column 12"),
    ("not_a_mapping", "- just\n- a list\n", None, "top level must be a mapping"),
    ("duplicate_key", edit("  mass_payload: 0.5\n", "  mass_payload: 0.5\n  mass_payload: 5.0\n"), None,
     "key 'mass_payload' is given twice"),
    ("unknown_field", edit("  mass_payload: 0.5\n", "  mass_payload: 0.5\n  mass_hook: 0.1\n"),
     "crane.mass_hook", "unknown field"),
    ("unknown_nested_field", edit("      dry: 1.0\n", "      dry: 1.0\n      drag: 2.0\n"),
     "crane.friction.hoist.drag", "unknown field"),
    ("missing_field", edit("  inertia_y: 0.6\n", ""), "crane.inertia_y", "missing required field"),
    ("missing_obstacle_bound", edit("    z: [-0.75, -0.40]\n", ""), "obstacles[2].z", "missing required field"),
    ("wrong_type", edit("  gravity: 9.81\n", "  gravity: heavy\n"), "crane.gravity", "must be a number"),
    ("wrong_list_length", edit("trolley_x: [0.0, 0.5]", "trolley_x: [0.0, 0.5, 0.7]"),
     "limits.trolley_x", "must have 2 numbers, got 3"),
    ("wrong_polynomial_length", edit("dry_pos: [2.575, 7.649, -35.323, 39.248, -2.0]",
                                     "dry_pos: [2.575, 7.649]"), "crane.friction.y.dry_pos", "must have 5 numbers"),
    ("min_greater_than_max", edit("rope_length: [0.15, 0.70]", "rope_length: [0.70, 0.15]"),
     "limits.rope_length", "min 0.7 is greater than max 0.15"),
    ("negative_mass", edit("mass_payload: 0.5", "mass_payload: -0.5"), "crane.mass_payload",
     "must be a positive number"),
    ("negative_viscous_friction", edit("viscous: 6.0", "viscous: -6.0"), "crane.friction.hoist.viscous",
     "non-negative"),
    ("negative_dry_friction", edit("dry_neg: [4.495, 2.616, -80.966, 309.336, -309.336]",
                                   "dry_neg: [-0.5, 0.0, 0.0, 0.0, 0.0]"), "crane.friction.x.dry_neg",
     "dry friction magnitude is negative"),
    ("zero_time_step", edit("  dt: 0.01\n", "  dt: 0.0\n"), "planner.dt", "must be positive"),
    ("start_outside_travel", edit("start: [0.05, 0.05, -0.45]", "start: [0.60, 0.05, -0.45]"),
     "start", "outside the trolley travel"),
    ("goal_out_of_rope_reach", edit("goal: [0.45, 0.55, -0.45]", "goal: [0.45, 0.55, -0.90]"),
     "goal", "outside the reach of the rope"),
    ("start_inside_box", edit("start: [0.05, 0.05, -0.45]", "start: [0.14, 0.10, -0.45]"),
     "start", "inside box 'wall_a'"),
    ("start_too_close_to_box", edit("start: [0.05, 0.05, -0.45]", "start: [0.105, 0.05, -0.45]"),
     "start", "5.0 mm from box 'wall_a' (safety margin 10.0 mm)"),
    ("rope_through_box_at_goal", edit("planner:\n", BEAM + "planner:\n"), "goal",
     "hanging rope above [0.45, 0.55, -0.45] passes through box 'beam'"),
    ("duplicate_box_name", edit("name: wall_b", "name: wall_a"), "obstacles[1] (wall_a).name",
     "duplicate obstacle name"),
]


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def files_in(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


@pytest.mark.parametrize("case", BAD_SCENARIOS, ids=[c[0] for c in BAD_SCENARIOS])
def test_bad_scenario_plan_exits_2_naming_file_field_problem(tmp_path, capsys, case, no_planning):
    _, text, field, problem = case
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    out = tmp_path / "plan.npz"
    rc, stdout, err = run_cli(["plan", path, "-o", out, "--quiet"], capsys)
    assert rc == 2, err  # rejected before any planning (no_planning)
    assert err.startswith("drake-crane plan: error: ") and err.count("\n") == 1, err  # one message
    assert str(path) in err
    if field:
        assert f"field '{field}'" in err
    assert problem in err
    assert "Traceback" not in err and stdout == ""
    assert files_in(tmp_path) == {"scenario.yaml"}  # no plan, no temporary file


BAD_BY_ID = {c[0]: c for c in BAD_SCENARIOS}


@pytest.mark.parametrize("case", [BAD_BY_ID["unknown_field"], BAD_BY_ID["start_inside_box"]],
                         ids=["unknown_field", "start_inside_box"])
@pytest.mark.parametrize("command", ["simulate", "study", "run"])
def test_bad_scenario_other_commands_exit_2(tmp_path, capsys, case, command):
    _, text, field, problem = case
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    plan = tmp_path / "plan.npz"
    save_plan(plan, make_plan(scenario_from_text(OPEN_FLOOR), duration=2.0, dt=0.02))
    argv = {"simulate": ["simulate", path, plan, "-o", tmp_path / "sim.npz"],
            "study": ["study", path, "-o", tmp_path / "study", "--runs", "1"],
            "run": ["run", path, "-o", tmp_path / "results"]}[command]
    rc, _, err = run_cli(argv, capsys)
    assert rc == 2 and f"field '{field}'" in err and problem in err and str(path) in err
    assert files_in(tmp_path) == {"scenario.yaml", "plan.npz"}


def test_missing_and_unreadable_scenario_files(tmp_path, capsys):
    rc, _, err = run_cli(["plan", tmp_path / "nope.yaml", "-o", tmp_path / "p.npz"], capsys)
    assert rc == 2 and "nope.yaml" in err and "not a built-in scenario" in err
    binary = tmp_path / "plan_as_scenario.npz"
    save_plan(binary, make_plan(scenario_from_text(OPEN_FLOOR), duration=2.0, dt=0.02))
    rc, _, err = run_cli(["plan", binary, "-o", tmp_path / "p.npz"], capsys)
    assert rc == 2 and "plan_as_scenario.npz" in err and "not a text (YAML) file" in err
    rc, _, err = run_cli(["plan", tmp_path, "-o", tmp_path / "p.npz"], capsys)
    assert rc == 2 and "cannot read" in err
    assert not (tmp_path / "p.npz").exists()


def test_payload_too_heavy_for_the_hoist_is_rejected_before_optimization(tmp_path, capsys, no_planning):
    path = tmp_path / "weak_hoist.yaml"
    path.write_text(edit("force_hoist: [-7.5, -2.0]", "force_hoist: [-4.0, -2.0]"))
    rc, stdout, err = run_cli(["plan", path, "-o", tmp_path / "p.npz"], capsys)  # not --quiet
    assert rc == 2
    assert "field 'limits.force_hoist'" in err and "cannot hold the payload" in err and "-4.905 N" in err
    assert "guess" not in stdout and "solve" not in stdout  # no planning step ran
    assert files_in(tmp_path) == {"weak_hoist.yaml"}


# ----------------------------------------------------------------------------- planning fails: 1
def test_infeasible_limits_exit_1_quickly_with_the_violated_limit(tmp_path, capsys, no_planning):
    # The hoist holds the payload (-4.905 N is inside) but has no room for its 1 N dry friction.
    # Reported before the guess and any solve (no_planning): IPOPT needed > 10 min to say
    # "Local infeasibility".
    path = tmp_path / "stiff_hoist.yaml"
    path.write_text(edit("force_hoist: [-7.5, -2.0]", "force_hoist: [-4.92, -4.89]", OPEN_FLOOR))
    out = tmp_path / "p.npz"
    rc, _, err = run_cli(["plan", path, "-o", out, "--quiet"], capsys)
    assert rc == 1
    assert "infeasible limits" in err and "solver status: not started" in err
    assert "force_hoist (upper limit)" in err and "force_hoist (lower limit)" in err
    assert "at rest at the goal [0.25, 0.2, -0.45]" in err and "[-4.92, -4.89]" in err
    assert files_in(tmp_path) == {"stiff_hoist.yaml"}


def test_solver_not_converged_exit_1_with_status_and_worst_violations(tmp_path, capsys):
    path = tmp_path / "open.yaml"
    path.write_text(OPEN_FLOOR)
    out = tmp_path / "p.npz"
    rc, stdout, err = run_cli(["plan", path, "-o", out, "--quiet", "--max-iterations", "3"], capsys)
    assert rc == 1
    assert err.startswith("drake-crane plan: error: no verified plan (solver status: Max iteration exceeded")
    assert "converged: False" in err and "no file written" in err
    # The violated constraints named are exactly the re-check's failed rows (none, when a stage
    # stopped at its iteration limit at a point that passes every row: whether 3 iterations
    # leave one violated is the solver's path), and every row says what, where and when.
    assert "dense re-check" in stdout
    rows = [line.strip() for line in stdout.splitlines() if line.strip().startswith(("ok ", "FAIL "))]
    assert rows and all("at t = " in r and "interval" in r for r in rows)
    named = err.split("violated constraints: ")[1].rsplit("); no file written", 1)[0]
    failed = [r for r in rows if r.startswith("FAIL ")]
    assert named == ("; ".join(failed) if failed else "none")
    assert files_in(tmp_path) == {"open.yaml"}


def test_no_path_exits_1(tmp_path, capsys):
    # The wall of hoist_over spans the whole Y travel; with L >= 0.5 m nothing can hoist over it.
    path = tmp_path / "no_path.yaml"
    path.write_text(edit("rope_length: [0.15, 0.70]", "rope_length: [0.50, 0.70]",
                         builtin_path("hoist_over").read_text()))
    rc, _, err = run_cli(["plan", path, "-o", tmp_path / "p.npz", "--quiet"], capsys)
    # The complete check answers before any RRT*, naming the wall and the bounds.
    assert rc == 1 and "no collision-free payload path exists at safety_margin 10 mm" in err, err
    assert "wall and the workspace bound y" in err and "no margin opens it" in err, err
    assert files_in(tmp_path) == {"no_path.yaml"}


# ----------------------------------------------------------------------------- other arguments: 2
def test_bad_arguments_exit_2(tmp_path, capsys):
    scenario = tmp_path / "open.yaml"
    scenario.write_text(OPEN_FLOOR)
    plan = tmp_path / "plan.npz"
    save_plan(plan, make_plan(scenario_from_text(OPEN_FLOOR), duration=2.0, dt=0.02))
    gains = tmp_path / "gains.json"
    gains.write_text("{not json")
    sim = tmp_path / "sim.npz"
    cases = [
        (["simulate", scenario, plan, "-o", sim, "--friction-variation", "2.0"], "--friction-variation"),
        (["simulate", scenario, plan, "-o", sim, "--friction-variation", "nan"], "--friction-variation"),
        (["simulate", scenario, plan, "-o", sim, "--gains", gains], "not a readable JSON gains file"),
        (["simulate", scenario, plan, "-o", sim, "--gains", tmp_path / "none.json"], "no such gains file"),
        (["plan", scenario, "-o", plan / "x.npz"], "is not a folder"),
        (["plan", scenario, "-o", tmp_path], "is a folder"),
        (["plan", scenario, "-o", tmp_path / "p2.npz", "--max-iterations", "0"], "--max-iterations"),
        (["study", scenario, "-o", plan, "--runs", "1"], "is not a folder"),
        (["study", scenario, "-o", tmp_path / "st", "--runs", "-1"], "--runs must be >= 0"),
    ]
    for argv, words in cases:
        rc, _, err = run_cli(argv, capsys)
        assert rc == 2, (argv, err)
        assert words in err, (argv, err)
    assert files_in(tmp_path) == {"open.yaml", "plan.npz", "gains.json"}
    for argv in (["plan", scenario, "-o", tmp_path / "p.npz", "--model", "XYZ"],
                 ["simulate", scenario, plan, "-o", sim, "--friction-variation", "0.5", "--seed", "-1"],
                 ["plan", scenario, "-o", tmp_path / "p.npz", "--seed", "one"]):
        with pytest.raises(SystemExit) as e:  # argparse's own usage errors
            main([str(a) for a in argv])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "error: argument" in err and "Traceback" not in err
    assert files_in(tmp_path) == {"open.yaml", "plan.npz", "gains.json"}


# ----------------------------------------------------------------------------- plan files
@pytest.fixture()
def open_floor(tmp_path):
    scenario = tmp_path / "open.yaml"
    scenario.write_text(OPEN_FLOOR)
    plan = tmp_path / "plan.npz"
    save_plan(plan, make_plan(scenario_from_text(OPEN_FLOOR), duration=2.0, dt=0.02))
    return scenario, plan


def _rewrite(path: Path, out: Path, **changes) -> Path:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(out, **arrays)
    return out


def test_bad_plan_files_exit_2_and_write_nothing(tmp_path, capsys, open_floor):
    scenario, plan = open_floor
    good = load_plan(plan)
    sim_file = tmp_path / "a_simulation.npz"
    save_simulation(sim_file, Simulation(
        t=np.zeros(2), states=np.zeros((2, 10)), forces=np.zeros((2, 3)), payload=np.zeros((2, 3)),
        metrics={}))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(plan.read_bytes()[: plan.stat().st_size // 2])
    text = tmp_path / "text.npz"
    text.write_text("hello")
    cases = [
        (tmp_path / "missing.npz", "no such plan file"),
        (truncated, "not a readable plan file"),
        (text, "not a plan file (.npz): not a zip archive"),
        (sim_file, "it is a simulation file; pass a plan file here"),
        (_rewrite(plan, tmp_path / "shape.npz", flat=good.flat[:, :11]), "key 'flat' has shape"),
        (_rewrite(plan, tmp_path / "short.npz", snap=good.snap[:-1]), "key 'snap' has shape"),
        (_rewrite(plan, tmp_path / "nan.npz", snap=np.where(np.arange(len(good.snap))[:, None] == 5, np.nan, good.snap)),
         "non-finite"),
        (_rewrite(plan, tmp_path / "model.npz", model=np.array("XM")), "key 'model' is 'XM'"),
        (_rewrite(plan, tmp_path / "success.npz", success=np.array("False")), "key 'success' must be a single boolean"),
        (_rewrite(plan, tmp_path / "time.npz", t=good.t[::-1].copy()), "key 't' must start at 0"),
    ]
    before = files_in(tmp_path)
    for path, words in cases:
        rc, _, err = run_cli(["simulate", scenario, path, "-o", tmp_path / "out.npz"], capsys)
        assert rc == 2, (path, err)
        assert str(path) in err and words in err, (path, err)
        assert "Traceback" not in err
        rc, _, err = run_cli(["view", path, "--html", tmp_path / "out.html"], capsys)
        assert rc == 2 and words in err, (path, err)
    assert files_in(tmp_path) == before  # no out.npz, no out.html, no temporary files


def test_failed_plan_is_refused_unless_forced(tmp_path, capsys, open_floor):
    scenario, plan = open_floor
    failed = _rewrite(plan, tmp_path / "failed.npz", success=np.array(False))
    out = tmp_path / "sim.npz"
    rc, _, err = run_cli(["simulate", scenario, failed, "-o", out], capsys)
    assert rc == 2 and "marked failed (success = false)" in err and "--force" in err
    assert not out.exists()
    rc, stdout, _ = run_cli(["simulate", scenario, failed, "-o", out, "--force"], capsys)
    assert rc == 0 and out.exists() and "collisions" in stdout
    assert load_simulation(out).extras["plan_file"] == str(failed)


def test_plan_for_another_task_is_an_error_another_crane_a_warning(tmp_path, capsys, open_floor):
    scenario, plan = open_floor
    other_goal = tmp_path / "other_goal.yaml"
    other_goal.write_text(edit("goal: [0.25, 0.20, -0.45]", "goal: [0.30, 0.20, -0.45]", OPEN_FLOOR))
    out = tmp_path / "sim.npz"
    rc, _, err = run_cli(["simulate", other_goal, plan, "-o", out], capsys)
    assert rc == 2 and str(plan) in err and "made for another task" in err
    assert "goal: plan [0.25, 0.2, -0.45] vs scenario [0.3, 0.2, -0.45]" in err and "--force" in err
    assert not out.exists()
    rc, _, err = run_cli(["simulate", other_goal, plan, "-o", out, "--force"], capsys)
    assert rc == 0 and "warning" in err and out.exists()
    out.unlink()
    heavier = tmp_path / "heavier.yaml"
    heavier.write_text(edit("mass_payload: 0.5", "mass_payload: 0.6", OPEN_FLOOR))
    rc, _, err = run_cli(["simulate", heavier, plan, "-o", out], capsys)
    assert rc == 0 and out.exists()
    assert "warning" in err and "different crane or limits (crane.mass_payload)" in err
    # The same task written differently (comments, order) is no mismatch at all.
    reformatted = tmp_path / "reformatted.yaml"
    reformatted.write_text("# same scenario\n" + OPEN_FLOOR)
    rc, _, err = run_cli(["simulate", reformatted, plan, "-o", out], capsys)
    assert rc == 0 and err == ""


# ----------------------------------------------------------------------------- installed script
def _script() -> str:
    exe = shutil.which("drake-crane") or str(Path(__import__("sys").executable).parent / "drake-crane")
    assert Path(exe).exists(), "the drake-crane script is not installed"
    return exe


def test_script_bad_yaml_exit_2_without_traceback(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(BAD_SCENARIOS[0][1])
    out = tmp_path / "p.npz"
    r = subprocess.run([_script(), "plan", str(path), "-o", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "malformed YAML" in r.stderr and str(path) in r.stderr
    assert not out.exists()


def test_script_infeasible_exit_1_and_truncated_plan_exit_2_without_traceback(tmp_path, open_floor):
    scenario, plan = open_floor
    stiff = tmp_path / "stiff.yaml"
    stiff.write_text(edit("force_hoist: [-7.5, -2.0]", "force_hoist: [-4.92, -4.89]", OPEN_FLOOR))
    r = subprocess.run([_script(), "plan", str(stiff), "-o", str(tmp_path / "p.npz")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr and "infeasible limits" in r.stderr
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(plan.read_bytes()[:1000])
    r = subprocess.run([_script(), "simulate", str(scenario), str(truncated), "-o", str(tmp_path / "s.npz")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "not a readable plan file" in r.stderr
    assert not (tmp_path / "p.npz").exists() and not (tmp_path / "s.npz").exists()


def test_results_are_ordinary_readable_files(tmp_path, open_floor):
    """Atomic writes go through a temporary file; the result must get the usual umask mode."""
    import os
    scenario, plan = open_floor
    mask = os.umask(0o022)
    try:
        out = save_plan(tmp_path / "again.npz", load_plan(plan))
    finally:
        os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("command", ["study", "run"])
def test_study_and_run_with_infeasible_limits_exit_1_and_write_no_result(tmp_path, capsys, command,
                                                                       no_planning):
    path = tmp_path / "stiff_hoist.yaml"
    path.write_text(edit("force_hoist: [-7.5, -2.0]", "force_hoist: [-4.92, -4.89]", OPEN_FLOOR))
    out = tmp_path / "out"
    argv = [command, path, "-o", out] + (["--runs", "2"] if command == "study" else [])
    rc, _, err = run_cli(argv, capsys)
    assert rc == 1 and "infeasible limits" in err and "force_hoist" in err  # before any guess or solve
    assert [p for p in out.rglob("*") if p.is_file()] == []  # no plan, report or runs file


@pytest.mark.parametrize("output, words", [
    ("/proc/x.npz", "cannot create the file in folder '/proc'"),  # os.access says yes to root here
    ("{tmp}/plan.csv", "unknown file type '.csv'"),
])
def test_plan_output_is_refused_before_any_planning(tmp_path, capsys, no_planning, output, words):
    """``-o /proc/x.npz`` used to be accepted, the whole plan run, then "cannot write"."""
    rc, _, err = run_cli(["plan", "hoist_over", "-o", output.format(tmp=tmp_path)], capsys)
    assert rc == 2 and words in err and "--output" in err, err
    assert list(tmp_path.iterdir()) == []
