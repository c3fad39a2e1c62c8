"""Meshcat scene, replay, static HTML, live visualizer and ``drake-crane view``.

What was sent is checked two ways: ``Meshcat.HasPath`` on the live instance, and the
commands embedded in the ``StaticHtml()`` page (decoded by ``meshcat_html``).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

import meshcat_html as mh
from crane_test_data import make_plan, make_simulation
from drake_crane import cli
from drake_crane import visualization as viz
from drake_crane.dynamics import payload_position_from_state
from drake_crane.files import save_plan, save_simulation
from drake_crane.reference_plant import ReferenceCranePlant
from drake_crane.scenario import load_scenario

SCENARIOS = ("three_obstacles", "hoist_over")
LIFT = {"three_obstacles": 0.2, "hoist_over": 0.3}


@pytest.fixture(scope="module")
def meshcat() -> Meshcat:
    return Meshcat(MeshcatParams(host="localhost"))


@pytest.fixture(scope="module", params=SCENARIOS)
def case(request):
    """(scenario, plan, simulations) for one built-in scenario."""
    scenario = load_scenario(request.param)
    plan = make_plan(scenario, duration=3.0, lift=LIFT[request.param])
    sims = {"CM": make_simulation(scenario, plan, 0.01, lift=LIFT[request.param]),
            "SM": make_simulation(scenario, plan, -0.01, model="SM", lift=LIFT[request.param]),
            "NFM": make_simulation(scenario, plan, 0.02, model="NFM", settle=1.0,
                                   lift=LIFT[request.param])}
    return scenario, plan, sims


def _expected_paths(scenario, sims) -> list[str]:
    paths = ["/workspace/floor", "/workspace/limits", "/workspace/start", "/workspace/goal",
             "/workspace/runway/rail_left", "/workspace/runway/rail_right",
             "/plan/path", "/plan/trolley_path"]
    for box in scenario.obstacles:
        paths += [f"/obstacles/{box.name}/box", f"/obstacles/{box.name}/label"]
    for name in sims:
        paths += [f"/sim/{name}/path", f"/workspace/legend/{name}"]
    for crane in ["/plan/crane"] + [f"/sim/{n}/crane" for n in sims]:
        paths += [f"{crane}/payload/sphere", f"{crane}/rope/line", f"{crane}/trolley/body",
                  f"{crane}/bridge/beam"]
    return paths


def test_scene_objects_and_animation(meshcat, case):
    scenario, plan, sims = case
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plan, sims)
    for path in _expected_paths(scenario, sims):
        assert meshcat.HasPath(path), path
    assert info.simulations == ["CM", "SM", "NFM"]
    longest = max(float(s.t[-1]) for s in sims.values())
    assert info.duration == pytest.approx(longest)
    assert (info.frames - 1) / info.fps == pytest.approx(info.duration)

    msgs = mh.messages(meshcat.StaticHtml())
    sent = mh.object_paths(msgs)
    for path in _expected_paths(scenario, sims):
        assert any(p.startswith(path) for p in sent), path
    assert mh.animation_duration(msgs) == pytest.approx(info.duration)
    # The ghost follows the plan: at rest at the start, at the goal from T on.
    t, positions = mh.track(msgs, "/plan/crane/payload", ".position")
    np.testing.assert_allclose(positions[0], scenario.start, atol=1e-9)
    np.testing.assert_allclose(positions[-1], scenario.goal, atol=1e-6)
    k = int(np.searchsorted(t, 1.5))
    np.testing.assert_allclose(positions[k], viz.plan_payload(plan, t[k]), atol=1e-9)
    # The simulated payload follows its own states; the rope is stretched to L.
    t, positions = mh.track(msgs, "/sim/NFM/crane/payload", ".position")
    np.testing.assert_allclose(positions[k], payload_position_from_state(
        viz.simulation_states(sims["NFM"], t[k])), atol=1e-9)
    t, scales = mh.track(msgs, "/sim/CM/crane/rope", ".scale")
    np.testing.assert_allclose([s[2] for s in scales], viz.simulation_states(sims["CM"], t)[:, 4])
    # Paths are tubes through the sampled payload positions.
    path_msg = next(m for m in msgs if m.get("type") == "set_object"
                    and m["path"].startswith("/sim/SM/path"))
    vertices = path_msg["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    vertices = vertices.reshape(-1, 3).astype(float)
    for point in sims["SM"].payload[::50]:
        nearest = np.min(np.linalg.norm(vertices - point, axis=1))
        assert nearest <= 0.01, point


def test_animation_length_equals_plan_duration(meshcat):
    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=2.37, lift=0.3)
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plan, fps=25.0)
    assert info.duration == pytest.approx(plan.duration)
    assert mh.animation_duration(mh.messages(meshcat.StaticHtml())) == pytest.approx(plan.duration)
    assert meshcat.HasPath("/plan/crane/payload")
    assert not meshcat.HasPath("/sim")


def test_collision_turns_box_red(meshcat):
    """A real-format metrics entry flags wall_a; the red box shows while the payload is in it."""
    scenario = load_scenario("three_obstacles")
    plan = make_plan(scenario, lift=0.2)  # the straight test path goes through wall_a
    metrics = {"boxes": {
        "wall_a": {"payload": {"samples": 12, "max_depth": 0.02, "first_time": 0.9, "min_clearance": -0.02},
                   "rope": {"samples": 0, "max_depth": 0.0, "first_time": None, "min_clearance": 0.1}},
        "block_c": {"payload": {"samples": 0, "first_time": None},
                    "rope": {"samples": 0, "first_time": None}}}, "any": True}
    sim = make_simulation(scenario, plan, 0.0, collisions=metrics, lift=0.2)
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plan, {"CM": sim})
    assert meshcat.HasPath("/sim/CM/collisions/wall_a")
    assert not meshcat.HasPath("/sim/CM/collisions/block_c")
    (t0, t1), = info.collisions["CM"]["wall_a"]
    inside = viz.sampled_collision_intervals(sim, scenario.obstacles[0])
    assert (t0, t1) == inside[0] and 0.0 < t0 < t1 < plan.duration
    times, values = mh.track(mh.messages(meshcat.StaticHtml()), "/sim/CM/collisions/wall_a", ".visible")
    assert values[0] is False and True in values
    on = times[values.index(True)]
    assert abs(on - t0) <= 1.0 / info.fps


@pytest.mark.parametrize("metrics, expected", [
    ({}, {}),
    ({"collisions": {"a": 1.0}}, {"a": [(1.0, 1.25)]}),
    ({"collisions": {"a": [0.5, 0.6, 2.0]}}, {"a": [(0.5, 0.85), (2.0, 2.25)]}),
    ({"collisions": {"a": {"first_time": 1.0, "last_time": 2.0}}}, {"a": [(1.0, 2.0)]}),
    ({"collisions": {"a": {"intervals": [[1.0, 1.5]], "first_time": 1.0}}}, {"a": [(1.0, 1.5)]}),
    ({"collisions": [{"box": "a", "time": 3.0}, {"name": "b", "first_time": 0.0}]},
     {"a": [(3.0, 3.25)], "b": [(0.0, 0.25)]}),
    ({"collisions": {"a": {"first_time": None}, "b": {"collided": False, "first_time": 1.0},
                     "c": {"samples": 0, "first_time": 1.0}}}, {}),
    ({"collisions": {"boxes": {"a": {"payload": {"samples": 0, "first_time": None},
                                     "rope": {"samples": 3, "first_time": 1.0}}}}}, {"a": [(1.0, 1.25)]}),
    ({"collisions": "garbage"}, {}),
    ({"collisions": {"a": "soon", "b": {"first_time": "nan"}}}, {}),
    (None, {}),
])
def test_collision_metrics_are_read_defensively(metrics, expected):
    assert viz.collision_intervals(metrics, duration=10.0) == expected


def test_live_visualizer_on_the_plant(meshcat):
    """The visualizer takes ReferenceCranePlant's state port; holding force keeps the payload at rest."""
    scenario = load_scenario("three_obstacles")
    builder = DiagramBuilder()
    plant = builder.AddSystem(ReferenceCranePlant(scenario.crane, initial_payload=scenario.start))
    hold = -scenario.crane.mass_payload * scenario.crane.gravity
    force = builder.AddSystem(ConstantVectorSource([0.0, 0.0, hold]))
    friction = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
    builder.Connect(force.get_output_port(), plant.get_actuation_input_port())
    builder.Connect(friction.get_output_port(), plant.get_friction_input_port())
    viz.clear_scene(meshcat)
    visualizer = viz.add_visualizer(builder, plant.GetOutputPort("state"), meshcat, scenario,
                                    period=0.05)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    visualizer.StartRecording()
    simulator.AdvanceTo(0.5)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    for path in ("/live/crane/payload/sphere", "/live/crane/rope/line", "/live/trail",
                 "/live/collisions/wall_a", "/obstacles/wall_a/box", "/workspace/limits"):
        assert meshcat.HasPath(path), path
    msgs = mh.messages(meshcat.StaticHtml())
    times, positions = mh.track(msgs, "/live/crane/payload", ".position")
    assert times[-1] == pytest.approx(0.5, abs=0.05) and len(times) >= 10
    np.testing.assert_allclose(positions[-1], scenario.start, atol=1e-6)
    times, visible = mh.track(msgs, "/live/collisions/wall_a", ".visible")
    assert times[0] == 0.0 and visible == [False]  # keyed at the start, nothing hit since
    meshcat.DeleteRecording()


