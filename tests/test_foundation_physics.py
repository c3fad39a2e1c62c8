"""Physics sanity of ReferenceCranePlant: pendulum period, energy conservation, linearization.

Expected values are analytic: small-swing period 2 pi sqrt(L/g) with the trolley and rope
held (huge inertias), 2 pi / sqrt(g/L (1 + m_p/M)) with a free cart of mass M; the
mechanical energy of the Lagrangian of docs/PAPER_NOTES.md (plus the potential of constant forces) with
friction off; eigenvalues of the linearization at rest.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.primitives import Linearize

from drake_crane.reference_plant import ReferenceCranePlant, ReferenceCranePlant_

HUGE = 1e9  # kg: an inertia that holds its axis still


def make_simulator(crane, exact, state, actuation, accuracy=1e-10):
    plant = ReferenceCranePlant(crane, exact_rope_reaction=exact)
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    plant.get_actuation_input_port().FixValue(context, np.asarray(actuation, float))
    plant.get_friction_input_port().FixValue(context, np.zeros(3))
    context.SetContinuousState(np.asarray(state, float))
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 0.01)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()
    return simulator, context


def measured_period(crane, exact, state, angle_index, offset, duration, dt=1e-3):
    """Period from the zero crossings of state[angle_index] - offset (linear interpolation)."""
    simulator, context = make_simulator(crane, exact, state, [0.0, 0.0, -crane.mass_payload * crane.gravity])
    times = np.arange(0.0, duration, dt)
    values = []
    for t in times:
        simulator.AdvanceTo(t)
        values.append(context.get_continuous_state_vector()[angle_index] - offset)
    values = np.array(values)
    k = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
    crossings = times[k] - values[k] * dt / (values[k + 1] - values[k])
    assert len(crossings) >= 6
    slope = np.polyfit(np.arange(len(crossings)), crossings, 1)[0]  # half periods
    return 2.0 * slope


@pytest.mark.parametrize("direction", ["alpha (swing along y)", "beta (swing along x)"])
@pytest.mark.parametrize("exact", [False, True])
def test_small_swing_period_with_trolley_and_rope_held(three_obstacles, direction, exact):
    crane = dataclasses.replace(three_obstacles.crane, inertia_x=HUGE, inertia_y=HUGE, inertia_hoist=HUGE)
    L, theta0 = 0.45, 0.01
    state = np.array([0.2, 0.0, 0.3, 0.0, L, 0.0, np.pi / 2, 0.0, 0.0, 0.0])
    index = 6 if direction.startswith("alpha") else 8
    state[index] += theta0
    expected = 2 * np.pi * np.sqrt(L / crane.gravity) * (1 + theta0 ** 2 / 16)  # amplitude correction
    period = measured_period(crane, exact, state, index, state[index] - theta0, duration=4.5 * expected)
    error = abs(period - expected) / expected
    print(f"pendulum period {direction}: {period:.9f} s vs {expected:.9f} s, rel. error {error:.2e}")
    assert error < 1e-6


@pytest.mark.parametrize("direction", ["alpha", "beta"])
def test_small_swing_period_with_free_cart(three_obstacles, direction):
    """Trolley free (friction off), rope held: omega^2 = g/L (1 + m_p / M) with M = M_y or M_x."""
    crane = dataclasses.replace(three_obstacles.crane, inertia_hoist=HUGE)
    L, theta0 = 0.45, 0.005
    state = np.array([0.2, 0.0, 0.3, 0.0, L, 0.0, np.pi / 2, 0.0, 0.0, 0.0])
    index, M = (6, crane.mass_y) if direction == "alpha" else (8, crane.mass_x)
    state[index] += theta0
    expected = 2 * np.pi / np.sqrt(crane.gravity / L * (1 + crane.mass_payload / M))
    period = measured_period(crane, True, state, index, state[index] - theta0, duration=4.5 * expected)
    error = abs(period - expected) / expected
    print(f"free-cart period {direction}: {period:.9f} s vs {expected:.9f} s, rel. error {error:.2e}")
    assert error < 2e-5


def mechanical_energy(crane, s, F):
    """Kinetic + gravity energy (docs/PAPER_NOTES.md's Lagrangian) minus the work potential of constant F."""
    x, xd, y, yd, L, Ld, a, ad, b, bd = s
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    v_p = np.array([xd + Ld * sa * sb + L * ca * ad * sb + L * sa * cb * bd,
                    yd + Ld * ca - L * sa * ad,
                    -(Ld * sa * cb + L * ca * ad * cb - L * sa * sb * bd)])
    kinetic = 0.5 * ((crane.mass_rail + crane.mass_trolley + crane.inertia_x) * xd ** 2
                     + (crane.mass_trolley + crane.inertia_y) * yd ** 2 + crane.inertia_hoist * Ld ** 2
                     + crane.mass_payload * v_p @ v_p)
    potential = crane.mass_payload * crane.gravity * (-L * sa * cb)
    return kinetic + potential - F[0] * x - F[1] * y - F[2] * L


def energy_drift(crane, exact, duration=5.0):
    F = np.array([0.4, -0.3, -crane.mass_payload * crane.gravity])
    s0 = np.array([0.1, 0.2, 0.3, -0.1, 0.45, 0.05, np.pi / 2 + 0.3, 0.5, 0.2, -0.4])
    simulator, context = make_simulator(crane, exact, s0, F, accuracy=1e-9)
    E0 = mechanical_energy(crane, s0, F)
    drift = 0.0
    for t in np.linspace(0.0, duration, 251)[1:]:
        simulator.AdvanceTo(t)
        drift = max(drift, abs(mechanical_energy(crane, context.get_continuous_state_vector().CopyToVector(), F) - E0))
    return drift


@pytest.mark.parametrize("case", ["paper form, J_l = 0", "exact form, J_l = 0.4", "exact form, J_l = 0"])
def test_energy_is_conserved_without_friction(three_obstacles, case):
    crane = three_obstacles.crane
    if "J_l = 0" in case and "0.4" not in case:
        crane = dataclasses.replace(crane, inertia_hoist=0.0)
    drift = energy_drift(crane, exact=case.startswith("exact"))
    print(f"energy drift over 5 s ({case}): {drift:.2e} J")
    assert drift < 1e-7


def test_paper_form_with_hoist_inertia_is_not_conservative(three_obstacles):
    """The energy check can fail: the 'modelling simplification' of docs/PAPER_NOTES.md shows up as drift."""
    assert three_obstacles.crane.inertia_hoist > 0
    assert energy_drift(three_obstacles.crane, exact=False) > 1e-4


def linearized_eigenvalues(crane, exact, L):
    plant = ReferenceCranePlant(crane, exact_rope_reaction=exact)
    context = plant.CreateDefaultContext()
    plant.SetRestState(context, [0.2, 0.3, -L])
    plant.get_actuation_input_port().FixValue(context, [0.0, 0.0, -crane.mass_payload * crane.gravity])
    plant.get_friction_input_port().FixValue(context, np.zeros(3))
    linear = Linearize(plant, context, input_port_index=plant.get_actuation_input_port().get_index(),
                       output_port_index=plant.get_output_port(0).get_index())
    return linear


@pytest.mark.parametrize("exact", [False, True])
def test_linearization_at_rest(three_obstacles, exact):
    crane, L = three_obstacles.crane, 0.45
    linear = linearized_eigenvalues(crane, exact, L)
    A, B = linear.A(), linear.B()
    # Angle block with the trolley held (the rows/columns of alpha, alpha', beta, beta' of a
    # plant whose trolley cannot move): the pendulum, eigenvalues +-i sqrt(g/L) twice.
    held = dataclasses.replace(crane, inertia_x=HUGE, inertia_y=HUGE, inertia_hoist=HUGE)
    A_held = linearized_eigenvalues(held, exact, L).A()
    angles = np.ix_([6, 7, 8, 9], [6, 7, 8, 9])
    eig = np.linalg.eigvals(A_held[angles])
    omega = np.sqrt(crane.gravity / L)
    np.testing.assert_allclose(np.sort(eig.imag), [-omega, -omega, omega, omega], rtol=1e-7)
    np.testing.assert_allclose(eig.real, 0.0, atol=1e-9)
    # Full plant: trolley-payload normal modes omega^2 = g/L (1 + m_p/M) for M = M_x, M_y,
    # and six zero eigenvalues (free translations x, y and the rope length L).
    eig = np.linalg.eigvals(A)
    omegas = np.sort(np.abs(eig.imag))
    w_x = np.sqrt(crane.gravity / L * (1 + crane.mass_payload / crane.mass_x))
    w_y = np.sqrt(crane.gravity / L * (1 + crane.mass_payload / crane.mass_y))
    np.testing.assert_allclose(omegas[-4:], np.sort([w_x, w_x, w_y, w_y]), rtol=1e-9)
    np.testing.assert_allclose(np.abs(eig)[np.argsort(np.abs(eig))][:6], 0.0, atol=1e-7)
    # Inputs: F_x accelerates the trolley by 1/M_x and swings beta by -1/(M_x L); F_l moves L.
    np.testing.assert_allclose(B[1, 0], 1 / crane.mass_x, rtol=1e-12)
    np.testing.assert_allclose(B[9, 0], -1 / (crane.mass_x * L), rtol=1e-12)
    np.testing.assert_allclose(B[3, 1], 1 / crane.mass_y, rtol=1e-12)
    np.testing.assert_allclose(B[7, 1], 1 / (crane.mass_y * L), rtol=1e-12)
    np.testing.assert_allclose(B[5, 2], 1 / (crane.mass_payload + crane.inertia_hoist), rtol=1e-12)


def test_plant_scalar_conversion_and_symbolic_dynamics(three_obstacles):
    """The AutoDiff and symbolic plants give the float plant's derivatives."""
    from pydrake.autodiffutils import AutoDiffXd
    from pydrake.symbolic import Expression
    plant = ReferenceCranePlant(three_obstacles.crane, exact_rope_reaction=True)
    state = np.array([0.1, 0.2, 0.3, -0.1, 0.45, 0.05, 1.8, 0.5, 0.2, -0.4])
    u, f = np.array([1.0, -0.5, -4.0]), np.array([0.3, -0.2, 0.1])
    reference = None
    for system in (plant, plant.ToAutoDiffXd(), plant.ToSymbolic()):
        context = system.CreateDefaultContext()
        context.SetContinuousState(state)
        system.get_input_port(0).FixValue(context, u)
        system.get_input_port(1).FixValue(context, f)
        xdot = system.EvalTimeDerivatives(context).CopyToVector()
        if isinstance(xdot[0], AutoDiffXd):
            xdot = np.array([v.value() for v in xdot])
        elif isinstance(xdot[0], Expression):
            xdot = np.array([v.Evaluate() for v in xdot])
        if reference is None:
            reference = xdot
        np.testing.assert_allclose(xdot, reference, rtol=1e-14)
    assert ReferenceCranePlant_[float] is ReferenceCranePlant


def test_plant_ports_and_rest_state(three_obstacles):
    plant = ReferenceCranePlant(three_obstacles.crane, initial_payload=(0.05, 0.05, -0.45))
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(),
                                  [0.05, 0, 0.05, 0, 0.45, 0, np.pi / 2, 0, 0, 0])
    assert not plant.HasAnyDirectFeedthrough()  # outputs depend on the state only: no algebraic loops
    plant.SetRestState(context, [0.3, 0.2, -0.6])
    np.testing.assert_allclose(plant.GetOutputPort("payload_position").Eval(context), [0.3, 0.2, -0.6], atol=1e-15)
    state = np.array([0.1, 0.2, 0.3, -0.1, 0.45, 0.05, 1.8, 0.5, 0.2, -0.4])
    context.SetContinuousState(state)
    np.testing.assert_array_equal(plant.GetOutputPort("state").Eval(context), state)
    L, a, b = 0.45, 1.8, 0.2
    np.testing.assert_allclose(plant.GetOutputPort("payload_position").Eval(context),
                               [0.1 + L * np.sin(a) * np.sin(b), 0.3 + L * np.cos(a), -L * np.sin(a) * np.cos(b)],
                               atol=1e-15)
    # At rest with F = (0, 0, -m_p g) and no friction the plant is in equilibrium.
    plant.SetRestState(context, [0.3, 0.2, -0.6])
    plant.get_actuation_input_port().FixValue(context, [0, 0, -three_obstacles.crane.mass_payload * three_obstacles.crane.gravity])
    plant.get_friction_input_port().FixValue(context, np.zeros(3))
    np.testing.assert_allclose(plant.EvalTimeDerivatives(context).CopyToVector(), 0.0, atol=1e-13)  # cos(pi/2) ~ 6e-17
