"""PI controllers with back-calculation anti-windup, gains files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_crane.errors import UserInputError
from drake_crane.simulation.controller import AxisGains, PIController, PIGains

LOWER = np.array([-8.0, -5.0, -7.5])
UPPER = np.array([8.0, 5.0, -2.0])


def run_pi(gains: PIGains, reference, feedforward, measured, t_end: float):
    """The PI block alone with fixed inputs; returns the integrator states I at 0.5 s intervals."""
    pi = PIController(gains, LOWER, UPPER)
    ctx = pi.CreateDefaultContext()
    state = np.zeros(10)
    state[[0, 2, 4]] = measured
    pi.GetInputPort("reference").FixValue(ctx, np.asarray(reference, float))
    pi.GetInputPort("feedforward").FixValue(ctx, np.asarray(feedforward, float))
    pi.GetInputPort("state").FixValue(ctx, state)
    sim = Simulator(pi, ctx)
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.Initialize()
    out = []
    for t in np.arange(0.5, t_end + 1e-9, 0.5):
        sim.AdvanceTo(t)
        out.append(pi.GetOutputPort("integral").Eval(ctx).copy())
    return pi, ctx, np.array(out)


def test_unsaturated_pi_is_a_plain_pi():
    gains = PIGains(AxisGains(100, 50), AxisGains(80, 40), AxisGains(60, 30))
    e = np.array([0.001, -0.002, 0.003])
    pi, ctx, states = run_pi(gains, [0.2 + e[0], 0.3 + e[1], 0.5 + e[2]], [0.0, 0.0, -4.9],
                             [0.2, 0.3, 0.5], 2.0)
    ki = np.array([50, 40, 30])
    np.testing.assert_allclose(states[-1, :3], ki * e * 2.0, rtol=1e-9)  # I = ki e t
    np.testing.assert_allclose(pi.GetOutputPort("error").Eval(ctx), e, rtol=1e-9)
    command = pi.GetOutputPort("command").Eval(ctx)
    np.testing.assert_allclose(command, [0, 0, -4.9] + np.array([100, 80, 60]) * e + states[-1, :3])
    np.testing.assert_allclose(pi.GetOutputPort("feedback").Eval(ctx), command - [0, 0, -4.9])


def test_integrator_stops_growing_while_saturated():
    """A large constant error saturates every axis: with back-calculation the integrator
    settles where ki e = kb (u - u_sat); without it (kb = 0) it grows like ki e t."""
    e = np.array([0.05, -0.05, 0.05])  # kp e alone exceeds every limit
    args = ([0.25 + e[0], 0.3 + e[1], 0.5 + e[2]], [0.0, 0.0, -4.9], [0.25, 0.3, 0.5], 10.0)
    gains = PIGains(AxisGains(200, 200), AxisGains(100, 100), AxisGains(100, 100))
    pi, ctx, states = run_pi(gains, *args)
    integral = states[:, :3]
    growth_late = np.abs(integral[-1] - integral[-3])  # over the last second
    assert np.all(growth_late < 1e-6)
    command = pi.GetOutputPort("command").Eval(ctx)
    saturated = np.clip(command, LOWER, UPPER)
    kb = np.array([a.tracking_gain for a in gains.axes])
    ki = np.array([a.ki for a in gains.axes])
    np.testing.assert_allclose(kb * (command - saturated), ki * e, rtol=1e-6)
    assert np.all(command != saturated)  # still saturated: the error is real
    windup = PIGains(*(AxisGains(a.kp, a.ki, kb=0.0) for a in gains.axes))
    _, _, free = run_pi(windup, *args)
    np.testing.assert_allclose(free[-1, :3], ki * e * 10.0, rtol=1e-9)  # winds up linearly
    assert np.all(np.abs(free[-1, :3]) > 10 * np.abs(integral[-1]))


def test_gains_from_dict_and_file(tmp_path):
    g = PIGains.from_dict({"x": {"kp": 150, "ki": 75}, "hoist": {"kp": 50, "ki": 10, "kb": 3}})
    assert g.x == AxisGains(150.0, 75.0) and g.x.tracking_gain == pytest.approx(1.0)
    assert g.y == PIGains().y
    assert g.hoist.tracking_gain == 3.0
    path = tmp_path / "gains.json"
    path.write_text(json.dumps(g.to_dict()))
    assert PIGains.load(path).to_dict() == g.to_dict()


@pytest.mark.parametrize("data, where", [
    ({"z": {"kp": 1, "ki": 1}}, "unknown axes"),
    ({"x": {"kp": -1, "ki": 1}}, "x.kp"),
    ({"x": {"kp": "a", "ki": 1}}, "x.kp"),
    ({"x": {"kd": 1}}, "unknown keys"),
    ({"x": [1, 2]}, "field 'x'"),
    ([1, 2], "JSON object"),
])
def test_bad_gains_name_the_problem(data, where):
    with pytest.raises(UserInputError, match=where.replace(".", r"\.")):
        PIGains.from_dict(data)


def test_gains_file_errors(tmp_path):
    with pytest.raises(UserInputError, match="no such gains file"):
        PIGains.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(UserInputError, match="not a readable JSON"):
        PIGains.load(bad)
