"""Promises of the README and the CLI help that no other test held to.

* no command at all: the help and exit status 2;
* ``simulate`` refuses a plan made for another start or other obstacles (exit 2, unless
  ``--force``) and only warns for other limits;
* ``view --side-by-side`` (HTML) puts each simulation in its own panel; ``view --port N``
  serves on port N, and a port in use is exit 2;
* ``study --jobs`` must be a positive count; ``study --seed`` is the sweep's base seed;
* ``--force-headroom`` that leaves no force to hold the payload at the goal: exit 1 before
  any optimization (docs/PLANNING.md);
* ``plan --solver snopt`` gives a verified plan.
"""

from __future__ import annotations

import json
import socket

import pytest

import meshcat_html as mh
from crane_test_data import make_plan, make_simulation
from drake_crane.cli import main
from drake_crane.files import load_plan, save_plan, save_simulation
from drake_crane.scenario import load_scenario, scenario_from_text
from test_reliability_cli import OPEN_FLOOR, edit, files_in, run_cli


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert "usage: drake-crane" in out and "simulate" in out and "study" in out


# ----------------------------------------------------------------------------- another task
@pytest.fixture()
def open_floor_plan(tmp_path):
    plan = tmp_path / "plan.npz"
    save_plan(plan, make_plan(scenario_from_text(OPEN_FLOOR), duration=2.0, dt=0.02))
    return plan


@pytest.mark.parametrize("old, new, words", [
    ("start: [0.10, 0.10, -0.45]", "start: [0.12, 0.10, -0.45]",
     "start: plan [0.1, 0.1, -0.45] vs scenario [0.12, 0.1, -0.45]"),
    ("obstacles: []", "obstacles:\n  - {name: post, x: [0.4, 0.45], y: [0.4, 0.45], z: [-0.75, -0.6]}",
     "obstacles"),
], ids=["start", "obstacles"])
def test_plan_for_another_start_or_obstacles_is_refused(tmp_path, capsys, open_floor_plan, old, new, words):
    other = tmp_path / "other.yaml"
    other.write_text(edit(old, new, OPEN_FLOOR))
    out = tmp_path / "sim.npz"
    rc, _, err = run_cli(["simulate", other, open_floor_plan, "-o", out], capsys)
    assert rc == 2 and "made for another task" in err and words in err and "--force" in err, err
    assert not out.exists()
    rc, _, err = run_cli(["simulate", other, open_floor_plan, "-o", out, "--force"], capsys)
    assert rc == 0 and "warning" in err and out.exists()


def test_plan_for_other_limits_is_simulated_with_a_warning(tmp_path, capsys, open_floor_plan):
    other = tmp_path / "other_limits.yaml"
    other.write_text(edit("force_x: [-8.0, 8.0]", "force_x: [-9.0, 9.0]", OPEN_FLOOR))
    out = tmp_path / "sim.npz"
    rc, _, err = run_cli(["simulate", other, open_floor_plan, "-o", out], capsys)
    assert rc == 0 and out.exists()
    assert "warning" in err and "different crane or limits (limits.force_x)" in err, err


# ----------------------------------------------------------------------------- view
@pytest.fixture()
def view_files(tmp_path):
    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=2.0, lift=0.3)
    plan_path = save_plan(tmp_path / "plan.npz", plan)
    sims = []
    for model, offset in (("CM", 0.01), ("SM", 0.02)):
        sims.append(save_simulation(tmp_path / f"sim_{model}.npz",
                                    make_simulation(scenario, plan, offset, lift=0.3, model=model)))
    return scenario, plan_path, sims


def _panel_offsets(html) -> dict[str, float]:
    return {m["path"]: m["matrix"][12] for m in mh.messages(html)
            if m.get("type") == "set_transform" and m["path"] in ("/sim/CM", "/sim/SM")}


