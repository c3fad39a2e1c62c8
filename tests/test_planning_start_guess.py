"""The replan guess moved onto the NLP's exact dynamics (drake_crane/planning/start_guess.py,
``on_the_dynamics``): it meets them, keeps its ends, and leaves a guess that meets them as it is."""

from __future__ import annotations

import math

import numpy as np

from drake_crane.planning.mesh import Trajectory
from drake_crane.planning.options import DEFAULT_SCALES
from drake_crane.planning.start_guess import on_the_dynamics


def integrated(rng: np.random.Generator, N: int = 30, h: float = 0.04) -> Trajectory:
    """Knots integrated exactly from a random start under random piecewise-constant snaps."""
    snap = rng.normal(0, 20, (N, 3))
    snap[-1] = 0.0
    knots = np.zeros((N + 1, 3, 4))
    knots[0] = rng.normal(0, 0.3, (3, 4))
    for k in range(N):
        for i in range(4):
            knots[k + 1, :, i] = (sum(h ** (j - i) / math.factorial(j - i) * knots[k, :, j] for j in range(i, 4))
                                  + h ** (4 - i) / math.factorial(4 - i) * snap[k])
    return Trajectory(t=h * np.arange(N + 1), flat=knots.reshape(N + 1, 12), snap=snap)


def dynamics_residual(traj: Trajectory) -> float:
    h = traj.t[1] - traj.t[0]
    f = traj.flat.reshape(-1, 3, 4)
    worst = 0.0
    for i in range(4):
        pred = (sum(h ** (j - i) / math.factorial(j - i) * f[:-1, :, j] for j in range(i, 4))
                + h ** (4 - i) / math.factorial(4 - i) * traj.snap)
        worst = max(worst, float(np.abs(f[1:, :, i] - pred).max()))
    return worst


def test_a_guess_on_the_dynamics_stays_as_it_is():
    traj = integrated(np.random.default_rng(0))
    out = on_the_dynamics(traj, DEFAULT_SCALES)
    np.testing.assert_allclose(out.flat, traj.flat, atol=1e-9)
    np.testing.assert_allclose(out.snap, traj.snap, atol=1e-7)


def weighted_distance(a: Trajectory, b: Trajectory) -> float:
    """Squared distance in the NLP's scaled units (knots and snaps)."""
    scale = np.tile(DEFAULT_SCALES[:4], 3)
    return float(np.sum(((a.flat - b.flat) / scale) ** 2) + np.sum(((a.snap - b.snap) / DEFAULT_SCALES[4]) ** 2))


def test_a_perturbed_guess_is_moved_onto_the_dynamics_keeping_its_ends():
    """Inner knots and snaps perturbed: the result meets the dynamics, keeps the ends (and with
    ``keep_first_snap`` the first snap), and is no farther from the perturbed guess than the
    exact trajectory it came from (which meets the same conditions)."""
    rng = np.random.default_rng(1)
    traj = integrated(rng)
    flat, snap = traj.flat.copy(), traj.snap.copy()
    flat[1:-1] += rng.normal(0, 0.01, flat[1:-1].shape)
    snap[:-1] += rng.normal(0, 5, snap[:-1].shape)
    noisy = Trajectory(t=traj.t, flat=flat, snap=snap)
    assert dynamics_residual(noisy) > 1e-3
    for keep in (False, True):
        out = on_the_dynamics(noisy, DEFAULT_SCALES, keep_first_snap=keep)
        assert dynamics_residual(out) < 1e-10
        np.testing.assert_array_equal(out.t, noisy.t)
        np.testing.assert_allclose(out.flat[[0, -1]], noisy.flat[[0, -1]], atol=1e-12)
        assert np.abs(out.snap[-1]).max() < 1e-10
        if keep:
            np.testing.assert_allclose(out.snap[0], noisy.snap[0], atol=1e-10)
        else:
            assert weighted_distance(out, noisy) <= weighted_distance(traj, noisy)
