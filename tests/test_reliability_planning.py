"""Reliability: planning never hands back a bad plan as good, and is deterministic.

* The dense re-check rejects plans that violate each kind of constraint (it is what makes
  ``success`` trustworthy); in particular the ``z_p'' + g >= q_min`` check, which could
  never fail before (its tolerance was infinite because the bound's other side is inf).
* Same scenario, model and seed -> bit-identical plan arrays, also across processes (the
  second run is the installed script in a fresh interpreter with another hash seed).
* Property (hypothesis): random box layouts either plan successfully, with a plan file that
  passes a denser re-check, or fail with exit status 1 and a clear message -- never an
  exception, never status 2 for a valid scenario. Default run: 2 derandomized examples;
  ``pytest -m slow`` runs 15 random ones (``HYPOTHESIS_PROFILE`` does not change these
  counts: each example is a full planning run).

The loader round trip (random valid scenarios) and the flat-map round trip (flat -> state ->
flat on random smooth trajectories) are properties of ``test_foundation_scenario.py`` and
``test_foundation_flatness.py``; they already satisfy the issue and are not repeated here.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from drake_crane.cli import main
from drake_crane.errors import ScenarioError
from drake_crane.files import load_plan
from drake_crane.planning.recheck import recheck
from drake_crane.scenario import load_scenario, scenario_from_text

from crane_test_data import make_plan
from test_reliability_cli import OPEN_FLOOR

PLAN_KEYS = ("t", "flat", "snap", "states", "forces")


# ----------------------------------------------------------------------------- the re-check
def test_recheck_rejects_a_payload_dropping_faster_than_q_min():
    scenario = scenario_from_text(OPEN_FLOOR)
    # Hoist 0.30 m down in 0.5 s: the degree-9 profile reaches z'' ~ -9 m/s^2 (q_min = g / 4).
    plan = make_plan(scenario, duration=0.5, dt=0.02, start=[0.1, 0.1, -0.2], goal=[0.1, 0.1, -0.5])
    report = recheck(scenario, "CM", plan.t, plan.flat, plan.snap)
    check = report.worst("z_acc_plus_g")
    assert check.value < scenario.crane.gravity / 4
    assert not check.ok and not report.passed
    assert np.isfinite(check.tolerance)


def test_recheck_rejects_collisions_and_force_excess():
    scenario = load_scenario("three_obstacles")
    straight = make_plan(scenario, duration=2.5, dt=scenario.planner.dt)  # through wall_a
    report = recheck(scenario, "CM", straight.t, straight.flat, straight.snap)
    assert not report.worst("clearance[wall_a]").ok and not report.passed
    fast = make_plan(scenario_from_text(OPEN_FLOOR), duration=0.4, dt=0.02)  # too fast for 8 N
    report = recheck(scenario_from_text(OPEN_FLOOR), "CM", fast.t, fast.flat, fast.snap)
    assert not report.worst("force_x").ok and not report.passed
    slow = make_plan(scenario_from_text(OPEN_FLOOR), duration=3.0, dt=0.02)
    report = recheck(scenario_from_text(OPEN_FLOOR), "CM", slow.t, slow.flat, slow.snap)
    assert report.worst("force_x").ok and report.worst("z_acc_plus_g").ok  # a slow one is within limits


def _shifted(values, by: float) -> list[float]:
    return [float(v) + by for v in values]


def _tightened(scenario, field: str, values: np.ndarray):
    """``scenario`` with ``limits.<field>`` tightened just inside the plan's range of values."""
    lo, hi = float(values.min()), float(values.max())
    limits = dataclasses.replace(scenario.limits, **{field: [lo - 0.1, hi - max(0.2 * (hi - lo), 0.01)]})
    return dataclasses.replace(scenario, limits=limits)


