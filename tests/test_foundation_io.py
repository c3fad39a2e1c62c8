"""Plan and simulation files (FORMAT.md): round trips, Plan.derivatives_at, checked reading."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from drake_crane.errors import PlanFileError
from drake_crane.files import (PLAN_KEYS, Plan, Simulation, load_plan, load_simulation, save_plan,
                            save_simulation, versions)


def make_plan(rng, n=12, start_at_rest=False) -> Plan:
    """A plan whose knots come from integrating the piecewise-constant snap 4 times
    (numpy Polynomial.integ with the knot values as integration constants)."""
    h = rng.uniform(0.01, 0.05, n)
    t = np.concatenate([[0.0], np.cumsum(h)])
    snap = rng.uniform(-50, 50, (n, 3))
    flat = np.zeros((n + 1, 3, 4))
    flat[0, :, 0] = rng.uniform(0, 0.5, 3)
    if not start_at_rest:
        flat[0, :, 1:] = rng.uniform(-1, 1, (3, 3))
    for k in range(n):
        for axis in range(3):
            p = Polynomial([snap[k, axis]])
            for order in (3, 2, 1, 0):  # jerk, acceleration, velocity, position
                p = p.integ(k=flat[k, axis, order])
            for order in range(4):
                flat[k + 1, axis, order] = p.deriv(order)(h[k])
    return Plan(t=t, flat=flat.reshape(n + 1, 12), snap=snap, states=rng.normal(size=(n + 1, 10)),
                forces=rng.normal(size=(n + 1, 3)), model="SM", scenario="name: test\n",
                solve_time=1.25, success=True, extras={"guess_t": np.linspace(0, 1, 5)})


def test_plan_round_trip(tmp_path):
    plan = make_plan(np.random.default_rng(30))
    path = save_plan(tmp_path / "sub" / "plan.npz", plan)
    assert path.exists() and sorted(p.name for p in path.parent.iterdir()) == ["plan.npz"]  # atomic, no temp left
    loaded = load_plan(path)
    for key in ("t", "flat", "snap", "states", "forces"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(plan, key))
    assert (loaded.model, loaded.scenario, loaded.solve_time, loaded.success) == ("SM", "name: test\n", 1.25, True)
    assert isinstance(loaded.success, bool) and isinstance(loaded.model, str)
    np.testing.assert_array_equal(loaded.extras["guess_t"], plan.extras["guess_t"])
    assert loaded.duration == pytest.approx(plan.t[-1])
    with np.load(path) as raw:
        assert set(PLAN_KEYS) <= set(raw.files)  # FORMAT.md keys, readable by other tools
        assert raw["flat"].shape == (13, 12) and raw["snap"].shape == (12, 3)


def test_derivatives_at_knots_and_continuity():
    plan = make_plan(np.random.default_rng(31))
    n = len(plan.snap)
    d = plan.derivatives_at(plan.t)
    assert d.shape == (n + 1, 3, 5)
    np.testing.assert_allclose(d[..., :4], plan.flat.reshape(n + 1, 3, 4), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(d[:-1, :, 4], plan.snap)
    # continuity of position..jerk across the knots (left limit = value); snap jumps
    eps = 1e-9
    left = plan.derivatives_at(plan.t[1:-1] - eps)
    right = plan.derivatives_at(plan.t[1:-1])
    np.testing.assert_allclose(left[..., :4], right[..., :4], atol=1e-6)
    np.testing.assert_array_equal(left[..., 4], plan.snap[:-1])
    np.testing.assert_array_equal(right[..., 4], plan.snap[1:])
    # each order is the time derivative of the one below (central differences inside pieces)
    times = 0.5 * (plan.t[:-1] + plan.t[1:])
    h = 1e-5
    fd = (plan.derivatives_at(times + h) - plan.derivatives_at(times - h)) / (2 * h)
    np.testing.assert_allclose(fd[..., :4], plan.derivatives_at(times)[..., 1:], rtol=1e-6, atol=1e-6)
    # shapes: scalar and 2-D time arrays
    assert plan.derivatives_at(0.1).shape == (3, 5)
    assert plan.derivatives_at(np.zeros((2, 4))).shape == (2, 4, 3, 5)


def test_derivatives_outside_the_plan_are_at_rest():
    plan = make_plan(np.random.default_rng(32), start_at_rest=True)
    end = plan.derivatives_at(plan.duration)
    for t in (plan.duration + 1e-6, plan.duration + 3.0):
        d = plan.derivatives_at(t)
        np.testing.assert_array_equal(d[:, 0], end[:, 0])
        np.testing.assert_array_equal(d[:, 1:], 0.0)
    d = plan.derivatives_at(-1.0)
    np.testing.assert_array_equal(d[:, 0], plan.flat[0].reshape(3, 4)[:, 0])
    np.testing.assert_array_equal(d[:, 1:], 0.0)


def _save_raw(path, arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("problem, expected", [
    ("missing file", "no such plan file"),
    ("garbage", "not a plan file (.npz): not a zip archive"),
    ("text", "not a plan file (.npz): not a zip archive (it starts with b'name')"),
    ("truncated", "not a readable plan file"),
    ("missing snap", "missing keys ['snap']"),
    ("missing several", "missing keys ['model', 'success']"),
    ("flat shape", "key 'flat' has shape (13, 11), expected (13, 12)"),
    ("snap length", "key 'snap' has shape (11, 3), expected (12, 3)"),
    ("states width", "key 'states' has shape (13, 9)"),
    ("t not from 0", "key 't' must start at 0"),
    ("t decreasing", "key 't' must start at 0 and increase strictly"),
    ("bad model", "key 'model' is 'XM', expected CM, SM or NFM"),
    ("pickled", "not a readable plan file (.npz): an array holds Python objects"),
])
def test_corrupt_plan_files(tmp_path, problem, expected):
    plan = make_plan(np.random.default_rng(33))
    arrays = plan.to_arrays()
    path = tmp_path / "plan.npz"
    if problem == "garbage":
        path.write_bytes(b"this is not a zip file")
    elif problem == "text":  # e.g. a scenario given where the plan goes
        path.write_text("name: hoist_over\ncrane:\n  gravity: 9.81\n")
    elif problem == "truncated":
        save_plan(path, plan)
        path.write_bytes(path.read_bytes()[:200])
    elif problem != "missing file":
        if problem == "missing snap":
            del arrays["snap"]
        elif problem == "missing several":
            del arrays["model"], arrays["success"]
        elif problem == "flat shape":
            arrays["flat"] = arrays["flat"][:, :11]
        elif problem == "snap length":
            arrays["snap"] = arrays["snap"][:-1]
        elif problem == "states width":
            arrays["states"] = arrays["states"][:, :9]
        elif problem == "t not from 0":
            arrays["t"] = arrays["t"] + 0.5
        elif problem == "t decreasing":
            arrays["t"] = arrays["t"][::-1].copy()
        elif problem == "bad model":
            arrays["model"] = np.array("XM")
        elif problem == "pickled":
            arrays["scenario"] = np.array([{"a": 1}], dtype=object)
        _save_raw(path, arrays)
    with pytest.raises(PlanFileError) as info:
        load_plan(path)
    assert expected in str(info.value)
    assert str(path) in str(info.value) and "allow_pickle" not in str(info.value)
    assert info.value.exit_code == 2


def make_simulation(rng, m=50):
    return Simulation(t=np.linspace(0, 1, m), states=rng.normal(size=(m, 10)), forces=rng.normal(size=(m, 3)),
                      payload=rng.normal(size=(m, 3)),
                      metrics={"collisions": 0, "stop_time": 2.5, "residual_oscillation": 1e-3},
                      extras={"plan_model": np.array("CM")})


def test_simulation_round_trip(tmp_path):
    sim = make_simulation(np.random.default_rng(34))
    path = save_simulation(tmp_path / "sim.npz", sim)
    loaded = load_simulation(path)
    for key in ("t", "states", "forces", "payload"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(sim, key))
    assert loaded.metrics == sim.metrics
    assert str(loaded.extras["plan_model"]) == "CM"


@pytest.mark.parametrize("problem, expected", [
    ("metrics not json", "key 'metrics' is not JSON"),
    ("payload shape", "key 'payload' has shape (50, 2), expected (50, 3)"),
    ("missing states", "missing keys ['states']"),
])
def test_corrupt_simulation_files(tmp_path, problem, expected):
    arrays = make_simulation(np.random.default_rng(35)).to_arrays()
    if problem == "metrics not json":
        arrays["metrics"] = np.array("{collisions: 0")
    elif problem == "payload shape":
        arrays["payload"] = arrays["payload"][:, :2]
    else:
        del arrays["states"]
    path = _save_raw(tmp_path / "sim.npz", arrays)
    with pytest.raises(PlanFileError) as info:
        load_simulation(path)
    assert expected in str(info.value)
    with pytest.raises(PlanFileError, match="no such simulation file"):
        load_simulation(tmp_path / "absent.npz")


def test_versions_recorded():
    v = versions()
    assert {"python", "drake", "numpy", "drake-crane"} <= set(v)
    assert json.loads(json.dumps(v)) == v
