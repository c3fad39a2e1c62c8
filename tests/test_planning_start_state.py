"""The start rows of a plan from a crane state (drake_crane/planning/start_state.py): the flat
map of any start that meets them gives back the state, and their derivatives are exact."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.errors import UserInputError
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning.start_state import N_START_ROWS, STATE_FIELDS, StartRows, StartState, parse_state
from drake_crane.scenario import load_scenario

SCALES = np.array([0.3, 0.3, 1.0, 2.0, 30.0])
COL_SCALE = np.concatenate([np.tile(SCALES[:4], 3), np.full(3, SCALES[4]), [1.0]])


def swinging_state(rng: np.random.Generator) -> np.ndarray:
    """A moving, swinging crane state (10,) with the payload below the trolley."""
    return np.array([rng.uniform(0.05, 0.45), rng.normal(0, 0.3), rng.uniform(0.05, 0.55), rng.normal(0, 0.3),
                     rng.uniform(0.2, 0.6), rng.normal(0, 0.2), 0.5 * np.pi + rng.normal(0, 0.15),
                     rng.normal(0, 0.8), rng.normal(0, 0.15), rng.normal(0, 0.8)])


def locals_meeting(start: StartState, c: float, s: float, s_dot: float, snap: np.ndarray) -> np.ndarray:
    """Interval 0's scaled locals for a start with tension s, its rate s_dot, time scale c."""
    g_vec = np.array([0.0, 0.0, -start.gravity])
    flat = np.stack([start.position, start.velocity, g_vec + s * start.n, s_dot * start.n + s * start.n_dot], 1)
    Y = flat * c ** np.arange(4.0)
    u = np.concatenate([Y.ravel(), snap * c ** 4, [c]])
    return u / COL_SCALE


@pytest.mark.parametrize("seed", range(4))
def test_a_start_that_meets_the_rows_gives_back_the_state(seed):
    """Rows zero for any tension, rate and c; the flat map of that start is the state (1e-9)."""
    rng = np.random.default_rng(seed)
    scenario = load_scenario("three_obstacles")
    laws = friction_laws(scenario, "CM")
    state = swinging_state(rng)
    start = StartState.from_state(state, scenario.crane.gravity)
    rows = StartRows(start, COL_SCALE)
    for s, s_dot, c in ((9.0, 0.0, 1.0), (12.0, -3.0, 0.7), (7.5, 5.0, 1.6)):
        V = locals_meeting(start, c, s, s_dot, rng.normal(0, 10, 3))
        assert np.max(np.abs(rows.values(V))) < 1e-12
        u = V * COL_SCALE
        d = np.concatenate([(u[:12].reshape(3, 4) / c ** np.arange(4.0)), u[12:15, None] / c ** 4], axis=1)
        fm = flat_map(scenario.crane, laws, d)
        np.testing.assert_allclose(fm.state, state, atol=1e-9)
        assert fm.tension > 0
    # A start off the rope direction (acceleration or jerk across the rope) is not zero.
    V = locals_meeting(start, 1.0, 9.0, 0.0, np.zeros(3))
    V[2] += 0.1
    V[3] += 0.1
    assert np.max(np.abs(rows.values(V))) > 1e-3


