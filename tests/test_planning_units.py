"""Fast unit tests of the planning building blocks (no NLP solve)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, strategies as st
from layouts import LAYOUTS

from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning.evaluator import PathEvaluator, PathSpec, quartic_weights, sample_derivatives
from drake_crane.planning.guess_path import _clearance_kernel, hanging_clearance, rrt_star_path
from drake_crane.planning.initial_guess import Guess, make_initial_guess
from drake_crane.shapes import box as box_shape
from drake_crane.shapes import obstacle_table, point_distance, segment_distance
from drake_crane.shapes.broad import Grid
from drake_crane.planning.options import StageTuning
from drake_crane.planning.planner import DEFAULT_SCALES, guess_on_mesh, resample
from drake_crane.planning.mesh import Trajectory, screen_rows, start_scales
from drake_crane.planning.problem import Mesh, TrajectoryProblem
from drake_crane.planning.recheck import dense_samples, recheck
from drake_crane.scenario import load_scenario

coord = st.floats(-1.0, 1.0, allow_nan=False)


@given(st.lists(coord, min_size=6, max_size=6))
def test_segment_box_closed_form_matches_golden_section(v):
    a, b = np.array(v[:3]), np.array(v[3:])
    prm = np.array([-0.2, -0.1, -0.3, 0.1, 0.3, 0.05])
    d, s = box_shape.segment_closest(a, b, prm)
    ref, _ = box_shape.segment_distance(a, b, prm)
    assert d == pytest.approx(float(ref), abs=1e-9)
    p = a + s * (b - a)
    assert np.linalg.norm(p - box_shape.closest_point(p, prm)) == pytest.approx(float(d), abs=1e-12)
    assert box_shape.nb_segment(a, b, prm)[0] == pytest.approx(float(d), abs=1e-12)


def test_sample_derivatives_are_the_exact_quartic():
    rng = np.random.default_rng(1)
    Y = rng.standard_normal((4, 3, 4))
    W = rng.standard_normal((4, 3))
    c = np.array([0.8, 1.0, 1.3, 2.0])
    tau = np.array([0.0, 0.004, 0.01])
    D, dD = sample_derivatives(Y, W, c, quartic_weights(tau))
    # Physical time t = c tau; derivatives of y(tau) scaled by 1/c^i.
    for k in range(4):
        for s, ts in enumerate(tau):
            for a in range(3):
                coeffs = list(Y[k, a]) + [W[k, a]]
                poly = np.polynomial.Polynomial([coeffs[j] / np.prod(np.arange(1, j + 1)) for j in range(5)])
                for i in range(5):
                    assert D[k, s, a, i] == pytest.approx(poly.deriv(i)(ts) / c[k] ** i, rel=1e-12, abs=1e-12)
    # Jacobian by finite differences.
    eps = 1e-7
    for j in range(16):
        z = np.concatenate([Y.reshape(4, 12), W, c[:, None]], axis=1)
        zp, zm = z.copy(), z.copy()
        zp[:, j] += eps
        zm[:, j] -= eps
        Dp, _ = sample_derivatives(zp[:, :12].reshape(4, 3, 4), zp[:, 12:15], zp[:, 15], quartic_weights(tau))
        Dm, _ = sample_derivatives(zm[:, :12].reshape(4, 3, 4), zm[:, 12:15], zm[:, 15], quartic_weights(tau))
        fd = ((Dp - Dm) / (2 * eps)).reshape(4, 3, 15)
        assert np.allclose(dD[..., j], fd, atol=1e-5, rtol=1e-6)


@pytest.fixture(scope="module")
def hoist():
    return load_scenario("hoist_over")


@pytest.fixture(scope="module")
def hoist_guess(hoist):
    return make_initial_guess(hoist, friction_laws(hoist, "CM"), seed=0)


def _locals(traj, k):
    return traj.flat[k].reshape(1, 3, 4), traj.snap[k:k + 1], np.ones(1)


@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
def test_path_jacobian_matches_finite_differences(hoist, hoist_guess, model):
    laws = friction_laws(hoist, model)
    ev = PathEvaluator(hoist, laws, 2e-3, PathSpec(obstacle_mode="segment"))
    traj = guess_on_mesh(hoist_guess, 200)
    rng = np.random.default_rng(0)
    for k in (0, 37, 120, 199):
        Y, W, c = _locals(traj, k)
        Y = Y + 1e-3 * rng.standard_normal(Y.shape)
        rows, J = ev.evaluate(Y, W, c, 0.01)
        z = np.concatenate([Y.reshape(12), W[0], c])
        fd = np.zeros_like(J[0])
        for j in range(16):
            e = np.zeros(16)
            e[j] = 1e-6 * max(1.0, abs(z[j]))
            zp, zm = z + e, z - e
            rp, _ = ev.evaluate(zp[:12].reshape(1, 3, 4), zp[None, 12:15], zp[15:], 0.01, jacobian=False)
            rm, _ = ev.evaluate(zm[:12].reshape(1, 3, 4), zm[None, 12:15], zm[15:], 0.01, jacobian=False)
            fd[:, j] = (rp[0] - rm[0]) / (2 * e[j])
        scale = np.maximum(1.0, np.abs(fd).max(axis=1, keepdims=True))
        assert np.max(np.abs(J[0] - fd) / scale) < 1e-4


def test_conservative_force_rows_bound_the_exact_sign(hoist):
    """F_up >= exact force >= F_lo at every velocity, and they agree away from v = 0."""
    laws = friction_laws(hoist, "CM")
    ev = PathEvaluator(hoist, laws, 2e-3, PathSpec(force_backoff=0.0))
    rng = np.random.default_rng(3)
    d = np.zeros((4000, 3, 5))
    d[:, :, 0] = [0.25, 0.3, -0.5]
    d[:, :, 1:] = rng.standard_normal((4000, 3, 4)) * np.array([0.05, 0.5, 3.0, 30.0])
    d[:, :, 1] *= rng.choice([1e-4, 1e-2, 1.0], size=(4000, 3))  # many slow samples
    out = ev._flat_outputs(d)
    exact = flat_map(hoist.crane, laws, d, smooth=False).forces
    up, lo = out[:, 0:3], out[:, 3:6]
    assert np.all(up >= exact - 1e-3)
    assert np.all(lo <= exact + 1e-3)
    fm = flat_map(hoist.crane, laws, d, smooth=True)
    fast = np.abs(np.stack([fm.state[:, 1], fm.state[:, 3], fm.state[:, 5]], axis=1)) > 0.02
    assert np.allclose(up[fast], exact[fast], atol=1e-3)
    assert np.allclose(lo[fast], exact[fast], atol=1e-3)


def test_problem_roundtrip_and_linear_dynamics(hoist, hoist_guess):
    laws = friction_laws(hoist, "CM")
    N = 60
    problem = TrajectoryProblem(hoist, laws, Mesh(N, 3.0), v_eps=2e-3,
                                scales=np.array([0.3, 0.3, 1.0, 2.0, 30.0]))
    # An exactly piecewise-quartic trajectory: integrate random snaps from rest at the start.
    from drake_crane.planning.problem import Trajectory
    rng = np.random.default_rng(2)
    h = 3.0 * 1.1 / N  # c = 1.1
    snap = rng.standard_normal((N, 3)) * 10
    flat = np.zeros((N + 1, 3, 4))
    flat[0, :, 0] = hoist.start
    M = quartic_weights(np.array([h]))[0]
    for k in range(N):
        full = np.concatenate([flat[k], snap[k][:, None]], axis=1)
        flat[k + 1] = (full @ M.T)[:, :4]
    traj = Trajectory(t=h * np.arange(N + 1), flat=flat.reshape(N + 1, 12), snap=snap)
    x = problem.decision_values(traj)
    back = problem.trajectory_from(x)
    assert np.allclose(back.t, traj.t) and np.allclose(back.flat, traj.flat) and np.allclose(back.snap, traj.snap)
    lin = problem.prog.linear_equality_constraints()[0]
    A = lin.evaluator().GetDenseA()
    assert np.max(np.abs(A @ x - lin.evaluator().lower_bound())) < 1e-9


@given(st.floats(-0.1, 1.1), st.floats(-0.1, 1.1), st.floats(-1.0, -0.05))
def test_rrt_validity_clearance_is_the_hanging_rope_distance(x, y, z):
    """The scalar RRT* check equals the vectorized one and the exact distance of the vertical
    rope segment (trolley plane -> payload) computed independently."""
    from layouts import cylinder_layouts

    for scenario in (load_scenario("three_obstacles"), cylinder_layouts()["columns"]()):
        p = np.array([x, y, z])
        rope = min(float(segment_distance(b, np.array([x, y, 0.0]), p)[0]) for b in scenario.obstacles)
        payload = min(float(point_distance(b, p)) for b in scenario.obstacles)
        t = obstacle_table(scenario.obstacles)
        lim = scenario.limits
        for payload_only, expected in ((False, rope), (True, payload)):
            # Every obstacle listed in every cell (reach 1 m): the exact clearance.
            grid = Grid.build(scenario.obstacles, lim.trolley_x, lim.trolley_y, 1.0).arrays()
            kernel = _clearance_kernel(t.kind, t.prm, t.hanging, grid, x, y, z, payload_only)
            assert kernel == pytest.approx(float(hanging_clearance(scenario, p, payload_only)), abs=1e-12)
            assert kernel == pytest.approx(expected, abs=1e-7)


def test_rrt_star_is_seeded_and_clear(hoist):
    a = rrt_star_path(hoist, seed=5, iterations=1500)
    b = rrt_star_path(hoist, seed=7, iterations=1500)
    c = rrt_star_path(hoist, seed=5, iterations=1500)
    assert np.array_equal(a, c)
    assert not (a.shape == b.shape and np.array_equal(a, b))
    assert np.all(hanging_clearance(hoist, a) >= hoist.planner.safety_margin + 0.02 - 1e-12)


@pytest.mark.parametrize("name, seed, iterations, payload_only", [
    ("hoist_over", 5, 1500, False), ("three_obstacles", 0, 4000, False), ("three_obstacles", 3, 1500, True)])
def test_compiled_motion_check_gives_ompls_own_rrt_star_path(name, seed, iterations, payload_only):
    """RRT* with the compiled motion check (one call per motion) finds exactly the path that it
    finds with OMPL's own discrete motion validator calling the state check per state: the
    same verdict on every motion, so the same tree. And after the install step's
    ``compile_ahead`` the planner's calls compile nothing new."""
    from drake_crane.planning import compiled, guess_path

    scenario = load_scenario(name)
    compiled.compile_ahead()
    signatures = list(guess_path._motion_kernel.signatures)
    ours = rrt_star_path(scenario, seed, iterations=iterations, payload_only=payload_only)
    theirs = rrt_star_path(scenario, seed, iterations=iterations, payload_only=payload_only,
                           compiled_motions=False)
    assert np.array_equal(ours, theirs), (ours.shape, theirs.shape)
    assert list(guess_path._motion_kernel.signatures) == signatures