def test_crane_poses_match_kinematics():
    state = np.array([0.2, 0, 0.3, 0, 0.5, 0, 1.3, 0, 0.2, 0])
    poses = viz.crane_poses(state)
    payload = payload_position_from_state(state)
    np.testing.assert_allclose(poses["payload"].translation(), payload)
    # The rope's -z axis, scaled by L from the trolley, reaches the payload.
    tip = poses["rope"].translation() + poses["rope"].rotation().matrix() @ [0, 0, -state[4]]
    np.testing.assert_allclose(tip, payload, atol=1e-12)


def test_view_command_writes_html(tmp_path, case):
    scenario, plan, sims = case
    plan_file = save_plan(tmp_path / "plan.npz", plan)
    sim_files = [save_simulation(tmp_path / f"{name.lower()}.npz", sim) for name, sim in sims.items()]
    out = tmp_path / "out" / "replay.html"
    assert cli.main(["view", str(plan_file), *map(str, sim_files), "--html", str(out)]) == 0
    assert out.stat().st_size > 1_000_000
    sent = mh.object_paths(mh.messages(out))
    assert {"/sim/CM/path", "/sim/SM/path", "/sim/NFM/path"} <= {"/".join(p.split("/")[:4]) for p in sent}
    assert not list(out.parent.glob(".*.tmp"))  # written atomically