def test_the_rest_state_fixes_the_horizontal_start():
    """At rest the rows ask for zero velocity and zero horizontal acceleration and jerk."""
    scenario = load_scenario("hoist_over")
    from drake_crane.dynamics import rest_state
    start = StartState.from_state(rest_state(np.asarray(scenario.start)), scenario.crane.gravity)
    assert start.at_rest
    np.testing.assert_allclose(start.position, scenario.start, atol=1e-12)
    np.testing.assert_allclose(start.n, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.abs(start.e), [[1, 0, 0], [0, 1, 0]], atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_jacobian_and_hessian_match_finite_differences(seed):
    rng = np.random.default_rng(10 + seed)
    start = StartState.from_state(swinging_state(rng), 9.81)
    rows = StartRows(start, COL_SCALE)
    V = rng.normal(0, 1, 16)
    V[15] = rng.uniform(0.5, 2.0)
    step = 1e-6
    J = rows.jacobian(V)
    J_fd = np.stack([(rows.values(V + step * e) - rows.values(V - step * e)) / (2 * step) for e in np.eye(16)], 1)
    np.testing.assert_allclose(J, J_fd, atol=1e-7 * max(1.0, np.abs(J).max()))
    mult = rng.normal(0, 1, N_START_ROWS)
    H = rows.hessian(V, mult)
    H_fd = np.stack([(mult @ rows.jacobian(V + step * e) - mult @ rows.jacobian(V - step * e)) / (2 * step)
                     for e in np.eye(16)], 1)
    np.testing.assert_allclose(H, H_fd, atol=1e-6 * max(1.0, np.abs(H).max()))
    np.testing.assert_allclose(H, H.T)


def test_a_rope_that_does_not_hang_is_refused():
    state = np.array([0.2, 0, 0.3, 0, 0.4, 0, 0.5 * np.pi, 0, 1.6, 0])  # beta past 90 deg
    with pytest.raises(ValueError, match="does not hang below the trolley"):
        StartState.from_state(state, 9.81)


def test_parse_state_names_the_field():
    good = dict(zip(STATE_FIELDS, [0.1, 0, 0.2, 0, 0.4, 0, np.pi / 2, 0, 0, 0]))
    np.testing.assert_array_equal(parse_state(good, "s.json"), list(good.values()))
    for bad, field in (({k: v for k, v in good.items() if k != "L_dot"}, "L_dot"),
                       ({**good, "gamma": 1.0}, "gamma"),
                       ({**good, "beta": float("nan")}, "beta"),
                       ({**good, "x_t": "0.1"}, "x_t")):
        with pytest.raises(UserInputError, match=f"s.json: field '{field}'"):
            parse_state(bad, "s.json")


def pinned_start(rng: np.random.Generator, snap: bool) -> StartState:
    """A swinging start whose tension, rate (and snap) are pinned to a random payload motion."""
    d = rng.normal(0, 1, (3, 5))
    d[2, 2] += 1.0
    return StartState.from_state(swinging_state(rng), 9.81).pinned(d, snap=snap)


@pytest.mark.parametrize("snap", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_pinned_rows_jacobian_and_hessian_match_finite_differences(seed, snap):
    """The pinned tension's 2 rows (and the snap's 3) after the state's 7: exact derivatives."""
    rng = np.random.default_rng(20 + seed)
    rows = StartRows(pinned_start(rng, snap), COL_SCALE)
    assert rows.count == N_START_ROWS + 2 + 3 * snap
    V = rng.normal(0, 1, 16)
    V[15] = rng.uniform(0.5, 2.0)
    step = 1e-6
    J = rows.jacobian(V)
    assert J.shape == (rows.count, 16)
    J_fd = np.stack([(rows.values(V + step * e) - rows.values(V - step * e)) / (2 * step) for e in np.eye(16)], 1)
    np.testing.assert_allclose(J, J_fd, atol=1e-7 * max(1.0, np.abs(J).max()))
    mult = rng.normal(0, 1, rows.count)
    H = rows.hessian(V, mult)
    H_fd = np.stack([(mult @ rows.jacobian(V + step * e) - mult @ rows.jacobian(V - step * e)) / (2 * step)
                     for e in np.eye(16)], 1)
    np.testing.assert_allclose(H, H_fd, atol=1e-6 * max(1.0, np.abs(H).max()))
    np.testing.assert_allclose(H, H.T)


@pytest.mark.parametrize("seed", range(3))
def test_a_start_that_meets_the_pins_has_their_tension_rate_and_snap(seed):
    """Rows zero exactly for the pinned tension, rate and snap (any c), and the flat map of that
    start is the state with the pinned tension m_p s0; another tension, rate or snap is not."""
    rng = np.random.default_rng(30 + seed)
    scenario = load_scenario("three_obstacles")
    laws = friction_laws(scenario, "CM")
    d = rng.normal(0, 1, (3, 5))
    d[2, 2] += 1.0
    start = StartState.from_state(swinging_state(rng), scenario.crane.gravity).pinned(d, snap=True)
    s0, s1 = start.tension
    pull = d[:, 2] + [0.0, 0.0, scenario.crane.gravity]
    assert s0 == pytest.approx(np.linalg.norm(pull)) and s1 == pytest.approx(pull @ d[:, 3] / np.linalg.norm(pull))
    rows = StartRows(start, COL_SCALE)
    for c in (0.7, 1.0, 1.6):
        V = locals_meeting(start, c, s0, s1, start.snap)
        assert np.max(np.abs(rows.values(V))) < 1e-12
        u = V * COL_SCALE
        derivatives = np.concatenate([(u[:12].reshape(3, 4) / c ** np.arange(4.0)), u[12:15, None] / c ** 4], 1)
        fm = flat_map(scenario.crane, laws, derivatives)
        np.testing.assert_allclose(fm.state, start.state, atol=1e-9)
        assert fm.tension == pytest.approx(scenario.crane.mass_payload * s0, rel=1e-9)
    for other in ((s0 + 0.1, s1, start.snap), (s0, s1 + 0.1, start.snap), (s0, s1, start.snap + 0.1)):
        assert np.max(np.abs(rows.values(locals_meeting(start, 1.0, *other)))) > 1e-4