@pytest.mark.parametrize("name, seed, iterations, payload_only, extra", [
    ("hoist_over", 5, 1500, False, 0.02), ("three_obstacles", 0, 4000, False, 0.02),
    ("three_obstacles", 3, 1500, True, 0.02), ("slot 6 cm", 1, 4000, False, 0.004),
    ("corridors 8 cm (hoist_over)", 1, 4000, False, 0.004)])
def test_rrt_star_radius_neighbourhoods_give_the_k_nearest_path(name, seed, iterations, payload_only, extra):
    """RRT* over the nodes within its 5 cm range finds exactly the path of OMPL's default
    k-nearest neighbourhoods (530 nodes, of which those beyond the range are dropped): the
    same neighbours. With a range wider than the radius bound the two differ, so the switch
    is in effect."""
    scenario = LAYOUTS[name]() if name in LAYOUTS else load_scenario(name)
    ours = rrt_star_path(scenario, seed, iterations=iterations, payload_only=payload_only, extra=extra)
    theirs = rrt_star_path(scenario, seed, iterations=iterations, payload_only=payload_only, extra=extra,
                           k_nearest=True)
    assert np.array_equal(ours, theirs), (ours.shape, theirs.shape)
    if name == "hoist_over":
        wide = rrt_star_path(scenario, seed, iterations=iterations, step=0.3)
        wide_k = rrt_star_path(scenario, seed, iterations=iterations, step=0.3, k_nearest=True)
        assert not (wide.shape == wide_k.shape and np.array_equal(wide, wide_k))