def test_view_command_serves_and_prints_url(tmp_path, monkeypatch, capsys):
    scenario = load_scenario("hoist_over")
    plan_file = save_plan(tmp_path / "plan.npz", make_plan(scenario, lift=0.3))

    def stop():
        raise KeyboardInterrupt

    monkeypatch.setattr(viz.serve, "_wait_forever", stop)
    assert cli.main(["view", str(plan_file)]) == 0
    assert "http://localhost:" in capsys.readouterr().out


def test_view_command_reports_bad_files(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path / "missing.npz"), "--html", str(tmp_path / "x.html")]) == 2
    assert "missing.npz" in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


def test_view_takes_several_plans_as_the_replay_of_run_has_them(tmp_path):
    """``view CM.npz SM.npz NFM.npz sim...`` rebuilds the three-plan replay of ``run``."""
    scenario = load_scenario("hoist_over")
    files = []
    for model, duration in (("CM", 3.0), ("SM", 2.8), ("NFM", 2.6)):
        plan = make_plan(scenario, duration=duration, lift=0.3, model=model)
        files.append(save_plan(tmp_path / f"plan_{model}.npz", plan))
        files.append(save_simulation(tmp_path / f"sim_{model}.npz", make_simulation(scenario, plan, lift=0.3)))
    out = tmp_path / "replay.html"
    assert cli.main(["view", *map(str, files), "--html", str(out)]) == 0
    sent = {"/".join(p.split("/")[:3]) for p in mh.object_paths(mh.messages(out))}
    assert {f"/plan/{m}" for m in ("CM", "SM", "NFM")} | {f"/sim/{m}" for m in ("CM", "SM", "NFM")} <= sent


