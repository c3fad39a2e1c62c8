"""Metric definitions on synthetic runs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation.metrics import RunSignals, collisions, compute_metrics, stop_times

SCENARIO = load_scenario("hoist_over")  # one wall: x [0.20, 0.28], y [0, 0.6], z [-0.75, -0.36]


def straight_run(z_payload: float, n: int = 101):
    """Trolley at x = 0.05 .. 0.45, y = 0.3; payload hanging straight below at z_payload."""
    t = np.linspace(0.0, 1.0, n)
    states = np.zeros((n, 10))
    states[:, 0] = np.linspace(0.05, 0.45, n)
    states[:, 1] = 0.4  # x_t' [m/s]: consistent with the positions (the dense check uses it)
    states[:, 2] = 0.3
    states[:, 4] = -z_payload
    states[:, 6] = np.pi / 2
    payload = np.stack([states[:, 0], states[:, 2], np.full(n, z_payload)], axis=1)
    return t, states, payload


def test_payload_through_the_wall_is_counted():
    t, states, payload = straight_run(-0.5)
    c = collisions(SCENARIO, t, states, payload)
    inside = (payload[:, 0] > 0.20) & (payload[:, 0] < 0.28)
    assert c["payload"]["samples"] == int(inside.sum())
    # between the samples: the payload (x = 0.05 + 0.4 t) enters the wall's face x = 0.20 at
    # t = 0.375 s exactly, the first sample inside is at 0.38 s
    assert t[np.argmax(inside)] == pytest.approx(0.38)
    assert c["payload"]["first_time"] == pytest.approx(0.375, abs=1e-9)
    # deepest point: centre of the wall in x (0.04 from both faces), z -0.5 is 0.14 deep
    assert c["payload"]["max_depth"] == pytest.approx(0.04, abs=2e-3)
    assert c["rope"]["samples"] == int(inside.sum())  # the rope end is the payload
    assert c["any"] and c["boxes"]["wall"]["payload"]["samples"] == c["payload"]["samples"]


def test_rope_only_collision():
    """Payload well below the wall bottom? No: payload below z = -0.75 is impossible here,
    so hang the payload above the wall top: no collision at all; then a long rope whose
    middle crosses the wall while the payload is below it."""
    t, states, payload = straight_run(-0.30)
    c = collisions(SCENARIO, t, states, payload)
    assert not c["any"] and c["payload"]["min_clearance"] == pytest.approx(0.06, abs=1e-9)
    t, states, payload = straight_run(-0.80)  # payload under the wall's bottom face
    c = collisions(SCENARIO, t, states, payload)
    assert c["payload"]["samples"] == 0 and c["rope"]["samples"] > 0


def test_stop_times_from_switch_events():
    events = [(0.1, (0, 0, 0), (1, 0, 0)), (0.2, (1, 0, 0), (1, 0, -1)), (1.5, (1, 0, -1), (0, 0, -1)),
              (1.7, (0, 0, -1), (0, 0, 0)), (2.0, (0, 0, 0), (1, 0, 0)), (2.1, (1, 0, 0), (0, 0, 0))]
    s = stop_times(events, 3.0, (0, 0, 0))
    assert s == {"x": 2.1, "y": 0.0, "hoist": 1.7, "trolley": 2.1, "rope": 1.7, "crane": 2.1}
    s = stop_times(events[:5], 3.0, (1, 0, 0))
    assert s["x"] is None and s["trolley"] is None and s["crane"] is None and s["rope"] == 1.7


def test_residual_oscillation_tracking_and_saturation():
    n = 301
    t = np.linspace(0.0, 3.0, n)
    states = np.zeros((n, 10))
    states[:, 0], states[:, 2], states[:, 4], states[:, 6] = 0.45, 0.3, 0.6, np.pi / 2
    goal = np.array(SCENARIO.goal)
    swing = 0.004 * np.sin(2 * np.pi * t / 1.5)
    payload = np.tile([0.45, 0.3, -0.6], (n, 1))
    payload[:, 0] += np.where(t >= 1.0, swing, 0.02)  # 2 cm off before the stop at t = 1
    planned = np.tile(goal, (n, 1))
    command = np.tile([0.0, 0.0, -4.9], (n, 1))
    command[:50, 0] = 9.0  # beyond the 8 N limit for 50 samples
    applied = np.clip(command, *SCENARIO.limits.force_bounds())
    events = [(0.0, (0, 0, 0), (1, 0, 0)), (1.0, (1, 0, 0), (0, 0, 0))]
    error = np.tile([0.1, -0.2, 0.3], (n, 1)) / 3.0  # constant |e| over 3 s
    run = RunSignals(t, states, payload, planned, applied, command, error, events, final_modes=(0, 0, 0))
    m = compute_metrics(SCENARIO, run, 0.8)
    assert m["stop_time"]["crane"] == 1.0
    assert m["residual_oscillation"] == pytest.approx(0.004, rel=1e-3)  # after the stop only
    assert m["tracking"]["max"] == pytest.approx(0.02 + np.linalg.norm([0.45, 0.3, -0.6] - goal), abs=1e-9)
    assert m["saturation_time"] == {"x": 0.5, "y": 0.0, "hoist": 0.0}
    assert m["iae"] == pytest.approx({"x_t": 0.1, "y_t": 0.2, "L": 0.3})


def test_signed_distance_is_clip_distance_and_depth():
    """The box's signed distance: the distance to the clipped point outside, minus the depth to
    the nearest face inside (an independent formula)."""
    from drake_crane.shapes import box
    points = np.random.default_rng(2).uniform(-0.2, 1.0, (2000, 3))
    lo, hi = np.array([0.1, 0.2, 0.3]), np.array([0.5, 0.6, 0.9])
    outside = np.linalg.norm(points - np.clip(points, lo, hi), axis=-1)
    depth = np.min(np.concatenate([points - lo, hi - points], axis=-1), axis=-1)
    expected = np.where(outside > 0, outside, -depth)
    np.testing.assert_allclose(box.signed_distance(points, np.concatenate([lo, hi])), expected, atol=1e-15)


def test_travel_excess_flags_leaving_the_rails():
    from drake_crane.simulation.metrics import travel_excess

    t, states, payload = straight_run(-0.5)
    assert travel_excess(SCENARIO, states) == {"x_t": 0.0, "y_t": 0.0, "L": 0.0}
    states[40, 0] = 0.5 + 0.15  # trolley 15 cm past the end of its 0.5 m travel
    states[60, 4] = 0.1  # rope 5 cm shorter than its 0.15 m minimum
    excess = travel_excess(SCENARIO, states)
    assert excess["x_t"] == pytest.approx(0.15) and excess["L"] == pytest.approx(0.05)
    assert excess["y_t"] == 0.0


def test_compiled_rope_clearance_is_the_sampled_rope():
    """``box_clearances``' rope distance (compiled) equals the minimum of ``signed_distance``
    over ``geometry.rope_points`` (the numpy definition) exactly, NaN samples included."""
    from drake_crane.geometry import rope_points
    from drake_crane.shapes import signed_distance
    from drake_crane.simulation.metrics import ROPE_SAMPLES, box_clearances

    scenario = load_scenario("three_obstacles")
    rng = np.random.default_rng(11)
    m = 400
    states = np.zeros((m, 10))
    states[:, [0, 2]] = rng.uniform([-0.1, -0.1], [0.7, 0.8], (m, 2))  # trolley, also off the rails
    payload = np.column_stack([states[:, 0] + rng.normal(0, 0.05, m), states[:, 2] + rng.normal(0, 0.05, m),
                               rng.uniform(-0.8, -0.1, m)])
    states[7, 0] = np.nan
    payload[9, 2] = np.nan
    trolley = np.stack([states[:, 0], states[:, 2], np.zeros(m)], axis=-1)
    rope = rope_points(trolley, payload, ROPE_SAMPLES)
    inside = 0
    for box, (name, _, rope_distance) in zip(scenario.obstacles, box_clearances(scenario, states, payload)):
        expected = signed_distance(box, rope).min(axis=1)
        np.testing.assert_array_equal(rope_distance, expected)
        inside += int(np.sum(expected < 0))
    assert np.isnan(expected[7]) and np.isnan(expected[9])
    assert inside > 10  # the random ropes do cross the boxes


def test_a_contact_between_two_logged_samples_counts():
    """The rope paid out and taken in again within one 10 ms sample interval, L(t) = c + v t
    (1 - t / h) (a quadratic: the cubic Hermite of the samples' L and L' reproduces it): the
    payload over the wall dips 0.5 mm into it between two samples that are both clear."""
    h, v, c = 0.01, 0.4, 0.3595  # L peaks at c + v h / 4 = 0.3605 m; the wall's top is z = -0.36
    t = np.array([0.0, h, 2 * h])
    states = np.zeros((3, 10))
    states[:, 0], states[:, 2], states[:, 6] = 0.24, 0.3, np.pi / 2
    states[:, 4] = c
    states[:, 5] = [v, -v, 0.0]
    payload = np.stack([states[:, 0], states[:, 2], -states[:, 4]], axis=1)
    col = collisions(SCENARIO, t, states, payload)
    assert col["payload"]["samples"] == 0 and col["any"]
    assert col["payload"]["max_depth"] == pytest.approx(0.0005, abs=1e-12)
    # entry where c + v t (1 - t / h) = 0.36: t = h (1 - sqrt(1 - 4 (0.36 - c) / (v h))) / 2
    entry = h * (1 - np.sqrt(1 - 4 * (0.36 - c) / (v * h))) / 2
    assert col["payload"]["first_time"] == pytest.approx(entry, abs=2e-5)