def test_recheck_rejects_each_remaining_constraint_kind(planned):
    """A verified planner plan passes; each edit below breaks exactly one kind of constraint
    (trolley x / y travel, rope length, rest at start / goal, zero final snap, knot spacing)
    and the re-check fails on exactly that row."""
    scenario = load_scenario("hoist_over")
    plan = planned("hoist_over", "CM")
    assert recheck(scenario, "CM", plan.t, plan.flat, plan.snap).passed
    states = plan.states
    snap = plan.snap.copy()
    snap[-1] += 1e-5  # a final snap 10x the tolerance (too small to show in the knots)
    cases = {
        "trolley_x": (_tightened(scenario, "trolley_x", states[:, 0]), plan.snap),
        "trolley_y": (_tightened(scenario, "trolley_y", states[:, 2]), plan.snap),
        "rope_length": (_tightened(scenario, "rope_length", states[:, 4]), plan.snap),
        "rest_start": (dataclasses.replace(scenario, start=_shifted(scenario.start, 1e-4)), plan.snap),
        "rest_goal": (dataclasses.replace(scenario, goal=_shifted(scenario.goal, 1e-4)), plan.snap),
        "final_snap": (scenario, snap),
        "knot_spacing": (dataclasses.replace(scenario, planner=dataclasses.replace(
            scenario.planner, dt=0.8 * scenario.planner.dt)), plan.snap),
    }
    for name, (edited, s) in cases.items():
        report = recheck(edited, "CM", plan.t, plan.flat, s)
        assert not report.passed, name
        assert [c.name for c in report.failures] == [name], (name, report.summary())


def test_recheck_rope_tension_is_newtons_law_and_fails_for_a_slack_rope(planned):
    """The tension row is the payload's Newton balance m_p |r_p'' + g e_z| (a taut rope pulls
    the payload along its acceleration plus gravity), so it can only fail where the rope goes
    slack: a payload in free fall (r_p'' = -g e_z) fails it."""
    scenario = load_scenario("hoist_over")
    plan = planned("hoist_over", "CM")
    report = recheck(scenario, "CM", plan.t, plan.flat, plan.snap)
    sub = 10
    times = (plan.t[:-1, None] + np.diff(plan.t)[:, None] * np.arange(sub + 1) / sub).ravel()
    q = plan.derivatives_at(times)[:, :, 2] + [0.0, 0.0, scenario.crane.gravity]
    newton = scenario.crane.mass_payload * np.linalg.norm(q, axis=1)
    tension = report.worst("rope_tension")
    assert tension.ok and tension.value == pytest.approx(newton.min(), rel=1e-9)
    free_fall = scenario_from_text(OPEN_FLOOR)
    g = free_fall.crane.gravity
    t = np.linspace(0.0, 0.2, 11)
    flat = np.zeros((11, 12))
    flat[:, 0], flat[:, 4] = 0.1, 0.1
    flat[:, 8], flat[:, 9], flat[:, 10] = -0.2 - g * t ** 2 / 2, -g * t, -g
    with np.errstate(invalid="ignore", divide="ignore"):
        report = recheck(free_fall, "CM", t, flat, np.zeros((10, 3)), q_min_fraction=-10.0)
    assert report.worst("z_acc_plus_g").ok  # (switched off by the very negative q_min)
    assert not report.worst("rope_tension").ok and not report.passed


# ----------------------------------------------------------------------------- determinism
def _arrays(path: Path) -> dict:
    plan = load_plan(path)
    out = {k: getattr(plan, k) for k in PLAN_KEYS}
    out.update({k: plan.extras[k] for k in ("guess_flat", "guess_t", "guess_waypoints")})
    out["model"], out["scenario"], out["success"] = plan.model, plan.scenario, plan.success
    return out