def test_guess_is_rest_to_rest_and_clear(hoist, hoist_guess):
    g: Guess = hoist_guess
    d0, d1 = g.derivatives(np.array([0.0, g.T]))
    assert np.allclose(d0[:, 0], hoist.start) and np.allclose(d1[:, 0], hoist.goal)
    assert np.allclose(d0[:, 1:], 0.0, atol=1e-9) and np.allclose(d1[:, 1:], 0.0, atol=1e-9)
    t = np.linspace(0, g.T, 3000)
    d = g.derivatives(t)
    fm = flat_map(hoist.crane, friction_laws(hoist, "CM"), d, smooth=True)
    trolley = np.stack([fm.state[:, 0], fm.state[:, 2], 0 * t], axis=1)
    for box in hoist.obstacles:
        dist, _ = segment_distance(box, trolley, d[:, :, 0])
        assert dist.min() > hoist.planner.safety_margin  # strictly outside, with the margin


def test_recheck_catches_a_rope_through_a_box_and_force_jumps(hoist, hoist_guess):
    # A slow straight line at the payload's height: the payload passes under nothing, but the
    # wall (z up to -0.36) is hit by the payload at z = -0.6: clearance must fail.
    from drake_crane.planning.problem import Trajectory
    N = 100
    t = np.linspace(0, 8.0, N + 1)
    s = t / 8.0
    beta = 126 * s ** 5 - 420 * s ** 6 + 540 * s ** 7 - 315 * s ** 8 + 70 * s ** 9
    flat = np.zeros((N + 1, 12))
    start, goal = np.array(hoist.start), np.array(hoist.goal)
    for a in range(3):
        flat[:, 4 * a] = start[a] + (goal[a] - start[a]) * beta
    # Only positions (derivatives zero): the plan is not even consistent -> continuity fails too.
    rep = recheck(hoist, "CM", t, flat, np.zeros((N, 3)))
    assert not rep.passed
    assert not rep.worst("clearance[wall]").ok
    assert not rep.worst("knot_continuity").ok
    # One-sided force limits: a snap jump at a knot shows on one side only.
    traj = resample(guess_on_mesh(hoist_guess, 40), 400)
    good = recheck(hoist, "CM", traj.t, traj.flat, traj.snap)
    assert good.worst("force_x").ok
    times, _, d = dense_samples(traj.t, traj.flat, traj.snap)
    assert times.shape == (400, 11)


