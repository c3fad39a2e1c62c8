"""Stick-slip friction block and hybrid plant: analytic break-away, exact stick, reversal."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_crane.dynamics import accelerations, rest_state
from drake_crane.friction import friction_laws
from drake_crane.scenario import load_scenario
from drake_crane.simulation.friction_law import CompiledFrictionLaw, FrictionLawSystem, SimFrictionLaws
from drake_crane.simulation.stick_slip import StickSlipCranePlant
from drake_crane.simulation.stick_slip_kernels import _crane_constants, _resolved_into, affine_accelerations, compiled_entry
from drake_crane.simulation.stick_slip_modes import (SLIP_NEG, SLIP_POS, STUCK, constrained_dynamics,
                                                     resolve_modes)

SCENARIO = load_scenario("hoist_over")
CRANE = SCENARIO.crane
HOLD = -CRANE.mass_payload * CRANE.gravity  # static hoist force [N]
LAWS = SimFrictionLaws.from_laws(friction_laws(SCENARIO, "CM"))


def add_plant_with_law(builder: DiagramBuilder, payload) -> StickSlipCranePlant:
    """The plant fed by its friction law (the nominal CM laws), added to ``builder``."""
    plant = builder.AddSystem(StickSlipCranePlant(CRANE, False, payload))
    law = builder.AddSystem(FrictionLawSystem(LAWS))
    builder.Connect(law.GetOutputPort("friction_law"), plant.GetInputPort("friction_law"))
    return plant


def open_loop(forces: PiecewisePolynomial, payload, t_end: float, *, isolation: float = 1e-7,
              accuracy: float = 1e-6, initial_state=None, initial_modes=None, period: float = 0.001):
    """Plant + friction law driven by a force trajectory; returns (t, states, modes, plant)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(forces))
    plant = add_plant_with_law(builder, payload)
    builder.Connect(source.get_output_port(), plant.GetInputPort("actuation"))
    log_x = LogVectorOutput(plant.GetOutputPort("state"), builder, period)
    log_m = LogVectorOutput(plant.GetOutputPort("mode"), builder, period)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ResetIntegratorFromFlags(sim, "runge_kutta3", 0.01)
    ctx = sim.get_mutable_context()
    ctx.SetAccuracy(isolation / 0.01)
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    if initial_state is not None:
        pctx.SetContinuousState(initial_state)
    if initial_modes is not None:
        pctx.SetDiscreteState(0, np.asarray(initial_modes, float))
    sim.Initialize()
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.AdvanceTo(t_end)
    lx, lm = log_x.FindLog(ctx), log_m.FindLog(ctx)
    return lx.sample_times(), lx.data().T, lm.data().T, plant


def ramp(axis: int, rate: float, t_end: float) -> PiecewisePolynomial:
    """Holding forces plus ``rate * t`` on ``axis`` (0 x, 1 y, 2 hoist) [N]."""
    base = np.array([0.0, 0.0, HOLD])
    slope = np.zeros(3)
    slope[axis] = rate
    return PiecewisePolynomial.FirstOrderHold([0.0, t_end], np.stack([base, base + slope * t_end], axis=1))


AXIS_POS = {0: 0, 1: 2, 2: 4}  # position index of each axis in the state


# ----------------------------------------------------------------------------- pure functions
@given(st.lists(st.floats(-2, 2), min_size=16, max_size=16), st.booleans())
def test_affine_accelerations_match_dynamics(values, exact):
    x = np.array(values[:10])
    x[4] = 0.2 + abs(x[4]) * 0.2  # L > 0
    x[6] = 1.2 + 0.3 * np.tanh(x[6])  # sin(alpha) away from 0
    F, f = np.array(values[10:13]), np.array(values[13:16])
    c, B = affine_accelerations(CRANE, x.tolist(), exact)
    expected = np.array(accelerations(CRANE, x, F, f, exact_rope_reaction=exact))
    np.testing.assert_allclose(np.array(c) + np.array(B) @ (F - f), expected, rtol=1e-12, atol=1e-12)


