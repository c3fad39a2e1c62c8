"""ReferenceCranePlant against an independent oracle: a Drake MultibodyPlant of the same crane.

The MultibodyPlant is built here from the geometry only (docs/PAPER_NOTES.md, "Geometry and signs"):
prismatic x (rail, m_r) -> prismatic y (trolley, m_t) -> revolute beta -> revolute alpha
-> prismatic L -> point-mass payload m_p; J_x, J_y, J_l enter as reflected rotor inertia of
the three actuators. Its generalized coordinates are exactly (x_t, y_t, alpha, beta, L):

* the rope direction is u = R_y(-beta) R_x(-alpha) e_y = [sa sb, ca, -sa cb], so beta is
  the outer gimbal (axis -y of the trolley) and alpha the inner one (axis -x of the beta
  link); the rope joint translates along +y of the alpha link;
* this is checked numerically below (payload position against the formula).

Forward dynamics of the oracle: v' = M^-1 (B (F - f) + tau_g - C v).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint, SpatialInertia, UnitInertia

from drake_crane.friction import friction_laws
from drake_crane.reference_plant import ReferenceCranePlant


class CraneMBP:
    """The crane as a MultibodyPlant; coordinates mapped to (x_t, y_t, L, alpha, beta)."""

    def __init__(self, crane):
        c = crane
        plant = MultibodyPlant(0.0)

        def body(name, mass):
            return plant.AddRigidBody(name, SpatialInertia(mass, [0.0, 0.0, 0.0], UnitInertia(0.0, 0.0, 0.0)))

        rail = body("rail", c.mass_rail)
        trolley = body("trolley", c.mass_trolley)
        beta_link = body("beta_link", 0.0)
        alpha_link = body("alpha_link", 0.0)
        self.payload = body("payload", c.mass_payload)
        jx = plant.AddJoint(PrismaticJoint("x_t", plant.world_frame(), rail.body_frame(), [1.0, 0.0, 0.0]))
        jy = plant.AddJoint(PrismaticJoint("y_t", rail.body_frame(), trolley.body_frame(), [0.0, 1.0, 0.0]))
        jb = plant.AddJoint(RevoluteJoint("beta", trolley.body_frame(), beta_link.body_frame(), [0.0, -1.0, 0.0]))
        ja = plant.AddJoint(RevoluteJoint("alpha", beta_link.body_frame(), alpha_link.body_frame(), [-1.0, 0.0, 0.0]))
        jl = plant.AddJoint(PrismaticJoint("L", alpha_link.body_frame(), self.payload.body_frame(), [0.0, 1.0, 0.0]))
        for joint, inertia in ((jx, c.inertia_x), (jy, c.inertia_y), (jl, c.inertia_hoist)):
            actuator = plant.AddJointActuator(joint.name(), joint)
            actuator.set_default_gear_ratio(1.0)
            actuator.set_default_rotor_inertia(inertia)
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -c.gravity])
        plant.Finalize()
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        # index of (x_t, y_t, L, alpha, beta) in the MBP's q (all joints are 1-dof, q = v).
        self.index = [j.position_start() for j in (jx, jy, jl, ja, jb)]
        self.B = plant.MakeActuationMatrix()  # actuators in order (x, y, L)

    def set_state(self, state):
        q = np.zeros(5)
        v = np.zeros(5)
        for k, i in enumerate(self.index):
            q[i] = state[2 * k]
            v[i] = state[2 * k + 1]
        self.plant.SetPositions(self.context, q)
        self.plant.SetVelocities(self.context, v)

    def accelerations(self, state, actuation, friction):
        """(x_t'', y_t'', L'', alpha'', beta'') from M^-1 (tau + tau_g - C)."""
        self.set_state(state)
        M = self.plant.CalcMassMatrix(self.context)
        C = self.plant.CalcBiasTerm(self.context)
        tau_g = self.plant.CalcGravityGeneralizedForces(self.context)
        tau = self.B @ (np.asarray(actuation) - np.asarray(friction))
        vdot = np.linalg.solve(M, tau + tau_g - C)
        return vdot[self.index]

    def payload_position(self, state):
        self.set_state(state)
        return self.plant.EvalBodyPoseInWorld(self.context, self.payload).translation()


def plant_accelerations(plant, context, state, actuation, friction):
    """(x_t'', y_t'', L'', alpha'', beta'') of ReferenceCranePlant, evaluated through its context."""
    context.SetContinuousState(state)
    plant.get_actuation_input_port().FixValue(context, np.asarray(actuation, float))
    plant.get_friction_input_port().FixValue(context, np.asarray(friction, float))
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    return xdot[[1, 3, 5, 7, 9]], xdot[[0, 2, 4, 6, 8]]


def random_states(rng, n):
    """Generic states: trolley in its travel, L in range, alpha away from the gimbal lock."""
    s = np.empty((n, 10))
    s[:, 0] = rng.uniform(0.0, 0.5, n)
    s[:, 2] = rng.uniform(0.0, 0.6, n)
    s[:, 4] = rng.uniform(0.15, 0.7, n)
    s[:, 6] = rng.uniform(0.3, np.pi - 0.3, n)
    s[:, 8] = rng.uniform(-1.2, 1.2, n)
    s[:, [1, 3, 5, 7, 9]] = rng.uniform(-1.5, 1.5, (n, 5))
    return s


def random_crane(rng, base, hoist_inertia=None):
    c = dataclasses.replace(
        base, mass_rail=rng.uniform(0.5, 5.0), mass_trolley=rng.uniform(0.3, 3.0),
        mass_payload=rng.uniform(0.1, 2.0), inertia_x=rng.uniform(0.0, 2.0),
        inertia_y=rng.uniform(0.0, 2.0), gravity=rng.uniform(9.0, 10.0))
    return dataclasses.replace(c, inertia_hoist=rng.uniform(0.05, 1.5) if hoist_inertia is None else hoist_inertia)


def _compare(crane, laws, exact, rng, n=60):
    """Max |ReferenceCranePlant - MBP| acceleration over n random states/forces, and max scale.

    Friction enters both as generalized forces subtracted on the actuated joints; its
    values come from the CM laws at each random state (any values would do).
    """
    oracle = CraneMBP(crane)
    plant = ReferenceCranePlant(crane, exact_rope_reaction=exact)
    context = plant.CreateDefaultContext()
    worst, scale = 0.0, 0.0
    for state in random_states(rng, n):
        actuation = rng.uniform([-8, -5, -7.5], [8, 5, 0.0])
        friction = np.array(laws.forces(*state[:6]), float)
        acc, velocities = plant_accelerations(plant, context, state, actuation, friction)
        np.testing.assert_array_equal(velocities, state[[1, 3, 5, 7, 9]])
        ref = oracle.accelerations(state, actuation, friction)
        worst = max(worst, float(np.max(np.abs(acc - ref))))
        scale = max(scale, float(np.max(np.abs(ref))))
    return worst, scale


def test_oracle_coordinates_are_the_papers(three_obstacles):
    """The MBP's generalized coordinates reproduce the payload formula of docs/PAPER_NOTES.md."""
    oracle = CraneMBP(three_obstacles.crane)
    rng = np.random.default_rng(1)
    for s in random_states(rng, 50):
        x_t, y_t, L, a, b = s[0], s[2], s[4], s[6], s[8]
        expected = [x_t + L * np.sin(a) * np.sin(b), y_t + L * np.cos(a), -L * np.sin(a) * np.cos(b)]
        np.testing.assert_allclose(oracle.payload_position(s), expected, atol=1e-13)
    rest = np.array([0.1, 0, 0.2, 0, 0.45, 0, np.pi / 2, 0, 0, 0])
    np.testing.assert_allclose(oracle.payload_position(rest), [0.1, 0.2, -0.45], atol=1e-14)


