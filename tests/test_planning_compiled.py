"""The compiled path evaluator (what the optimizer calls) against the numpy reference
``PathEvaluator.evaluate``: same rows and Jacobians on random inputs, for every friction
model, robust dry factors, every obstacle mode and both scenarios."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from drake_crane.friction import friction_laws
from drake_crane.planning.compiled import CompiledPathEvaluator
from drake_crane.planning.evaluator import PathEvaluator, PathSpec
from drake_crane.scenario import load_scenario


def _random_locals(scenario, K: int, seed: int):
    """Normalized knot states, snaps and time scales near the scenario's workspace (a mix of
    slow and fast intervals, so that the tanh sign terms and every box face get exercised)."""
    rng = np.random.default_rng(seed)
    start, goal = np.asarray(scenario.start), np.asarray(scenario.goal)
    lam = rng.uniform(0.0, 1.0, K)
    Y = np.zeros((K, 3, 4))
    Y[:, :, 0] = start + lam[:, None] * (goal - start) + 0.02 * rng.standard_normal((K, 3))
    Y[:, :, 1:] = rng.standard_normal((K, 3, 3)) * np.array([0.3, 1.0, 5.0])
    Y[:, :, 1] *= rng.choice([1e-4, 1e-2, 1.0], size=(K, 3))  # velocities near zero too
    W = 30.0 * rng.standard_normal((K, 3))
    c = rng.uniform(0.6, 1.6, K)
    return Y, W, c


def _compare(scenario, model, spec, seed=0, K=60):
    ev = PathEvaluator(scenario, friction_laws(scenario, model), 2e-3, spec)
    fast = CompiledPathEvaluator(ev)
    Y, W, c = _random_locals(scenario, K, seed)
    rows, J = ev.evaluate(Y, W, c, 0.01)
    rows_c, J_c = fast.evaluate(Y, W, c, 0.01)
    values_c, none = fast.evaluate(Y, W, c, 0.01, jacobian=False)
    assert none is None
    assert np.all(np.isfinite(rows)) and np.all(np.isfinite(J))
    assert np.allclose(values_c, rows_c, rtol=0, atol=0)
    scale = np.maximum(1.0, np.abs(rows))
    assert np.max(np.abs(rows_c - rows) / scale) < 1e-10
    # Both Jacobians come from the same central differences (same steps): they agree to
    # the differences' rounding noise, far below their truncation error. Except at contact:
    # a clearance row of a rope touching or entering a box is clamped at zero, where it is
    # not differentiable, and the two evaluators' last bits (0 against 6e-17) pick different
    # one-sided slopes (1.2 % of random layouts have such a row; away from contact the worst
    # difference over 6,000 of them was 9e-9).
    jscale = np.maximum(1.0, np.abs(J).max(axis=2, keepdims=True))
    contact = (ev.row_output >= 10) & (np.minimum(np.abs(rows), np.abs(rows_c)) < 1e-9)
    assert np.max((np.abs(J_c - J) / jscale)[~contact]) < 1e-6


@pytest.mark.parametrize("name", ["hoist_over", "three_obstacles"])
@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
def test_compiled_rows_and_jacobians_match_numpy(name, model):
    # A seed of its own per case, the same in every process (``hash`` of strings is not).
    _compare(load_scenario(name), model, PathSpec(), seed=zlib.crc32(f"{name} {model}".encode()) % 1000)


@pytest.mark.parametrize("mode", ["segment", "points", "payload"])
def test_compiled_matches_numpy_in_every_obstacle_mode(mode):
    _compare(load_scenario("three_obstacles"), "CM", PathSpec(obstacle_mode=mode), seed=7)


@pytest.mark.parametrize("P", [0.3, 1.2])
def test_compiled_matches_numpy_with_robust_dry_factors(P):
    """The per-row dry factors of the friction band (P > 1 clamps the small side at 0)."""
    spec = PathSpec(friction_uncertainty=P, force_backoff=0.5)
    _compare(load_scenario("hoist_over"), "CM", spec, seed=11)


def test_compiled_single_interval_equals_the_batch():
    """The optimizer evaluates one interval per binding: the same numbers as in a batch."""
    sc = load_scenario("hoist_over")
    fast = CompiledPathEvaluator(PathEvaluator(sc, friction_laws(sc, "CM"), 2e-3, PathSpec()))
    Y, W, c = _random_locals(sc, 5, 3)
    rows, J = fast.evaluate(Y, W, c, 0.01)
    for k in range(5):
        r1, J1 = fast.evaluate(Y[k:k + 1], W[k:k + 1], c[k:k + 1], 0.01)
        assert np.array_equal(r1[0], rows[k]) and np.array_equal(J1[0], J[k])


def test_compiled_matches_numpy_with_a_payload_mass_range():
    """Force rows at both ends of a payload-mass range, with the friction band on top."""
    spec = PathSpec(payload_mass=(0.35, 0.65), friction_uncertainty=0.2)
    ev = PathEvaluator(load_scenario("hoist_over"), friction_laws(load_scenario("hoist_over"), "CM"), 2e-3, spec)
    assert list(ev.masses) == [0.35, 0.65] and ev.n_rows == PathEvaluator(
        ev.scenario, ev.laws, 2e-3, PathSpec()).n_rows + 6 * len(spec.force_sigmas)
    _compare(load_scenario("hoist_over"), "CM", spec, seed=13)


def test_compile_ahead_compiles_what_the_planner_calls():
    """The install step (``python -m drake_crane.planning.warm``) is only worth its time if
    it compiles the kernel for exactly the argument types the optimizer's bindings pass:
    after ``compile_ahead``, evaluating a real problem's interval adds no new compiled
    signature (numba would compile it then, on the first plan)."""
    from drake_crane.friction import DEFAULT_V_EPS, FrictionModel
    from drake_crane.planning import compiled
    from drake_crane.planning.mesh import Mesh
    from drake_crane.planning.planner import DEFAULT_SCALES
    from drake_crane.planning.problem import TrajectoryProblem

    compiled.compile_ahead()
    signatures = list(compiled._evaluate.signatures)
    assert signatures
    scenario = load_scenario("three_obstacles")
    problem = TrajectoryProblem(scenario, friction_laws(scenario, FrictionModel.SM), Mesh(8, 0.8),
                                v_eps=DEFAULT_V_EPS, scales=DEFAULT_SCALES)
    locals_ = np.linspace(0.2, 1.0, 16)
    for jacobian in (True, False):
        problem._compute(locals_, 1, jacobian)
    assert list(compiled._evaluate.signatures) == signatures