def test_view_refuses_a_simulation_of_another_scenario(tmp_path, capsys):
    """A hoist_over plan with a three_obstacles simulation used to be drawn silently."""
    from drake_crane.scenario import scenario_to_text

    hoist, other = load_scenario("hoist_over"), load_scenario("three_obstacles")
    plan_file = save_plan(tmp_path / "plan.npz", make_plan(hoist, lift=0.3))
    sim = make_simulation(other, make_plan(other, lift=0.2), lift=0.2)
    sim.extras["scenario"] = np.array(scenario_to_text(other))
    sim_file = save_simulation(tmp_path / "sim.npz", sim)
    out = tmp_path / "replay.html"
    assert cli.main(["view", str(plan_file), str(sim_file), "--html", str(out)]) == 2
    err = capsys.readouterr().err
    assert "sim.npz" in err and "three_obstacles" in err and "hoist_over" in err and err.count("\n") == 1
    assert not out.exists()
    assert cli.main(["view", str(sim_file), str(plan_file), "--html", str(out)]) == 2  # plan first
    assert "it is a simulation file; pass a plan file here" in capsys.readouterr().err


def test_several_plans_pair_with_their_simulations(meshcat):
    """Plans by model: each has its ghost beside the simulation of the same name."""
    scenario = load_scenario("hoist_over")
    plans = {m: make_plan(scenario, duration=d, lift=0.3, model=m)
             for m, d in (("CM", 3.0), ("SM", 2.8), ("NFM", 2.6))}
    sims = [make_simulation(scenario, plans[m], 0.01, lift=0.3, settle=s) for m, s in
            (("CM", 1.0), ("SM", 0.5), ("NFM", 0.2))]  # a list: named by metrics["model"]
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plans, sims)
    assert info.simulations == ["CM", "SM", "NFM"]
    assert info.duration == pytest.approx(4.0)
    for m in plans:
        for path in (f"/plan/{m}/path", f"/plan/{m}/crane/payload/sphere", f"/sim/{m}/path",
                     f"/sim/{m}/crane/payload/sphere", f"/workspace/legend/{m}"):
            assert meshcat.HasPath(path), path
    msgs = mh.messages(meshcat.StaticHtml())
    t, positions = mh.track(msgs, "/plan/NFM/crane/payload", ".position")
    k = int(np.searchsorted(t, 2.6))  # the NFM plan ends first and stays at the goal
    np.testing.assert_allclose(positions[k], scenario.goal, atol=1e-6)


@pytest.mark.slow
def test_replay_of_a_real_closed_loop_run(tmp_path):
    """The simulator's own metrics format drives the highlight (the test path hits the walls)."""
    from drake_crane.simulation import simulate_plan

    scenario = load_scenario("three_obstacles")
    plan = make_plan(scenario, duration=4.0, lift=0.2)
    sim = simulate_plan(scenario, plan)
    out = viz.write_html_replay(scenario, plan, [sim], tmp_path / "replay.html")
    sent = mh.object_paths(mh.messages(out))
    reported = viz.collision_intervals(sim.metrics, 10.0)
    assert "wall_a" in reported
    assert any(p.startswith("/sim/CM/collisions/wall_a") for p in sent)