def test_view_side_by_side_puts_each_simulation_in_its_panel(tmp_path, capsys, view_files):
    from drake_crane import visualization as viz

    scenario, plan, sims = view_files
    apart, overlaid = tmp_path / "apart.html", tmp_path / "overlaid.html"
    assert main(["view", str(plan), *map(str, sims), "--html", str(apart), "--side-by-side"]) == 0
    assert main(["view", str(plan), *map(str, sims), "--html", str(overlaid)]) == 0
    spacing = viz.panel_spacing(scenario)
    assert _panel_offsets(apart) == pytest.approx({"/sim/CM": 0.0, "/sim/SM": spacing})
    assert spacing > 0.1 and all(abs(x) < 1e-12 for x in _panel_offsets(overlaid).values())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_view_serves_on_the_port_asked_for_and_a_busy_port_is_exit_2(capsys, monkeypatch, view_files):
    from drake_crane import visualization as viz

    def leave():
        raise KeyboardInterrupt  # what the user does after watching

    monkeypatch.setattr(viz.serve, "_wait_forever", leave)
    _, plan, _ = view_files
    port = _free_port()
    assert main(["view", str(plan), "--port", str(port)]) == 0
    assert f"http://localhost:{port}" in capsys.readouterr().out
    busy = viz.start_meshcat()  # holds its port while alive
    taken = int(busy.web_url().rsplit(":", 1)[1])
    rc = main(["view", str(plan), "--port", str(taken)])
    err = capsys.readouterr().err
    assert rc == 2 and f"cannot start Meshcat on port {taken}" in err, err


# ----------------------------------------------------------------------------- study arguments
@pytest.mark.parametrize("jobs", ["0", "-2"])
def test_study_jobs_must_be_positive(tmp_path, capsys, jobs, no_planning):
    out = tmp_path / "study"
    with pytest.raises(SystemExit) as e:
        main(["study", "hoist_over", "--runs", "1", "--jobs", jobs, "-o", str(out)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and "positive" in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow
def test_study_seed_is_the_base_seed_of_the_guess_and_the_sweep(tmp_path):
    """``study --seed 5 --runs 2 --jobs 1``: every plan's RRT* seed is 5 and sweep run i uses
    seed 5 + i, on a small open-floor scenario."""
    scenario = tmp_path / "open.yaml"
    scenario.write_text(OPEN_FLOOR)
    out = tmp_path / "study"
    assert main(["study", str(scenario), "--runs", "2", "--jobs", "1", "--seed", "5", "-o", str(out)]) == 0
    rows = json.loads((out / "runs.json").read_text())
    assert sorted({(r["run"], r["seed"]) for r in rows}) == [(0, 5), (1, 6)]
    for model in ("CM", "SM", "NFM"):
        plan = load_plan(next(out.rglob(f"plan_{model}.npz")))
        assert int(plan.extras["seed"]) == 5


# ----------------------------------------------------------------------------- planning promises
def test_force_headroom_without_room_at_the_goal_exits_1_before_optimizing(tmp_path, capsys, no_planning):
    """Holding the payload takes -4.905 N of the hoist's [-7.5, -2.0] N plus its 1 N dry
    friction; 2.6 N of headroom (below half of the narrowest range, so a valid value) leaves
    [-4.9, -4.6]: no way to stay at rest at the goal. Reported before any guess or solve."""
    path = tmp_path / "open.yaml"
    path.write_text(OPEN_FLOOR)
    out = tmp_path / "p.npz"
    rc, _, err = run_cli(["plan", path, "-o", out, "--quiet", "--force-headroom", "2.6"], capsys)
    assert rc == 1, err
    assert "infeasible limits" in err and "force_hoist" in err and "at rest at the goal" in err, err
    assert files_in(tmp_path) == {"open.yaml"}


def test_plan_with_snopt_is_verified(tmp_path, capsys):
    path = tmp_path / "open.yaml"
    path.write_text(OPEN_FLOOR)
    out = tmp_path / "p.npz"
    rc, _, err = run_cli(["plan", path, "-o", out, "--quiet", "--solver", "snopt"], capsys)
    assert rc == 0, err
    plan = load_plan(out)
    assert plan.success and str(plan.extras["solver"]) == "snopt"
    assert json.loads(str(plan.extras["recheck"]))["passed"] is True
    assert all(s["status"].startswith("SNOPT") for s in json.loads(str(plan.extras["solves"])))
