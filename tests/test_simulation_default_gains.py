"""The default PI gains (``default_gains.py``): the documented pole placement, checked on the
linearization of the real crane dynamics under the real PI block (Drake diagram)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from drake_crane.reference_plant import ReferenceCranePlant
from drake_crane.scenario import load_scenario
from drake_crane.simulation.controller import PIController
from drake_crane.simulation.default_gains import (BANDWIDTH_FACTOR, axis_models, default_gains,
                                                  design_bandwidth)

SCENARIO = load_scenario("three_obstacles")
REST = np.array([0.25, 0.3, 0.45])  # trolley x, y and rope length of the operating point [m]


def linearized_closed_loop(scenario, gains) -> np.ndarray:
    """Eigenvalues of the Jacobian (central differences of the diagram's time derivatives)
    of ReferenceCranePlant (eqs. 1-5) + viscous friction (the less damped direction) + PIController,
    about rest at REST with the holding force as feedforward."""
    crane = scenario.crane
    builder = DiagramBuilder()
    plant = builder.AddSystem(ReferenceCranePlant(crane))
    lower, upper = scenario.limits.force_bounds()
    pi = builder.AddSystem(PIController(gains, lower, upper))
    damping = np.zeros((3, 10))
    f = crane.friction
    damping[0, 1] = min(f.x.viscous_pos, f.x.viscous_neg)
    damping[1, 3] = min(f.y.viscous_pos, f.y.viscous_neg)
    damping[2, 5] = f.hoist.viscous
    viscous = builder.AddSystem(MatrixGain(damping))
    reference = builder.AddSystem(ConstantVectorSource(REST))
    hold = builder.AddSystem(ConstantVectorSource([0.0, 0.0, -crane.mass_payload * crane.gravity]))
    builder.Connect(plant.GetOutputPort("state"), viscous.get_input_port())
    builder.Connect(viscous.get_output_port(), plant.GetInputPort("friction"))
    builder.Connect(plant.GetOutputPort("state"), pi.GetInputPort("state"))
    builder.Connect(reference.get_output_port(), pi.GetInputPort("reference"))
    builder.Connect(hold.get_output_port(), pi.GetInputPort("feedforward"))
    builder.Connect(pi.GetOutputPort("command"), plant.GetInputPort("actuation"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetRestState(plant.GetMyMutableContextFromRoot(context), [REST[0], REST[1], -REST[2]])
    x0 = context.get_continuous_state_vector().CopyToVector()  # rest, integrators at 0

    def xdot(x):
        context.SetContinuousState(x)
        return diagram.EvalTimeDerivatives(context).CopyToVector()

    assert np.allclose(xdot(x0), 0.0, atol=1e-9)  # an equilibrium
    h = 1e-6
    J = np.column_stack([(xdot(x0 + h * e) - xdot(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))])
    return np.linalg.eigvals(J)


def test_rule_values_on_the_shared_crane():
    """omega_d = 3 sqrt(g / 0.15) = 24.26 rad/s; sigma = D / (3 M) per axis."""
    assert design_bandwidth(SCENARIO) == pytest.approx(BANDWIDTH_FACTOR * math.sqrt(9.81 / 0.15))
    models = axis_models(SCENARIO)
    assert models["x"].mass == pytest.approx(1.0 + 1.155 + 2.2) and models["x"].damping == 10.0
    assert models["y"].mass == pytest.approx(0.6 + 1.155) and models["y"].damping == 8.0
    assert models["hoist"].mass == pytest.approx(0.5 + 0.4) and models["hoist"].damping == 6.0
    g = default_gains(SCENARIO)
    assert 2000 < g.x.kp < 3000 and 300 < g.hoist.kp < 1000  # the study's tuned range


def test_linearized_crane_under_default_gains_has_the_designed_poles():
    """The full 13-state linearization (trolleys, hoist, swing, three integrators): for each
    axis a real pole near -D/(3M) and a pair near -D/(3M) +- j omega_d (the swing coupling
    moves them by a few percent of omega_d), all stable. The four swing poles (no swing
    damping in the model) stay marginal: |Re| < 0.01 1/s at the swing frequency."""
    eig = linearized_closed_loop(SCENARIO, default_gains(SCENARIO))
    assert len(eig) == 13
    swing_frequency = math.sqrt(SCENARIO.crane.gravity / REST[2])
    swing = np.abs(np.abs(eig.imag) - swing_frequency) < 0.1 * swing_frequency
    assert np.count_nonzero(swing) == 4 and np.all(np.abs(eig[swing].real) < 0.01)
    eig = eig[~swing]
    assert np.all(eig.real < 0)
    omega = design_bandwidth(SCENARIO)
    for model in axis_models(SCENARIO).values():
        sigma = model.damping / (3 * model.mass)
        for pole in (-sigma, complex(-sigma, omega)):  # measured: within 0.013 and 0.13 1/s
            near = eig[np.argmin(np.abs(eig - pole))]
            assert abs(near.real - pole.real) < 0.02 and abs(near.imag - pole.imag) < 0.01 * omega, (pole, eig)


def test_integral_gain_beyond_routh_limit_is_unstable_in_the_linearization():
    """The check can fail: ki > kp D / M on x makes the linearized loop unstable."""
    g = default_gains(SCENARIO)
    m = axis_models(SCENARIO)["x"]
    bad = replace(g, x=replace(g.x, ki=2.0 * g.x.kp * m.damping / m.mass))
    eig = linearized_closed_loop(SCENARIO, bad)
    assert np.max(eig.real) > 0.1