def test_exact_rope_reaction_matches_multibody_plant(three_obstacles):
    rng = np.random.default_rng(2)
    laws = friction_laws(three_obstacles, "CM")
    worst_all = 0.0
    cranes = [three_obstacles.crane] + [random_crane(rng, three_obstacles.crane) for _ in range(4)]
    for crane in cranes:
        worst, scale = _compare(crane, laws, exact=True, rng=rng)
        assert scale > 1.0  # the states are not trivial
        worst_all = max(worst_all, worst)
    print(f"max |a_ReferenceCranePlant(exact) - a_MBP| = {worst_all:.3e}")
    assert worst_all < 1e-9


def test_paper_form_matches_multibody_plant_without_hoist_inertia(three_obstacles):
    rng = np.random.default_rng(3)
    laws = friction_laws(three_obstacles, "CM")
    worst_all = 0.0
    for _ in range(4):
        crane = random_crane(rng, three_obstacles.crane, hoist_inertia=0.0)
        for exact in (False, True):
            worst, _ = _compare(crane, laws, exact=exact, rng=rng, n=40)
            worst_all = max(worst_all, worst)
    print(f"max |a_ReferenceCranePlant(J_l=0) - a_MBP| = {worst_all:.3e}")
    assert worst_all < 1e-9


def test_paper_form_differs_from_multibody_plant_with_hoist_inertia(three_obstacles):
    """The comparison can fail: the paper's eqs. (1)-(2) drop J_l L'' from the rope reaction."""
    worst, scale = _compare(three_obstacles.crane, friction_laws(three_obstacles, "CM"), exact=False, rng=np.random.default_rng(4), n=30)
    assert three_obstacles.crane.inertia_hoist > 0
    assert worst > 1e-3 * scale
