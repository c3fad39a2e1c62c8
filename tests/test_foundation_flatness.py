"""Differential flatness: the flat map (payload -> state, forces) against the plant and analysis.

* Open-loop round trip: forces from the flat map (smooth CM friction) drive ``ReferenceCranePlant``
  (same smooth friction computed from the plant's own state) in a Diagram; the simulated
  state follows the planned one. Both rope-reaction forms.
* Rope tension = m_p |q| with q = [x_p'', y_p'', z_p'' + g] (Newton on the payload).
* Rest: forces (0, 0, -m_p g), alpha = pi/2, beta = 0.
* AutoDiffXd through ``flat_map``: same values as floats, gradients = finite differences.
* Time consistency: the map's velocities/accelerations are time derivatives (finite
  differences along a trajectory) of its positions/velocities.
* Property (hypothesis): flat -> state -> flat round trip and forward-dynamics consistency
  (eqs. 1-5 evaluated at the mapped state and forces give back the mapped accelerations).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_crane.dynamics import accelerations
from drake_crane.flatness import flat_map, state_to_flat
from drake_crane.friction import friction_laws
from drake_crane.reference_plant import ReferenceCranePlant

# 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9: 0 -> 1 with derivatives 1..4 zero at both ends.
SMOOTHSTEP9 = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
BUMP = np.polynomial.Polynomial([0, 1]) ** 5 * np.polynomial.Polynomial([1, -1]) ** 5 * 2.0 ** 10


class PolyTrajectory:
    """Payload trajectory start -> goal in T seconds, degree-9 polynomial per axis, at rest
    (derivatives 1..4 zero) outside [0, T]; optional bump amplitudes per axis."""

    def __init__(self, start, goal, T, bump=(0.0, 0.0, 0.0)):
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.T = float(T)
        self.polys = [SMOOTHSTEP9 * (g - a) + BUMP * b + a for a, g, b in zip(self.start, self.goal, bump)]

    def derivatives(self, t: float) -> np.ndarray:
        """(3, 5) array: axis by order 0..4 [m, m/s, ...]."""
        out = np.zeros((3, 5))
        s = min(max(t / self.T, 0.0), 1.0)
        for i, p in enumerate(self.polys):
            out[i, 0] = p(s)
            if 0.0 < t < self.T:
                for k in range(1, 5):
                    out[i, k] = p.deriv(k)(s) / self.T ** k
        return out


class OpenLoopFeed(LeafSystem):
    """Outputs the flat-map forces at time t, and the smooth friction of the plant's state."""

    def __init__(self, crane, laws, trajectory, exact, v_eps):
        super().__init__()
        self.crane, self.laws, self.trajectory = crane, laws, trajectory
        self.exact, self.v_eps = exact, v_eps
        self.state = self.DeclareVectorInputPort("state", 10)
        self.DeclareVectorOutputPort("actuation", 3, self._actuation,
                                     prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("friction", 3, self._friction,
                                     prerequisites_of_calc={self.state.ticket()})

    def planned(self, t):
        return flat_map(self.crane, self.laws, self.trajectory.derivatives(t), smooth=True,
                        v_eps=self.v_eps, exact_rope_reaction=self.exact)

    def _actuation(self, context, output):
        output.SetFromVector(self.planned(context.get_time()).forces)

    def _friction(self, context, output):
        s = self.state.Eval(context)
        output.SetFromVector(np.array(self.laws.forces(*s[:6], smooth=True, v_eps=self.v_eps), float))


def simulate_open_loop(scenario, trajectory, *, plan_exact, plant_exact, duration=2.0,
                       accuracy=1e-8, v_eps=2e-3):
    """Max |state - planned state| over [0, duration] sampled every 10 ms."""
    laws = friction_laws(scenario, "CM")
    builder = DiagramBuilder()
    plant = builder.AddSystem(ReferenceCranePlant(scenario.crane, exact_rope_reaction=plant_exact))
    feed = builder.AddSystem(OpenLoopFeed(scenario.crane, laws, trajectory, plan_exact, v_eps))
    builder.Connect(plant.get_output_port(0), feed.get_input_port(0))
    builder.Connect(feed.get_output_port(0), plant.get_actuation_input_port())
    builder.Connect(feed.get_output_port(1), plant.get_friction_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    plant_context.SetContinuousState(feed.planned(0.0).state)
    ResetIntegratorFromFlags(simulator, "runge_kutta3", 0.01)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()
    worst = 0.0
    for t in np.linspace(0.0, duration, 201)[1:]:
        simulator.AdvanceTo(t)
        x = plant_context.get_continuous_state_vector().CopyToVector()
        worst = max(worst, float(np.max(np.abs(x - feed.planned(t).state))))
    return worst


ROUND_TRIP = PolyTrajectory([0.05, 0.05, -0.45], [0.45, 0.55, -0.30], T=1.8)


@pytest.mark.parametrize("exact", [False, True], ids=["paper_form", "exact_rope_reaction"])
def test_open_loop_round_trip_follows_the_plan(three_obstacles, exact):
    # RK3 at accuracy 1e-7: ~1 s of wall time, error ~2.5e-7, 400x below the bound
    # (1e-8 gives ~2e-8 in ~2 s; the slow test below runs 1e-10).
    error = simulate_open_loop(three_obstacles, ROUND_TRIP, plan_exact=exact, plant_exact=exact,
                               accuracy=1e-7)
    print(f"open-loop round trip (exact={exact}): max state error {error:.3e}")
    assert error < 1e-4


def test_open_loop_round_trip_detects_a_model_mismatch(three_obstacles):
    """Paper-form forces on the exact plant (J_l = 0.4) visibly drift: the check can fail."""
    error = simulate_open_loop(three_obstacles, ROUND_TRIP, plan_exact=False, plant_exact=True,
                               accuracy=1e-6)
    assert error > 1e-3


def random_jet(rng, n):
    """n random (3, 5) payload jets in the workspace with z'' + g > 0."""
    d = np.zeros((n, 3, 5))
    d[:, 0, 0] = rng.uniform(0.0, 0.5, n)
    d[:, 1, 0] = rng.uniform(0.0, 0.6, n)
    d[:, 2, 0] = rng.uniform(-0.7, -0.15, n)
    d[:, :, 1] = rng.uniform(-1.0, 1.0, (n, 3))
    d[:, :, 2] = rng.uniform(-3.0, 3.0, (n, 3))
    d[:, :, 3] = rng.uniform(-20.0, 20.0, (n, 3))
    d[:, :, 4] = rng.uniform(-100.0, 100.0, (n, 3))
    return d


@pytest.mark.parametrize("exact", [False, True])
def test_tension_is_payload_mass_times_q(three_obstacles, exact):
    crane = three_obstacles.crane
    d = random_jet(np.random.default_rng(5), 500)
    fm = flat_map(crane, friction_laws(three_obstacles, "CM"), d, exact_rope_reaction=exact)
    q = d[:, :, 2] + np.array([0.0, 0.0, crane.gravity])
    np.testing.assert_allclose(fm.tension, crane.mass_payload * np.linalg.norm(q, axis=-1), rtol=1e-12)
    # The rope direction (payload - trolley) / L is -q / |q| (the rope pulls the payload up).
    trolley = np.stack([fm.state[:, 0], fm.state[:, 2], 0 * fm.state[:, 0]], axis=-1)
    rope = (d[:, :, 0] - trolley) / fm.state[:, 4:5]
    np.testing.assert_allclose(rope, -q / np.linalg.norm(q, axis=-1, keepdims=True), atol=1e-12)


@pytest.mark.parametrize("model", ["CM", "SM", "NFM"])
@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("smooth", [False, True])
def test_rest_forces_and_angles(three_obstacles, model, exact, smooth):
    crane = three_obstacles.crane
    d = np.zeros((3, 5))
    d[:, 0] = [0.2, 0.3, -0.5]
    fm = flat_map(crane, friction_laws(three_obstacles, model), d, smooth=smooth, exact_rope_reaction=exact)
    np.testing.assert_allclose(fm.forces, [0.0, 0.0, -crane.mass_payload * crane.gravity], atol=1e-12)
    np.testing.assert_allclose(fm.state, [0.2, 0, 0.3, 0, 0.5, 0, np.pi / 2, 0, 0, 0], atol=1e-12)
    assert fm.tension == pytest.approx(crane.mass_payload * crane.gravity, rel=1e-12)


def _flat_outputs(crane, laws, d, exact):
    fm = flat_map(crane, laws, d, smooth=True, exact_rope_reaction=exact)
    return np.concatenate([fm.state, fm.forces, [fm.tension, fm.x_t_ddot, fm.y_t_ddot,
                                                  fm.L_ddot, fm.alpha_ddot, fm.beta_ddot]])


@pytest.mark.parametrize("exact", [False, True])
def test_flat_map_autodiff_matches_floats_and_finite_differences(three_obstacles, exact):
    crane, laws = three_obstacles.crane, friction_laws(three_obstacles, "CM")
    rng = np.random.default_rng(6)
    for d in random_jet(rng, 5):
        ad = InitializeAutoDiff(d.reshape(-1)).reshape(3, 5)
        assert isinstance(ad[0, 0], AutoDiffXd)
        out_ad = np.array(_flat_outputs(crane, laws, ad, exact), dtype=object)
        out = _flat_outputs(crane, laws, d, exact)
        np.testing.assert_allclose(ExtractValue(out_ad)[:, 0], out, rtol=1e-13, atol=1e-13)
        gradient = ExtractGradient(out_ad)
        fd = np.zeros_like(gradient)
        for k in range(15):
            h = 1e-6 * max(1.0, abs(d.reshape(-1)[k]))
            e = np.zeros(15)
            e[k] = h
            plus = _flat_outputs(crane, laws, (d.reshape(-1) + e).reshape(3, 5), exact)
            minus = _flat_outputs(crane, laws, (d.reshape(-1) - e).reshape(3, 5), exact)
            fd[:, k] = (plus - minus) / (2 * h)
        scale = np.maximum(1.0, np.abs(gradient))
        assert np.max(np.abs(gradient - fd) / scale) < 1e-5


def test_flat_map_is_consistent_in_time(three_obstacles):
    """Velocities and accelerations from the Jets equal finite differences along a trajectory."""
    crane, laws = three_obstacles.crane, friction_laws(three_obstacles, "CM")
    traj = PolyTrajectory([0.05, 0.05, -0.45], [0.45, 0.55, -0.30], T=1.8, bump=(0.05, -0.08, 0.1))
    h = 1e-5
    for t in np.linspace(0.1, 1.7, 9):
        m, p = (flat_map(crane, laws, traj.derivatives(t + s)) for s in (-h, h))
        c = flat_map(crane, laws, traj.derivatives(t))
        positions = c.state[[0, 2, 4, 6, 8]]
        velocities = c.state[[1, 3, 5, 7, 9]]
        acc = np.array([c.x_t_ddot, c.y_t_ddot, c.L_ddot, c.alpha_ddot, c.beta_ddot])
        np.testing.assert_allclose((p.state[[0, 2, 4, 6, 8]] - m.state[[0, 2, 4, 6, 8]]) / (2 * h),
                                   velocities, atol=1e-7)
        np.testing.assert_allclose((p.state[[1, 3, 5, 7, 9]] - m.state[[1, 3, 5, 7, 9]]) / (2 * h),
                                   acc, atol=1e-6)
        assert positions[3] > 0  # alpha in (0, pi)


@st.composite
def smooth_trajectory_points(draw):
    """A random smooth payload trajectory (degree-9 rest-to-rest plus a bump) and a time."""
    def point():
        return [draw(st.floats(0.0, 0.5)), draw(st.floats(0.0, 0.6)), draw(st.floats(-0.7, -0.15))]
    start, goal = point(), point()
    T = draw(st.floats(1.0, 3.0))
    bump = [draw(st.floats(-0.1, 0.1)) for _ in range(3)]
    t = draw(st.floats(0.0, 1.0)) * T
    return PolyTrajectory(start, goal, T, bump).derivatives(t)


@given(d=smooth_trajectory_points(), exact=st.booleans(), model=st.sampled_from(["CM", "SM", "NFM"]))
def test_reverse_map_and_forward_dynamics_round_trip(three_obstacles, d, exact, model):
    crane = three_obstacles.crane
    assume(d[2, 2] + crane.gravity > 1.0)
    laws = friction_laws(three_obstacles, model)
    fm = flat_map(crane, laws, d, smooth=True, exact_rope_reaction=exact)
    acc = np.array([fm.x_t_ddot, fm.y_t_ddot, fm.L_ddot, fm.alpha_ddot, fm.beta_ddot])
    # flat -> state -> flat
    back = state_to_flat(fm.state, acc)
    np.testing.assert_allclose(back, d[:, :3], atol=1e-9)
    # forces -> eqs. (1)-(5) -> the accelerations the flat map planned
    forward = accelerations(crane, fm.state, fm.forces, fm.friction, exact_rope_reaction=exact)
    np.testing.assert_allclose(np.array(forward, float), acc, rtol=1e-9, atol=1e-9)


def test_state_to_flat_without_accelerations_gives_position_and_velocity(three_obstacles):
    crane, laws = three_obstacles.crane, friction_laws(three_obstacles, "CM")
    d = random_jet(np.random.default_rng(7), 50)
    fm = flat_map(crane, laws, d)
    back = state_to_flat(fm.state)
    assert back.shape == (50, 3, 3)
    np.testing.assert_allclose(back[..., :2], d[..., :2], atol=1e-12)


def test_flat_map_hoist_inertia_only_changes_forces_in_exact_form(three_obstacles):
    """Sanity of the option: both forms agree when J_l = 0."""
    crane = dataclasses.replace(three_obstacles.crane, inertia_hoist=0.0)
    laws = friction_laws(three_obstacles, "CM")
    d = random_jet(np.random.default_rng(8), 20)
    a = flat_map(crane, laws, d, exact_rope_reaction=False)
    b = flat_map(crane, laws, d, exact_rope_reaction=True)
    np.testing.assert_allclose(a.forces, b.forces, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("exact", [False, True], ids=["paper_form", "exact_rope_reaction"])
def test_open_loop_round_trip_tight(exact):
    """Slow: accuracy 1e-10, an aggressive hoist-and-swing trajectory on hoist_over."""
    from drake_crane.scenario import load_scenario
    scenario = load_scenario("hoist_over")
    trajectory = PolyTrajectory(scenario.start, scenario.goal, T=1.6, bump=(0.0, 0.05, 0.2))
    error = simulate_open_loop(scenario, trajectory, plan_exact=exact, plant_exact=exact, duration=2.5,
                               accuracy=1e-10)
    print(f"tight open-loop round trip (exact={exact}): max state error {error:.3e}")
    assert error < 1e-7