def test_law_block_is_the_exact_cm_law():
    """Slipping friction is eqs. 6-10 with the exact sign; bounds are C_pos, C_neg."""
    system = FrictionLawSystem(LAWS)
    law = system.GetOutputPort("friction_law").Eval(system.CreateDefaultContext())
    cm = friction_laws(SCENARIO, "CM")
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rest_state([0.0, 0.0, -0.5])
        x[[0, 2, 4]] = rng.uniform([0, 0, 0.15], [0.5, 0.6, 0.7])
        x[[1, 3, 5]] = rng.uniform(0.001, 0.3, 3)
        out = law.vector(x)
        np.testing.assert_allclose(out, LAWS.law_vector(x), rtol=0, atol=1e-12)
        for k, axis in enumerate(cm.axes):
            p, v = x[2 * k], x[2 * k + 1]
            c_pos, c_neg = axis.dry_bounds(p)
            assert out[4 * k] == pytest.approx(c_pos, abs=1e-12)
            assert out[4 * k + 1] == pytest.approx(c_neg, abs=1e-12)
            assert out[4 * k + 2] == pytest.approx(axis.exact(p, v), abs=1e-12)  # v > 0
        x[[1, 3, 5]] *= -1.0
        out = law.vector(x)
        for k, axis in enumerate(cm.axes):
            p, v = x[2 * k], x[2 * k + 1]
            assert out[4 * k + 3] == pytest.approx(axis.exact(p, v), abs=1e-12)  # v < 0


@pytest.mark.parametrize("variation, seed", [(0.3, 1), (1.2, 7)])
def test_law_block_is_the_perturbed_law(variation, seed):
    """The block's compiled law is exactly ``SimFrictionLaws.law_vector`` for perturbed dry
    functions too (Chebyshev profile, clamp at 0, positions beyond the travel range)."""
    from drake_crane.simulation.uncertainty import simulator_friction

    laws = simulator_friction(SCENARIO, variation, seed)
    assert laws != LAWS
    system = FrictionLawSystem(laws)
    law = system.GetOutputPort("friction_law").Eval(system.CreateDefaultContext())
    assert law.laws is laws
    rng = np.random.default_rng(seed)
    for _ in range(50):
        x = rest_state([0.0, 0.0, -0.5])
        x[[0, 2, 4]] = rng.uniform([-0.2, -0.2, 0.05], [0.8, 0.9, 1.0])  # also outside the rails
        x[[1, 3, 5]] = rng.uniform(-0.3, 0.3, 3)
        np.testing.assert_array_equal(law.vector(x), laws.law_vector(x))


def test_stuck_friction_zeroes_stuck_accelerations_exactly():
    rng = np.random.default_rng(0)
    for modes in ([0, 0, 0], [0, 1, 0], [1, 0, -1], [0, 0, 1]):
        x = rest_state([0.2, 0.3, -0.5])
        x[6] += 0.05
        x[8] = -0.03
        x[7], x[9] = 0.2, -0.1
        for k, m in enumerate(modes):
            x[2 * k + 1] = 0.0 if m == 0 else 0.1 * m
        F = [rng.uniform(-3, 3), rng.uniform(-3, 3), HOLD + rng.uniform(-1, 1)]
        law = LAWS.law_vector(x)
        acc, f, margins = constrained_dynamics(CRANE, x.tolist(), F, law, modes, False)
        reference = accelerations(CRANE, x, F, f)
        for k, m in enumerate(modes):
            if m == STUCK:
                assert acc[k] == 0.0
                assert abs(reference[k]) < 1e-12  # the solved friction really holds the axis
                assert margins[2 * k] == pytest.approx(law[4 * k] - f[k])
            else:
                assert f[k] == law[4 * k + 2 + (m < 0)]
        np.testing.assert_allclose(acc[3:], reference[3:], atol=1e-12)


