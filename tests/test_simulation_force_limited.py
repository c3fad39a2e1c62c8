"""Axes held by dry friction at their force limit (``metrics["force_limited"]``): the pure
function on small synthetic signals, and real runs of the shared hoist_over CM plan on the
study's friction sweep, checked against the raw logged forces, modes and the simulator's
own friction law."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drake_crane.simulation.force_limited import force_limited
from drake_crane.study.tasks import record
from drake_crane.simulation.verdict import force_limited_text, verdict_line

LOWER, UPPER = np.array([-8.0, -5.0, -7.5]), np.array([8.0, 5.0, -2.0])  # the shared scenarios' limits [N]
DT = 0.01


def signals(seconds: float = 3.0):
    """t [s], zero plant states (M, 10), forces, errors, all axes stuck, for ``seconds`` at 100 Hz."""
    t = np.arange(round(seconds / DT) + 1) * DT
    m = len(t)
    return t, np.zeros((m, 10)), np.zeros((m, 3)), np.zeros((m, 3)), np.ones((m, 3), bool)


def held_x(t, states, applied, error, stuck, since: float, e: float = 0.024):
    """Before ``since`` the x axis slips toward its reference at 0.1 m/s below its limit; from
    then on it is stuck ``e`` short at the upper limit."""
    before = t < since - 1e-9
    states[:, 0] = np.minimum(t, since) * 0.1
    states[before, 1] = 0.1
    applied[:, 0] = np.where(before, 6.0, UPPER[0])
    error[:, 0] = np.where(before, 0.05, e)
    stuck[before, 0] = False


def test_an_axis_stuck_at_its_limit_short_of_its_reference_is_held():
    t, states, applied, error, stuck = signals()
    held_x(t, states, applied, error, stuck, since=1.0)
    friction = np.zeros((len(t), 3))
    friction[:, 0] = 8.0
    block = force_limited(t, states, applied, error, stuck, LOWER, UPPER, friction)
    x = block["axes"]["x"]
    assert block["any"] and x["held_at_end"]
    assert x["since"] == pytest.approx(1.0)
    assert x["longest_stall"] == pytest.approx({"start": 1.0, "duration": 2.0, "error": 0.024})
    assert (x["error"], x["applied"], x["limit"], x["friction"]) == (0.024, 8.0, 8.0, 8.0)
    for name in ("y", "hoist"):  # at rest on their references: nothing to say
        assert not block["axes"][name]["held_at_end"] and block["axes"][name]["longest_stall"] is None
    assert force_limited_text({"force_limited": block}) == (
        "x held by dry friction at its 8 N limit, 24.0 mm short of its reference")


def test_the_limit_is_the_one_toward_the_reference_also_for_the_hoist():
    """The hoist's limits are both pulls: the weaker one (-2 N) lets the rope out (e > 0), the
    stronger one (-7.5 N) hauls it in (e < 0); at the other limit it pushes away."""
    for e, force, held in ((0.01, -2.0, True), (0.01, -7.5, False), (-0.01, -7.5, True), (-0.01, -2.0, False)):
        t, states, applied, error, stuck = signals()
        applied[:, 2], error[:, 2] = force, e
        hoist = force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["hoist"]
        assert hoist["held_at_end"] is held, (e, force)
        assert hoist["limit"] == (-2.0 if e > 0 else -7.5)
    t, states, applied, error, stuck = signals()
    applied[:, 1], error[:, 1] = LOWER[1], -0.01  # y pushed to its lower limit, short on the - side
    assert force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["y"]["held_at_end"]


def test_below_the_limit_or_within_the_error_tolerance_is_not_held():
    for force, e in ((7.9, 0.024), (8.0, 0.0009), (8.0, -0.024)):
        t, states, applied, error, stuck = signals()
        applied[:, 0], error[:, 0] = force, e
        block = force_limited(t, states, applied, error, stuck, LOWER, UPPER)
        assert not block["any"] and block["axes"]["x"]["longest_stall"] is None, (force, e)
        assert block["axes"]["x"]["friction"] is None and block["axes"]["x"]["since"] is None


def test_micro_slips_of_micrometres_stay_held_a_millimetre_is_not():
    for travel, held in ((5e-6, True), (1e-3, False)):
        t, states, applied, error, stuck = signals()
        held_x(t, states, applied, error, stuck, since=1.0)
        slip = (t > 2.4) & (t < 2.6)
        stuck[slip, 0], states[slip, 1] = False, travel / 0.2
        states[t >= 2.5, 0] += travel
        x = force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["x"]
        assert x["held_at_end"] is held
        if held:
            assert x["since"] == pytest.approx(1.0) and x["longest_stall"]["duration"] == pytest.approx(2.0)
        else:  # the stall ends where the slip begins, a new one starts after it
            assert x["longest_stall"] == pytest.approx({"start": 1.0, "duration": 1.41, "error": 0.024})


def test_slipping_on_at_a_standstill_speed_is_held_creeping_at_the_limit_is_not():
    """Pushed at its limit against a static bound a hair below it, an axis slips on at
    nanometres per second: held. Slipping at 0.1 mm/s it still gets somewhere: not held."""
    for speed, held in ((1e-9, True), (1e-4, False)):
        t, states, applied, error, stuck = signals()
        applied[:, 0], error[:, 0], stuck[:, 0] = 8.0, 0.03, False
        states[:, 1], states[:, 0] = speed, speed * t
        assert force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["x"]["held_at_end"] is held


def test_a_stall_during_the_move_is_recorded_and_a_short_one_at_the_end_is_not_held():
    t, states, applied, error, stuck = signals()
    stall = (t >= 0.5 - 1e-9) & (t < 1.5 - 1e-9)
    moving = (t >= 1.5 - 1e-9) & (t < 2.0 - 1e-9)
    applied[:, 0] = np.where(stall, 8.0, 3.0)
    error[:, 0] = np.where(stall, 0.03, 0.0)
    stuck[moving | (t < 0.5 - 1e-9), 0] = False
    states[:, 0] = np.clip(t - 1.5, 0.0, 0.5)
    states[moving | (t < 0.5 - 1e-9), 1] = 1.0
    x = force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["x"]
    assert not x["held_at_end"] and x["since"] is None
    assert x["longest_stall"] == pytest.approx({"start": 0.5, "duration": 1.0, "error": 0.03})

    t, states, applied, error, stuck = signals()
    held_x(t, states, applied, error, stuck, since=2.5)  # 0.5 s at the limit: shorter than the window
    x = force_limited(t, states, applied, error, stuck, LOWER, UPPER)["axes"]["x"]
    assert not x["held_at_end"] and x["longest_stall"]["duration"] == pytest.approx(0.5)


# --- real runs of the shared plan on the study's friction sweep ----------------------------------------

@pytest.fixture(scope="module")
def sweep(planned):
    """``run(i)``: sweep draw i of 75 (its friction variation, seed i) of the hoist_over CM
    plan, and the simulator's friction law of that draw; ``run(None)``: the nominal run."""
    from drake_crane.scenario import load_scenario
    from drake_crane.simulation import simulate_plan
    from drake_crane.simulation.uncertainty import simulator_friction
    from drake_crane.study.runner import variation_levels

    scenario, plan, levels = load_scenario("hoist_over"), planned("hoist_over", "CM"), variation_levels(75)
    done = {}

    def run(i):
        if i not in done:
            variation, seed = (0.0, 0) if i is None else (float(levels[i]), i)
            done[i] = (simulate_plan(scenario, plan, friction_variation=variation, seed=seed),
                       simulator_friction(scenario, variation, seed))
        return done[i]
    return run