def test_replay_marks_where_new_plans_took_effect_and_the_pushes(meshcat):
    """A real run with replanning (a new plan at 1.2 s) and a push: a dot at the payload for each."""
    from drake_crane.simulation import Push, simulate_plan

    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=3.0, lift=0.3)
    new = make_plan(scenario, duration=2.5, lift=0.2, start=plan.derivatives_at(1.2)[:, 0])
    sim = simulate_plan(scenario, plan, replan=lambda state, t: new if abs(t - 1.2) < 1e-9 else None,
                        replan_hz=10.0, pushes=[Push(2.0, (0.05, 0.0, 0.0))])
    marks = viz.event_marks(sim)
    for kind, when in (("replans", 1.2), ("pushes", 2.0)):
        (point,) = marks[kind]
        np.testing.assert_allclose(point, sim.payload[np.argmin(np.abs(sim.t - when))], atol=1e-12)
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plan, {"CM": sim})
    assert "/sim/CM/replans" in info.paths and "/sim/CM/pushes" in info.paths
    assert meshcat.HasPath("/sim/CM/replans/0") and not meshcat.HasPath("/sim/CM/replans/1")
    assert meshcat.HasPath("/sim/CM/pushes/0")


def test_diverged_samples_are_skipped(meshcat):
    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, lift=0.3)
    sim = make_simulation(scenario, plan, 0.01, lift=0.3)
    sim.states[100:120] = np.nan
    sim.payload[100:120] = np.nan
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plan, {"CM": sim})
    _, positions = mh.track(mh.messages(meshcat.StaticHtml()), "/sim/CM/crane/payload", ".position")
    assert np.all(np.isfinite(positions)) and len(positions) == info.frames


def test_side_by_side_panels(meshcat):
    scenario = load_scenario("three_obstacles")
    plans = {m: make_plan(scenario, duration=3.0, lift=0.2, model=m) for m in ("CM", "SM", "NFM")}
    sims = {m: make_simulation(scenario, plans[m], 0.01, lift=0.2, model=m) for m in plans}
    viz.clear_scene(meshcat)
    info = viz.replay(meshcat, scenario, plans, sims, side_by_side=True)
    for i, m in enumerate(sims):
        for path in (f"/sim/{m}/scene/obstacles/wall_a/box", f"/sim/{m}/scene/workspace/floor",
                     f"/sim/{m}/plan/crane/payload/sphere", f"/sim/{m}/crane/payload/sphere",
                     f"/sim/{m}/path", f"/sim/{m}/title"):
            assert meshcat.HasPath(path), path
    assert not meshcat.HasPath("/plan") and not meshcat.HasPath("/obstacles")
    msgs = mh.messages(meshcat.StaticHtml())
    offsets = {m["path"]: m["matrix"][12] for m in msgs
               if m.get("type") == "set_transform" and m["path"] in ("/sim/CM", "/sim/SM", "/sim/NFM")}
    spacing = viz.panel_spacing(scenario)
    assert offsets == pytest.approx({"/sim/CM": 0.0, "/sim/SM": spacing, "/sim/NFM": 2 * spacing})
    assert mh.animation_duration(msgs) == pytest.approx(info.duration)
    # Inside its panel, each crane moves in the scenario's own coordinates.
    _, positions = mh.track(msgs, "/sim/NFM/plan/crane/payload", ".position")
    np.testing.assert_allclose(positions[0], scenario.start, atol=1e-9)


def test_closed_loop_run_watched_live(meshcat):
    """``simulate_plan(..., meshcat=...)`` wires the live visualizer into the closed loop."""
    from drake_crane.simulation import simulate_plan

    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=2.5, model="CM")
    viz.clear_scene(meshcat)
    watched = simulate_plan(scenario, plan, meshcat=meshcat, settle=0.5)
    for path in ("/live/crane/payload/sphere", "/live/crane/rope/line", "/live/trail",
                 "/obstacles/wall/box"):
        assert meshcat.HasPath(path), path
    # The last live frame shows the payload where the run ended.
    matrix = mh.decode(meshcat._GetPackedTransform("/live/crane/payload"))["matrix"]
    np.testing.assert_allclose(matrix[12:15], watched.payload[-1], atol=2e-3)
    # Watching does not change the run beyond the integration accuracy.
    plain = simulate_plan(scenario, plan, settle=0.5)
    np.testing.assert_allclose(watched.payload[-1], plain.payload[-1], atol=1e-5)