def plant_with_friction_law():
    """(diagram, plant, root context, plant context): the plant fed by its friction law, the
    actuation exported as the diagram's input ``actuation``."""
    builder = DiagramBuilder()
    plant = add_plant_with_law(builder, [0.3, 0.3, -0.6])
    builder.ExportInput(plant.GetInputPort("actuation"), "actuation")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    return diagram, plant, ctx, pctx


def test_compiled_entry_is_the_solve_without_dispatch():
    """The plant's solve is called through numba's compiled entry (the speed-up is real on this
    numba, not a silent fallback to the dispatcher) and gives the dispatcher's numbers."""
    x = rest_state([0.2, 0.3, -0.5])
    x[[1, 6, 7]] = 0.1, 0.05, 0.2
    table = CompiledFrictionLaw(LAWS).table
    by_dispatch, by_entry = np.empty(19), np.empty(19)
    common = (_crane_constants(CRANE), x, np.array([1.0, -2.0, HOLD]), table, np.array([1.0, 0.0, 0.0]), False)
    entry = compiled_entry(_resolved_into, *common, by_dispatch)
    assert entry is not _resolved_into
    entry(*common, by_entry)
    np.testing.assert_array_equal(by_entry, by_dispatch)


def test_plant_derivatives_are_the_constrained_dynamics_at_every_call():
    """Successive derivative evaluations of the plant (the first one compiles the solve's
    entry, the later ones call it) at random states, modes and forces equal the Python
    reference ``constrained_dynamics``."""
    diagram, plant, ctx, pctx = plant_with_friction_law()
    rng = np.random.default_rng(3)
    for _ in range(6):
        x = rest_state([0.2, 0.3, -0.5]) + rng.uniform(-0.05, 0.05, 10)
        modes = [int(m) for m in rng.integers(-1, 2, 3)]
        for k, m in enumerate(modes):
            x[2 * k + 1] = 0.0 if m == STUCK else 0.1 * m
        F = [rng.uniform(-3, 3), rng.uniform(-3, 3), HOLD + rng.uniform(-1, 1)]
        pctx.SetContinuousState(x)
        pctx.SetDiscreteState(np.array(modes, dtype=float))
        diagram.get_input_port().FixValue(ctx, F)
        acc, _, _ = constrained_dynamics(CRANE, x.tolist(), F, LAWS.law_vector(x), modes, False)
        xdot = plant.EvalTimeDerivatives(pctx).CopyToVector()
        np.testing.assert_allclose(xdot[1::2], acc, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(xdot[0::2], x[1::2])


def test_one_witness_per_mode_set_is_the_minimum_of_the_axis_conditions():
    """The active witness of a mode set is the minimum of the per-axis switch conditions
    (+-v + eps_v slipping, min(C_pos - f, C_neg + f) + eps_f stuck), which the plant also
    reports with their rates (SwitchConditions, for the runner's forecast)."""
    diagram, plant, ctx, pctx = plant_with_friction_law()
    rng = np.random.default_rng(5)
    for modes in ([0, 0, 0], [1, 0, -1], [-1, 1, 1], [0, -1, 0]):
        x = rest_state([0.3, 0.3, -0.6])
        x[6] += 0.04
        x[7] = 0.1
        for k, m in enumerate(modes):
            x[2 * k + 1] = 0.0 if m == STUCK else m * rng.uniform(1e-3, 0.2)
        pctx.SetContinuousState(x)
        pctx.SetDiscreteState(0, np.asarray(modes, float))
        F = [rng.uniform(-2, 2), rng.uniform(-2, 2), HOLD + rng.uniform(-0.5, 0.5)]
        diagram.GetInputPort("actuation").FixValue(ctx, F)
        assert len(plant.GetWitnessFunctions(pctx)) == 1
        got_modes, terms, rates = plant.SwitchConditions(pctx)
        assert got_modes == tuple(modes)
        acc, f, margins = constrained_dynamics(CRANE, x.tolist(), F, LAWS.law_vector(x), modes, False)
        for k, m in enumerate(modes):
            if m == STUCK:
                assert terms[k] == pytest.approx(min(margins[2 * k], margins[2 * k + 1]) + 1e-9, abs=1e-12)
                assert rates[k] is None
            else:
                assert terms[k] == pytest.approx(m * x[2 * k + 1] + 1e-12, abs=0, rel=1e-15)
                assert rates[k] == pytest.approx(m * acc[k], rel=1e-12, abs=1e-12)
        assert plant._switch_witness(tuple(modes))(pctx) == min(terms)


def test_resolve_modes_reversal_goes_through_stick():
    """At a velocity zero crossing the axis sticks (v = 0 exactly) and breaks away only if
    pushed beyond its bound, in the direction it is pushed."""
    x = rest_state([0.2, 0.3, -0.6])
    x[1] = -1e-13  # slipping + axis whose velocity just crossed zero
    c_pos, c_neg = LAWS.x.dry_pos(0.2), LAWS.x.dry_neg(0.2)
    law = LAWS.law_vector(x)
    weak = [-0.5 * c_neg, 0.0, HOLD]
    modes, state = resolve_modes(CRANE, x, weak, law, [SLIP_POS, STUCK, STUCK], False)
    assert modes == [STUCK, STUCK, STUCK] and state[1] == 0.0
    strong = [-1.5 * c_neg, 0.0, HOLD]
    modes, state = resolve_modes(CRANE, x, strong, law, [SLIP_POS, STUCK, STUCK], False)
    assert modes == [SLIP_NEG, STUCK, STUCK] and state[1] == 0.0
    # Pushed the other way, beyond C_pos: it would have kept slipping +, but at v = 0 that is
    # a break-away toward + (no spurious reversal).
    modes, _ = resolve_modes(CRANE, x, [1.5 * c_pos, 0.0, HOLD], law, [SLIP_POS, STUCK, STUCK], False)
    assert modes == [SLIP_POS, STUCK, STUCK]


# ----------------------------------------------------------------------------- break-away
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("direction", [1, -1])
def test_ramp_break_away_at_the_analytic_time(axis, direction):
    """F = (holding) + direction * r t on one axis: the axis is exactly still until
    r t* = C_dir(p0), then moves in the pushed direction; the others stay exactly still."""
    payload = {0: [0.30, 0.30, -0.60], 1: [0.25, 0.45, -0.60], 2: [0.25, 0.30, -0.40]}[axis]
    p0 = rest_state(payload)[AXIS_POS[axis]]
    axis_law = LAWS.axes[axis]
    bound = axis_law.dry_pos(p0) if direction > 0 else axis_law.dry_neg(p0)
    rate = 4.0  # [N/s]
    t_star = bound / rate
    t, x, modes, plant = open_loop(ramp(axis, direction * rate, t_star + 0.3), payload, t_star + 0.3)
    assert len(plant.events) >= 1
    time_, old, new = plant.events[0]
    assert old[axis] == STUCK and new[axis] == direction
    assert abs(time_ - t_star) < 2e-6, (time_, t_star)
    before = t < time_
    i = AXIS_POS[axis]
    assert np.all(x[before, i] == p0)  # bitwise: exactly still under the sub-threshold force
    assert np.all(x[before, i + 1] == 0.0)
    assert direction * (x[-1, i] - p0) > 1e-6  # it did break away, the pushed way
    for other in set(range(3)) - {axis}:
        j = AXIS_POS[other]
        assert np.all(x[:, j] == x[0, j]) and np.all(modes[:, other] == STUCK)


def test_break_away_bound_depends_on_position_and_direction():
    """Same ramp at two trolley positions and both directions: break-away times follow
    C_pos(x) and C_neg(x) (which differ)."""
    rate, times = 4.0, {}
    for x0 in (0.10, 0.40):
        for direction in (1, -1):
            bound = LAWS.x.dry_pos(x0) if direction > 0 else LAWS.x.dry_neg(x0)
            _, _, _, plant = open_loop(ramp(0, direction * rate, bound / rate + 0.05), [x0, 0.3, -0.6],
                                       bound / rate + 0.05)
            times[(x0, direction)] = plant.events[0][0]
            assert abs(plant.events[0][0] - bound / rate) < 2e-6
    assert len({round(v, 3) for v in times.values()}) == 4  # four different bounds


def test_sub_threshold_force_keeps_axes_exactly_still():
    """95 % of every bound on all three axes at once, held for 2 s: nothing moves, ever."""
    payload = [0.3, 0.3, -0.6]
    x0 = rest_state(payload)
    level = np.array([0.95 * LAWS.x.dry_pos(x0[0]), -0.95 * LAWS.y.dry_neg(x0[2]),
                      HOLD + 0.95 * LAWS.hoist.dry_pos(x0[4])])
    forces = PiecewisePolynomial.FirstOrderHold([0.0, 1.0, 2.0], np.stack([[0, 0, HOLD], level, level], axis=1))
    t, x, modes, plant = open_loop(forces, payload, 2.0)
    assert plant.events == []
    assert np.all(x[:, :6] == x0[:6]) and np.all(modes == STUCK)  # bitwise
    # The payload hangs still too (up to cos(pi/2) = 6e-17 in the rest state's alpha).
    np.testing.assert_allclose(x[:, 6:], np.tile(x0[6:], (len(t), 1)), atol=1e-12)


def launched_against_a_push(velocity: float, push: float):
    """open_loop of the trolley launched toward + at ``velocity`` [m/s] (slipping +) against a
    constant X force ``push`` [N] for 1 s, the hoist holding the payload."""
    payload = [0.25, 0.3, -0.6]
    x0 = rest_state(payload)
    x0[1] = velocity
    forces = PiecewisePolynomial.ZeroOrderHold([0.0, 2.0], np.array([[push, push], [0, 0], [HOLD, HOLD]]))
    return open_loop(forces, payload, 1.0, initial_state=x0, initial_modes=[1, 0, 0])


def test_velocity_reversal_passes_through_stick():
    """Trolley launched toward + against a constant push toward - beyond C_neg: it slows,
    stops (v = 0 exactly at the switch), and slips back; never moves against its mode."""
    t, x, modes, plant = launched_against_a_push(velocity=0.15, push=-1.3 * LAWS.x.dry_neg(0.27))
    sequence = [e[2][0] for e in plant.events]
    assert sequence[0] in (STUCK, SLIP_NEG) and SLIP_NEG in sequence
    assert np.all(modes[:, 0] * x[:, 1] >= 0.0)  # velocity sign always matches the mode
    assert np.all(x[modes[:, 0] == STUCK, 1] == 0.0)
    assert x[-1, 1] < 0  # moving back


def test_velocity_reversal_sticks_when_below_the_bound():
    t, x, modes, plant = launched_against_a_push(velocity=0.05, push=-0.5 * LAWS.x.dry_neg(0.26))
    assert [e[2][0] for e in plant.events] == [STUCK]
    stop = plant.events[0][0]
    after = t > stop
    assert np.all(x[after, 1] == 0.0) and np.ptp(x[after, 0]) == 0.0


def test_resolve_if_inconsistent_after_an_input_jump():
    """The runner's knot check: a stuck axis whose push jumped beyond its bound breaks away
    at once (toward the push); below the bound nothing changes."""
    diagram, plant, ctx, pctx = plant_with_friction_law()
    bound = LAWS.x.dry_neg(0.3)
    diagram.GetInputPort("actuation").FixValue(ctx, [-0.9 * bound, 0.0, HOLD])
    assert not plant.ResolveIfInconsistent(pctx)
    diagram.GetInputPort("actuation").FixValue(ctx, [-1.1 * bound, 0.0, HOLD])
    assert plant.ResolveIfInconsistent(pctx)
    assert list(pctx.get_discrete_state(0).value()) == [SLIP_NEG, STUCK, STUCK]
    assert plant.events[-1][2] == (SLIP_NEG, STUCK, STUCK)