def raw_last_second(sim, k: int):
    """The logged applied force, mode, error q_ref - q and position of axis k over the last second."""
    last = sim.t >= sim.t[-1] - 1.0
    q = sim.states[:, 2 * k]
    return (sim.forces[last, k], sim.extras["modes"][last, k], sim.extras["reference"][last, k] - q[last], q[last])


def test_nominal_run_flags_nothing(sweep):
    sim, _ = sweep(None)
    block = sim.metrics["force_limited"]
    assert not block["any"] and not any(a["held_at_end"] for a in block["axes"].values())
    assert "held by dry friction" not in verdict_line(sim.metrics)
    assert sim.metrics["settling"]["settled"]
    assert record({}, "CM", 0, 0.0, 0, sim)["force_limited"] == ""


@pytest.mark.parametrize("i", [74, 50])
def test_a_trolley_the_friction_holds_at_8_n_is_named(sweep, i):
    """Sweep draw 74 of 75 (150 %, seed 74): the trolley never leaves the start; draw 50
    (102 %): it sticks 24 mm short after its move. The logged signals and the simulator's
    friction law agree: stuck, at exactly the 8 N limit toward the goal, and a static bound at
    that spot beyond 8 N."""
    sim, law = sweep(i)
    x = sim.metrics["force_limited"]["axes"]["x"]
    force, mode, error, q = raw_last_second(sim, 0)
    assert np.all(force == 8.0) and np.all(mode == 0) and np.all(error > 0.02) and np.ptp(q) == 0.0
    assert x["held_at_end"] and x["limit"] == 8.0 and x["error"] == pytest.approx(error[-1], abs=1e-12)
    assert law.x.dry_pos(q[-1]) > 8.0  # the actuator's limit cannot break the axis away
    slipped = np.flatnonzero(sim.extras["modes"][:, 0] != 0)
    stuck_since = sim.t[slipped[-1] + 1] if slipped.size else sim.t[0]  # x stuck for good from here
    assert x["since"] >= stuck_since - 1e-12 and x["longest_stall"]["start"] == x["since"]
    if i == 50:
        assert sim.metrics["rest"]["state"] == "at rest" and q[-1] - sim.states[0, 0] > 0.3  # it moved first
    assert f"x held by dry friction at its 8 N limit, {error[-1] * 1000:.1f} mm short" in verdict_line(sim.metrics)
    old = {k: v for k, v in sim.metrics.items() if k != "force_limited"}  # a file from before the block
    assert "held by dry friction" not in verdict_line(old)
    assert record({}, "CM", i, 0.0, i, sim)["force_limited"] == "x"  # the study's row
    assert record({}, "CM", i, 0.0, i, dataclasses.replace(sim, metrics=old))["force_limited"] is None


def test_a_trolley_still_moving_at_its_limit_is_not_held(sweep):
    """Sweep draw 43 (88 %): x at 8 N to the end, but slipping toward the goal."""
    sim, _ = sweep(43)
    force, mode, error, q = raw_last_second(sim, 0)
    assert np.all(force == 8.0) and np.all(mode != 0) and np.ptp(q) > 0.01
    assert not sim.metrics["force_limited"]["axes"]["x"]["held_at_end"]