def test_html_export_prints_nothing_about_a_server(tmp_path):
    """``view --html`` writes a file: no 'Meshcat listening ... http://localhost' (Drake's
    INFO log of the server it needs internally) on either stream."""
    import subprocess
    import sys
    from pathlib import Path

    scenario = load_scenario("hoist_over")
    plan_file = save_plan(tmp_path / "plan.npz", make_plan(scenario, duration=1.5, lift=0.3))
    out = tmp_path / "replay.html"
    script = Path(sys.executable).parent / "drake-crane"
    r = subprocess.run([str(script), "view", str(plan_file), "--html", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 100_000
    printed = r.stdout + r.stderr
    assert "listening" not in printed.lower() and "http" not in printed, printed
    assert printed.strip().startswith(f"wrote {out}")


def _material_rgb(msgs, path: str) -> int:
    """The 0xRRGGBB colour of the (first) object set under ``path``."""
    for m in msgs:
        if m.get("type") == "set_object" and m["path"].startswith(path):
            return int(m["object"]["materials"][0]["color"])
    raise KeyError(path)


@pytest.mark.parametrize("layout", ["one plan", "one plan, simulations", "plans by model",
                                    "plans by model, simulations"])
def test_legend_colours_are_the_drawn_paths_colours(meshcat, layout):
    """Each legend entry is written in the colour of the path it names (read from the page)."""
    scenario = load_scenario("hoist_over")
    models = (("CM", 3.0), ("SM", 2.8), ("NFM", 2.6))
    by_model = "by model" in layout
    plans = ({m: make_plan(scenario, duration=d, lift=0.3, model=m) for m, d in models} if by_model
             else make_plan(scenario, duration=3.0, lift=0.3))
    sims = {}
    if "simulations" in layout:
        sims = {m: make_simulation(scenario, plans[m] if by_model else plans, 0.01, model=m, lift=0.3)
                for m, _ in models[:2]}  # NFM's plan has no simulation
    viz.clear_scene(meshcat)
    viz.replay(meshcat, scenario, plans, sims)
    msgs = mh.messages(meshcat.StaticHtml())
    legend = sorted({p.split("/")[3] for p in mh.object_paths(msgs) if p.startswith("/workspace/legend/")})
    drawn = {"plan": "/plan/path"} if not by_model else {m: f"/plan/{m}/path" for m, _ in models}
    drawn.update({m: f"/sim/{m}/path" for m in sims})
    expected = sorted(drawn) + (["faint_plan"] if by_model and sims else [])
    assert legend == sorted(expected)
    for name, path in drawn.items():
        assert _material_rgb(msgs, f"/workspace/legend/{name}") == _material_rgb(msgs, path), (layout, name)


def test_cylinders_in_the_scene_and_the_html_replay(tmp_path):
    """Cylinders are drawn as cylinders (static scene and the red collision copy) in the HTML
    of a real closed-loop run whose straight test path runs into one."""
    from layouts import columns

    from drake_crane.simulation import simulate_plan

    scenario = columns()
    plan = make_plan(scenario, duration=4.0, lift=0.2)
    sim = simulate_plan(scenario, plan)
    assert viz.collision_intervals(sim.metrics, 10.0).keys() >= {"column_b"}
    msgs = mh.messages(viz.write_html_replay(scenario, plan, [sim], tmp_path / "replay.html"))
    geometry = {m["path"]: m["object"]["geometries"][0]["type"] for m in msgs
                if m.get("type") == "set_object" and "geometries" in m.get("object", {})}
    for obstacle in scenario.obstacles:
        assert geometry[f"/obstacles/{obstacle.name}/box"] == "CylinderGeometry"
    assert geometry["/sim/CM/collisions/column_b"] == "CylinderGeometry"