def test_recheck_rows_name_units_and_say_slack_or_within_tolerance(hoist, hoist_guess):
    """Rows used to read ``rest_start worst +0  vs bound +0`` (no unit) and mark a positive
    "violation" ok without saying that the tolerance covers it."""
    from drake_crane.planning.recheck import CheckResult

    inside = CheckResult("clearance[wall]", True, 2.55e-5, 1e-3, 0.00997, 0.01, 1.79, 180, "m")
    assert "vs bound +0.01 m (beyond by 2.55e-05 m, within the tolerance 0.001 m)" in inside.line()
    slack = CheckResult("force_x", True, -0.002, 0.008, 7.998, 8.0, 1.28, 129, "N")
    assert "worst +7.998 N vs bound +8 N (slack 0.002 N)" in slack.line()
    failed = CheckResult("force_y", False, 0.05, 0.005, 5.05, 5.0, 0.7, 70, "N")
    assert failed.line().lstrip().startswith("FAIL") and "over the tolerance 0.005 N" in failed.line()
    traj = resample(guess_on_mesh(hoist_guess, 40), 400)
    report = recheck(hoist, "CM", traj.t, traj.flat, traj.snap)
    for check in report.checks:
        assert check.unit, f"{check.name} has no unit"
        assert "  vs" not in check.line() and "violation" not in check.line(), check.line()