def test_same_scenario_model_seed_give_bit_identical_plans(tmp_path, capsys):
    scenario = tmp_path / "wall.yaml"
    scenario.write_text(OPEN_FLOOR)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert main(["plan", str(scenario), "--model", "SM", "--seed", "5", "-o", str(a), "--quiet"]) == 0
    env = dict(os.environ, PYTHONHASHSEED="12345")
    r = subprocess.run([str(Path(sys.executable).parent / "drake-crane"), "plan", str(scenario), "--model", "SM",
                        "--seed", "5", "-o", str(b), "--quiet"], capture_output=True, text=True, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    A, B = _arrays(a), _arrays(b)
    for key in A:
        if isinstance(A[key], np.ndarray):
            assert A[key].dtype == B[key].dtype and np.array_equal(A[key], B[key]), key
        else:
            assert A[key] == B[key], key
    assert A["success"] is True


@pytest.mark.slow
def test_full_shared_plan_is_bit_identical(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for out in (a, b):
        assert main(["plan", "hoist_over", "--model", "NFM", "-o", str(out), "--quiet"]) == 0
    A, B = _arrays(a), _arrays(b)
    for key in PLAN_KEYS + ("guess_flat",):
        assert np.array_equal(A[key], B[key]), key


# ----------------------------------------------------------------------------- random layouts
LAYOUT_BASE = OPEN_FLOOR.replace("goal: [0.25, 0.20, -0.45]", "goal: [0.32, 0.34, -0.45]")


@st.composite
def box_layouts(draw):
    """1-3 boxes between start and goal, standing on the floor or hanging from above."""
    boxes = []
    for i in range(draw(st.integers(1, 3))):
        x0 = draw(st.floats(0.12, 0.30))
        y0 = draw(st.floats(0.05, 0.35))
        w = draw(st.floats(0.02, 0.12))
        d = draw(st.floats(0.02, 0.25))
        if draw(st.booleans()):  # standing
            z = [-0.75, draw(st.floats(-0.60, -0.15))]
        else:  # hanging: the payload may pass under, the rope may not
            z = [draw(st.floats(-0.40, -0.15)), -0.02]
        boxes.append(f"  - {{name: box{i}, x: [{x0:.4f}, {x0 + w:.4f}], y: [{y0:.4f}, {y0 + d:.4f}], "
                     f"z: [{z[0]:.4f}, {z[1]:.4f}]}}")
    text = LAYOUT_BASE.replace("obstacles: []", "obstacles:\n" + "\n".join(boxes))
    try:
        scenario_from_text(text)
    except ScenarioError:  # start or goal too close to a box: not a valid scenario
        assume(False)
    return text, draw(st.sampled_from(["CM", "SM", "NFM"]))


def _plan_layout(tmp: Path, text: str, model: str) -> None:
    tmp.mkdir(parents=True, exist_ok=True)
    path = tmp / "layout.yaml"
    path.write_text(text)
    out = tmp / "plan.npz"
    out.unlink(missing_ok=True)
    import io as _io
    from contextlib import redirect_stderr, redirect_stdout
    so, se = _io.StringIO(), _io.StringIO()
    with redirect_stdout(so), redirect_stderr(se):
        rc = main(["plan", str(path), "--model", model, "-o", str(out), "--quiet"])
    err = se.getvalue()
    assert rc in (0, 1), (rc, err, text)
    event(f"exit {rc}")  # pytest --hypothesis-show-statistics shows how many planned / failed
    if rc == 0:
        plan = load_plan(out)
        assert plan.success and plan.model == model
        scenario = scenario_from_text(plan.scenario)
        assert scenario == scenario_from_text(text)
        dense = recheck(scenario, model, plan.t, plan.flat, plan.snap, sub=40)  # 4x denser than the planner's
        assert dense.passed, dense.summary()
    else:
        assert not out.exists()
        assert err.startswith("drake-crane plan: error: ") and err.rstrip().count("\n") == 0, err
        assert ("solver status" in err) or ("no initial guess" in err), err
    assert [p.name for p in tmp.iterdir() if p.name.endswith(".tmp")] == []


@settings(max_examples=2, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.filter_too_much])
@given(layout=box_layouts())
def test_random_layouts_plan_or_fail_cleanly(tmp_path, layout):
    _plan_layout(tmp_path / "case", *layout)


@pytest.mark.slow
@settings(max_examples=15, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.filter_too_much])
@given(layout=box_layouts())
def test_random_layouts_plan_or_fail_cleanly_many(tmp_path, layout):
    _plan_layout(tmp_path / "case", *layout)
