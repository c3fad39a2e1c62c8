"""Pushes on the payload (``simulate --push T:VX:VY[:VZ]``): the payload's velocity right
after a push differs from right before by the requested vector, the trolley does not jump,
the run before the push is untouched, a push along the rope moves the hoist, bad input
exits 2 naming ``--push``."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.files import load_simulation, save_plan
from drake_crane.flatness import state_to_flat
from drake_crane.scenario import load_scenario
from drake_crane.simulation import PIGains, simulate_plan
from drake_crane.simulation.disturbances import Push, merged_pushes, parse_push, pushed_state
from drake_crane.errors import UserInputError
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")


def payload_velocity(state) -> np.ndarray:
    """The payload's velocity [m/s] from a 10-state (the foundation's reverse flat map)."""
    return state_to_flat(np.asarray(state, float))[..., :, 1]


@pytest.fixture(scope="module")
def plan():
    return make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3)


@pytest.fixture(scope="module")
def plain(plan):
    return simulate_plan(SCENARIO, plan)


def test_pushed_state_changes_the_payload_velocity_by_the_vector_only():
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.normal(size=10)
        x[4] = rng.uniform(0.2, 0.8)  # L
        x[6] = np.pi / 2 + rng.uniform(-0.6, 0.6)  # alpha
        x[8] = rng.uniform(-0.6, 0.6)  # beta
        dv = rng.normal(scale=0.2, size=3)
        y = pushed_state(x, dv)
        np.testing.assert_allclose(payload_velocity(y) - payload_velocity(x), dv, atol=1e-12)
        np.testing.assert_array_equal(y[[0, 1, 2, 3, 4, 6, 8]], x[[0, 1, 2, 3, 4, 6, 8]])
        # Only the part along the rope changes L' (the rope direction from the state).
        sa, ca, sb, cb = np.sin(x[6]), np.cos(x[6]), np.sin(x[8]), np.cos(x[8])
        assert y[5] - x[5] == pytest.approx(np.dot([sa * sb, ca, -sa * cb], dv), abs=1e-14)


def test_parse_push_and_merging():
    assert parse_push("1.5:0.1:-0.2") == Push(1.5, (0.1, -0.2, 0.0))
    assert parse_push("0:0:0:0.3") == Push(0.0, (0.0, 0.0, 0.3))
    for bad in ("1.5:0.1", "1:2:3:4:5", "a:0:0", "-1:0:0", "1:nan:0", "inf:0:0"):
        with pytest.raises(UserInputError, match="--push"):
            parse_push(bad)
    merged = merged_pushes([Push(2.0, (1.0, 0.0, 0.0)), Push(1.0, (0.0, 1.0, 0.0)), Push(2.0, (0.5, 0.0, 1.0))])
    assert [t for t, _ in merged] == [1.0, 2.0]
    np.testing.assert_array_equal(merged[1][1], [1.5, 0.0, 1.0])


def test_push_changes_the_payload_velocity_by_the_requested_vector(plan, plain):
    T = float(plan.t[60])  # mid-move, a knot: a stop of both runs
    dv = (0.1, -0.05, 0.02)
    pushed = simulate_plan(SCENARIO, plan, pushes=[Push(T, dv)])
    i = int(np.flatnonzero(plain.t == T)[0])
    j = int(np.flatnonzero(pushed.t == T)[0])
    assert i == j
    # Up to the push the runs are the same arrays (the event does not touch them before).
    np.testing.assert_array_equal(pushed.t[:j], plain.t[:i])
    np.testing.assert_array_equal(pushed.states[:j], plain.states[:i])
    # The sample at T holds the values just after the push; the plain run's, those before.
    before, after = plain.states[i], pushed.states[j]
    np.testing.assert_allclose(payload_velocity(after) - payload_velocity(before), dv, atol=1e-9)
    np.testing.assert_array_equal(after[[0, 1, 2, 3, 4, 6, 8]], before[[0, 1, 2, 3, 4, 6, 8]])
    np.testing.assert_array_equal(pushed.extras["pushes"], [[T, *dv]])
    assert "pushes" not in plain.extras
    # It does move the payload afterwards, and continuously (no jump of the position).
    assert np.abs(pushed.payload[j + 1:] - plain.payload[i + 1:]).max() > 1e-3
    np.testing.assert_allclose(pushed.payload[j + 1], pushed.payload[j], atol=0.02 * 0.3)


def test_push_along_the_rope_at_rest_moves_the_hoist_which_sticks_again(plan):
    # The fixed PIGains() leave every axis stuck at the goal (tests/test_simulation_closed_loop.py).
    T = plan.duration + 1.0  # the trolley and the hoist at rest, the payload still swinging a little
    plain = simulate_plan(SCENARIO, plan, PIGains())
    assert np.all(plain.extras["modes"][plain.t >= T - 0.3] == 0)
    pushed = simulate_plan(SCENARIO, plan, PIGains(), pushes=[Push(T, (0.0, 0.0, 0.05))])
    j = int(np.flatnonzero(pushed.t == T)[0])
    i = int(np.flatnonzero(plain.t == T)[0])
    # Up along a nearly vertical rope: the rope speed takes the part along the rope.
    x = plain.states[i]
    up = np.array([np.sin(x[6]) * np.sin(x[8]), np.cos(x[6]), -np.sin(x[6]) * np.cos(x[8])]) @ [0.0, 0.0, 0.05]
    assert up < -0.049 and plain.states[i, 5] == 0.0
    assert pushed.states[j, 5] == pytest.approx(up, abs=1e-12)
    np.testing.assert_allclose(payload_velocity(pushed.states[j]) - payload_velocity(x), [0, 0, 0.05], atol=1e-9)
    assert pushed.extras["modes"][j, 2] == -1  # the hoist slips (reeling in)
    events = pushed.extras["switch_events"]
    assert np.any((events[:, 0] == T) & (events[:, 3] == 0) & (events[:, 6] == -1))
    assert pushed.extras["modes"][-1, 2] == 0  # its friction brings it to rest again


@pytest.mark.parametrize("push, message", [
    ("1:0.1", "T:VX:VY"),
    ("x:0.1:0", "numbers"),
    ("-0.5:0.1:0", ">= 0 s"),
    ("100:0.1:0", "after the end of the run"),
])
def test_bad_push_exits_2_naming_it(plan, tmp_path, capsys, push, message):
    path = tmp_path / "plan.npz"
    save_plan(path, plan)
    out = tmp_path / "s.npz"
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), f"--push={push}"]) == 2
    err = capsys.readouterr().err
    assert "--push" in err and message in err
    assert not out.exists()


def test_simulate_command_pushes(plan, tmp_path, capsys):
    path = tmp_path / "plan.npz"
    save_plan(path, plan)
    out = tmp_path / "s.npz"
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--push", "1.2:0.05:0",
                 "--push", "1.6:0:-0.05:0.01"]) == 0
    assert "pushes          at 1.2 s by (0.05, 0, 0) m/s" in capsys.readouterr().out
    np.testing.assert_array_equal(load_simulation(out).extras["pushes"],
                                  [[1.2, 0.05, 0.0, 0.0], [1.6, 0.0, -0.05, 0.01]])