def test_screening_keeps_a_row_in_every_interval_so_the_mumps_path_reads_the_program(hoist, hoist_guess):
    """However narrow the screening, each interval keeps its path row nearest the threshold
    (a program needs one path binding per interval; with none kept the MUMPS path refused
    it), and only the first interval keeps them all."""
    from drake_crane.planning.program_arrays import ProgramArrays

    laws = friction_laws(hoist, "CM")
    traj = guess_on_mesh(hoist_guess, 60)
    mesh = Mesh(60, traj.T)
    ev = PathEvaluator(hoist, laws, 1e-3)
    mask = screen_rows(ev, traj, mesh, window=0, force_fraction=0.0, limit_fraction=0.0,
                       clearance_distance=-1.0)
    assert mask.any(axis=1).all() and mask[0].all()
    assert (mask[1:].sum(axis=1) == 1).all()  # nothing is near such thresholds: one row each
    problem = TrajectoryProblem(hoist, laws, mesh, v_eps=1e-3, scales=DEFAULT_SCALES, row_mask=mask)
    assert ProgramArrays(problem).N == 60


def test_start_scales_put_the_starts_largest_derivatives_at_the_targets():
    """A range plan's cold stage is scaled by its start (``mesh.start_scales``). Analytic start:
    p(t) = a t^4 / 24 per axis (constant snap a), on a mesh whose duration is not the start's,
    so that the normalized derivatives carry c^i; read back through the problem's own scaled
    decision vector."""
    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, "CM")
    N, T, T0 = 12, 3.0, 4.0
    a = np.array([0.02, -0.01, 0.005])
    t = np.linspace(0.0, T, N + 1)
    powers = np.stack([t ** 4 / 24, t ** 3 / 6, t ** 2 / 2, t], axis=-1)  # (N+1, 4): orders 0..3 over a
    flat = (a[None, :, None] * powers[:, None, :]).reshape(N + 1, 12)
    start = Trajectory(t=t, flat=flat, snap=np.tile(a, (N, 1)))
    mesh = Mesh(N, T0)
    targets, defaults = np.array(StageTuning().range_cold_targets), DEFAULT_SCALES
    scales = start_scales(start, mesh, defaults, targets)
    c, amax = T / T0, np.max(np.abs(a))
    expected = [amax * T ** 3 / 6 * c, amax * T ** 2 / 2 * c ** 2, amax * T * c ** 3, amax * c ** 4] / targets
    np.testing.assert_allclose(scales, np.concatenate([defaults[:1], expected]), rtol=1e-12)
    problem = TrajectoryProblem(scenario, laws, mesh, v_eps=1e-3, scales=scales)
    V = problem.decision_values(start)
    head = V[:16 * N].reshape(N, 16)
    Y = np.concatenate([head[:, :12], V[16 * N:][None, :]]).reshape(N + 1, 3, 4)
    largest = np.concatenate([np.abs(Y[..., 1:]).max(axis=(0, 1)), [np.abs(head[:, 12:15]).max()]])
    np.testing.assert_allclose(largest, targets, rtol=1e-12)
    # A start at rest keeps the given scales (nothing to measure).
    rest = Trajectory(t=t, flat=np.zeros_like(flat), snap=np.zeros((N, 3)))
    np.testing.assert_array_equal(start_scales(rest, mesh, defaults, targets), defaults)
