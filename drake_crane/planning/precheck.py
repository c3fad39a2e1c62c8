"""Cheap feasibility pre-check of the NLP, before the initial guess and the solver.

The start and goal knots are fixed by the boundary conditions (rest at start and goal, zero
snap in the last interval), so the path rows there are known before any optimization. If one
of them violates its bounds the NLP is infeasible whatever the solver does; IPOPT would only
find that out after minutes ("Local infeasibility"). The typical case is an actuator force
range with no room for the dry friction at rest: the force rows use a conservative friction
sign near zero speed (see :class:`~drake_crane.planning.evaluator.PathEvaluator`), so at
rest each axis needs its holding force plus and minus the dry friction inside its limits.

With a dry-friction uncertainty P (robust plans) one more certificate is checked: a trolley
whose real friction is higher than planned may stick anywhere on its way, and must then be
able to break away again, so for x and y every position between the start and the goal
needs (1 + P) C(q) in the direction of travel inside the force limit
(:func:`check_band_feasibility`). The rows at the start and goal knots already use the
band's worst case (the evaluator's ``dry_factors``).

A plan from a measured crane state (:mod:`.start_state`) is checked first for a start from
which no safe plan exists (:func:`check_start_state`): a rope that does not hang, limits
already exceeded, an obstacle within the margin, or a speed the crane cannot stop from
before the end of its travel or before an obstacle it is heading into. A replan may start
within the margin, or heading into it (``within_margin``): only a rope inside an obstacle, or
one that runs into the obstacle itself whatever the forces do, is refused then.
"""

from __future__ import annotations

import numpy as np

from ..errors import PlanningFailed
from ..flatness import state_to_flat
from ..friction import DEFAULT_V_EPS, FrictionLaws
from ..scenario import Scenario
from ..shapes import point_distance, segment_distance
from ..shapes.broad import lower_bounds
from .evaluator import PathEvaluator, PathSpec
from .start_state import StartState

MAX_FRICTION_UNCERTAINTY = 1.5  # the largest band P accepted (exclusive), as the simulator's sweep

_OUTPUTS = {0: ("force_x", "upper"), 1: ("force_y", "upper"), 2: ("force_hoist", "upper"),
            3: ("force_x", "lower"), 4: ("force_y", "lower"), 5: ("force_hoist", "lower"),
            6: ("trolley_x", None), 7: ("trolley_y", None), 8: ("rope_length", None),
            9: ("z_acc_plus_g", "lower")}


def boundary_violations(evaluator: PathEvaluator, tol: float = 1e-6) -> list[str]:
    """Descriptions of the path rows violated at rest at the goal or the start (empty: no
    certificate)."""
    s = evaluator.scenario
    Y = np.zeros((2, 3, 4))
    Y[0, :, 0] = s.goal
    Y[1, :, 0] = s.start
    rows, _ = evaluator.evaluate(Y, np.zeros((2, 3)), np.ones(2), s.planner.dt, jacobian=False)
    lo, hi = evaluator.lower, evaluator.upper
    bad = (rows < lo - tol) | (rows > hi + tol)
    out: list[str] = []
    seen = set()
    ranged = evaluator.spec.payload_mass is not None
    for k, r in zip(*np.nonzero(bad)):
        o, mi = int(evaluator.row_output[r]), int(evaluator.row_mass[r])
        if (o, mi) in seen:
            continue
        seen.add((o, mi))
        where, point = ("goal", s.goal) if k == 0 else ("start", s.start)
        rows_k = rows[k]
        name, side = _OUTPUTS.get(o, (f"clearance row {o - 10}", None))
        bound = hi[r] if rows_k[r] > hi[r] else lo[r]
        if o < 6:
            what = ("pushing against the dry friction in the + direction" if side == "upper"
                    else "pushing against the dry friction in the - direction")
            band = evaluator.spec.friction_uncertainty
            band = f" with the dry friction up to {band:.0%} above the model's" if band > 0 else ""
            mass = evaluator.masses[mi]
            end = ("" if not ranged else
                   f" at the {'lower' if mi == 0 and len(evaluator.masses) > 1 else 'upper'} end of the "
                   f"payload-mass range, {mass:g} kg (holding it takes {-mass * s.crane.gravity:+.4g} N),")
            if ranged and len(evaluator.masses) == 1:
                end = f" at the payload mass {mass:g} kg (holding it takes {-mass * s.crane.gravity:+.4g} N),"
            out.append(f"{name} ({side} limit){end} at rest at the {where} {list(point)}, breaking away "
                       f"({what}){band} needs {rows_k[r]:+.4g} N but the planner's bound is {bound:+.4g} N "
                       f"(limits.{name} = {getattr(s.limits, name)}, less a {evaluator.spec.force_backoff:g} N "
                       f"back-off)")
        else:
            out.append(f"{name}: {rows_k[r]:+.4g} at rest at the {where}, bound {bound:+.4g}")
    return out


def band_violations(scenario: Scenario, laws: FrictionLaws, spec: PathSpec,
                    samples: int = 401) -> list[str]:
    """Descriptions of the trolley axes on which the dry-friction band leaves no force to break
    away somewhere between the start and the goal (empty: none)."""
    P = float(spec.friction_uncertainty)
    if P <= 0:
        return []
    lim = scenario.limits
    out = []
    for a, (name, law, force) in enumerate(zip("xy", laws.axes[:2], (lim.force_x, lim.force_y))):
        q0, q1 = float(scenario.start[a]), float(scenario.goal[a])  # trolley at rest = payload x, y
        if q0 == q1:
            continue
        q = np.linspace(q0, q1, samples)
        c_pos, c_neg = law.dry_bounds(q)
        moving_pos = q1 > q0
        dry = np.asarray(c_pos if moving_pos else c_neg, dtype=float)
        available = (force[1] if moving_pos else -force[0]) - spec.force_backoff
        i = int(np.argmax(dry))
        need = (1.0 + P) * dry[i]
        if need > available:
            largest = max(0.0, available / dry[i] - 1.0) if dry[i] > 0 else float("inf")
            sign = "+" if moving_pos else "-"
            out.append(f"{name} axis: at {name}_t = {q[i]:.3f} m (on the way from {q0:g} to {q1:g} m, moving {sign}), "
                       f"breaking away against the band's worst dry friction needs (1 + {P:g}) x {dry[i]:.3f} = "
                       f"{need:.2f} N but force_{name} allows {available:.3f} N in that direction "
                       f"(limits.force_{name} = {list(force)}, less a {spec.force_backoff:g} N back-off); "
                       f"the largest friction uncertainty this crane carries there is {largest:.3f}")
    return out


def check_band_feasibility(scenario: Scenario, laws: FrictionLaws, spec: PathSpec) -> None:
    """Raise :class:`PlanningFailed` if the friction band leaves no force to break away on the way."""
    problems = band_violations(scenario, laws, spec)
    if problems:
        raise PlanningFailed(
            f"friction uncertainty {spec.friction_uncertainty:g} is infeasible, found before optimization "
            "(solver status: not started): a trolley that sticks on its way must be able to break "
            "away against any dry friction of the band, and " + "; ".join(problems)
            + "; lower --friction-uncertainty or widen the force limits")


def check_boundary_feasibility(evaluator: PathEvaluator) -> None:
    """Raise :class:`PlanningFailed` if the NLP is infeasible at its fixed start or goal knot."""
    problems = boundary_violations(evaluator)
    if problems:
        raise PlanningFailed(
            "infeasible limits, found before optimization (solver status: not started): the "
            "planner's constraints are violated at the fixed start or goal knot, so no trajectory can "
            "satisfy them; widen the limits" + (" or narrow --payload-mass" if evaluator.spec.payload_mass else "")
            + ". Violated: " + "; ".join(problems))


def check_feasibility(scenario: Scenario, laws: FrictionLaws, spec: PathSpec,
                      v_eps: float = DEFAULT_V_EPS) -> None:
    """Both certificates, as :func:`~drake_crane.planning.plan_trajectory` runs them before its
    guess: the friction band on the way, then the fixed start and goal knots."""
    check_band_feasibility(scenario, laws, spec)
    check_boundary_feasibility(PathEvaluator(scenario, laws, v_eps, spec))


# The stopping bound of :func:`start_state_violations` allows this many times the decelerating
# force the momentum argument gives (it neglects the rope's swing and the viscous friction's
# growth with a faster trolley): it only rejects states that are far out of reach.
STOPPING_SLACK = 1.0


def _deceleration(scenario: Scenario, laws: FrictionLaws, state: np.ndarray, a: int) -> float:
    """The largest acceleration [m/s^2] of the centre of mass of trolley and payload along the
    horizontal axis ``a`` (0: x, 1: y): (m + m_p) X'' = F - f with |F - f| <= F_max + C_max + D |v|,
    times :data:`STOPPING_SLACK`."""
    crane, lim = scenario.crane, scenario.limits
    mass, travel, force = ((crane.mass_x, lim.trolley_x, lim.force_x), (crane.mass_y, lim.trolley_y, lim.force_y))[a]
    payload = state_to_flat(state)
    law = laws.axes[a]
    grid = np.linspace(*travel, 201)
    dry = float(max(np.max(law.dry_bounds(grid)[0]), np.max(law.dry_bounds(grid)[1])))
    viscous = max(law.viscous_pos, law.viscous_neg) * max(abs(state[2 * a + 1]), abs(payload[a, 1]))
    return STOPPING_SLACK * (max(abs(force[0]), abs(force[1])) + dry + viscous) / (mass + crane.mass_payload)


def _stopping_violations(scenario: Scenario, laws: FrictionLaws, state: np.ndarray) -> list[str]:
    """Trolley travel limits the crane cannot stop before, on a simple bound: along each
    horizontal axis the centre of mass X of trolley (effective mass m) and payload moves as
    (m + m_p) X'' = F - f, so with |F - f| <= F_max + C_max + D |v| it travels at least
    V^2 / (2 a_max) before it can turn, and the trolley is within m_p L_max / (m + m_p) of it."""
    crane, lim = scenario.crane, scenario.limits
    payload = state_to_flat(state)
    L_max = lim.rope_length[1]
    out = []
    for a, (name, mass, travel, force) in enumerate((("x", crane.mass_x, lim.trolley_x, lim.force_x),
                                                     ("y", crane.mass_y, lim.trolley_y, lim.force_y))):
        q, v = state[2 * a], state[2 * a + 1]
        total = mass + crane.mass_payload
        X = (mass * q + crane.mass_payload * payload[a, 0]) / total
        V = (mass * v + crane.mass_payload * payload[a, 1]) / total
        if V == 0.0:
            continue
        a_max = _deceleration(scenario, laws, state, a)
        reach = X + np.sign(V) * (V * V / (2.0 * a_max) - crane.mass_payload * L_max / total)
        end = travel[1] if V > 0 else travel[0]
        if (reach - end) * np.sign(V) > 0:
            out.append(f"moving at {v:+.3g} m/s (trolley {name}), the crane cannot stop before the end of its "
                       f"travel limits.trolley_{name} = {list(travel)}: its centre of mass needs at least "
                       f"{V * V / (2 * a_max):.3f} m to stop (deceleration at most {a_max:.2f} m/s^2 "
                       f"from force_{name} = {list(force)} and the friction)")
    return out


def _obstacle_stopping_violations(scenario: Scenario, laws: FrictionLaws, state: np.ndarray,
                                  reach: np.ndarray) -> list[str]:
    """Obstacles the payload runs into whatever the forces do, on a simple bound: each axis of
    the payload accelerates at most as much as the crane's centre of mass can (horizontally,
    :func:`_deceleration`; it neglects the swing, as the travel bound) and vertically at most
    as the whole hoist force, its friction and gravity move the payload alone, so at time s it
    is inside the box p + v s +- a s^2 / 2. Once that whole box is inside an obstacle grown by
    its ``reach`` [m] (one per obstacle; convex: its corners are), no plan avoids it. Checked
    on a time grid up to twice the time the slowest axis takes to stop."""
    if not scenario.obstacles:
        return []
    crane, lim = scenario.crane, scenario.limits
    payload = state_to_flat(state)
    p, v = payload[:, 0], payload[:, 1]
    hoist = laws.axes[2]
    viscous = max(hoist.viscous_pos, hoist.viscous_neg)
    dry = float(np.max(np.abs(hoist.dry_bounds(np.linspace(*lim.rope_length, 21)))))
    a_z = (max(abs(f) for f in lim.force_hoist) + dry + viscous * abs(state[5])) / crane.mass_payload
    acc = np.array([_deceleration(scenario, laws, state, 0), _deceleration(scenario, laws, state, 1),
                    a_z + crane.gravity])
    horizon = 2.0 * float(np.max(np.abs(v) / acc))
    if horizon <= 0.0:
        return []
    s = np.linspace(0.0, horizon, 101)[1:, None]
    centre, half = p + v * s, 0.5 * acc * s * s
    signs = np.array([[i >> k & 1 for k in range(3)] for i in range(8)]) * 2.0 - 1.0
    corners = centre[:, None, :] + signs[None] * half[:, None, :]  # (times, 8, 3)
    out = []
    # Only obstacles whose bounds come within ``reach`` of every corner box can trap it.
    near = lower_bounds(scenario.obstacles, corners.min(axis=(0, 1))[None], corners.max(axis=(0, 1))[None]) < reach
    for k, obstacle in enumerate(scenario.obstacles):
        if not near[k]:
            continue
        trapped = np.all(point_distance(obstacle, corners) < reach[k], axis=1)
        if trapped.any():
            when = float(s[np.argmax(trapped), 0])
            speed = float(np.linalg.norm(v))
            out.append(f"moving at {speed:.3g} m/s (payload velocity {[round(float(x), 4) for x in v]} m/s), the "
                       f"payload runs into obstacle {obstacle.name or f'obstacles[{k}]'} within {when:.3f} s "
                       f"whatever the forces do (deceleration at most {acc[0]:.2f}, {acc[1]:.2f} m/s^2 "
                       f"horizontally from force_x, force_y and the friction, {acc[2]:.1f} m/s^2 vertically)")
    return out


# The stopping bound's reach [m] for the obstacle itself: a distance (0 inside) below it is on
# or inside the obstacle.
ON_OBSTACLE = 1e-9


def stopping_reach(scenario: Scenario, laws: FrictionLaws, state: np.ndarray, upto: float,
                   resolution: float = 1e-4) -> np.ndarray:
    """Per obstacle, about the largest reach [m] up to ``upto`` that the stopping bound of
    :func:`_obstacle_stopping_violations` does not trap the crane ``state`` within (bisection
    to ``resolution``): whatever the forces do, its payload comes closer to the obstacle than a
    reach beyond it."""
    state = np.asarray(state, float).reshape(-1)
    n = len(scenario.obstacles)
    out = np.full(n, float(upto))
    for k in range(n):
        reach = np.full(n, ON_OBSTACLE)
        reach[k] = upto
        if not _obstacle_stopping_violations(scenario, laws, state, reach):
            continue
        lo, hi = 0.0, float(upto)
        while hi - lo > resolution:
            reach[k] = 0.5 * (lo + hi)
            lo, hi = (reach[k], hi) if not _obstacle_stopping_violations(scenario, laws, state, reach) else (lo, reach[k])
        out[k] = lo
    return out


def start_clearances(scenario: Scenario, state: np.ndarray) -> np.ndarray:
    """The clearance [m] of the rope segment (trolley -> payload) of the crane ``state`` (10,)
    from each obstacle (exact segment distance; <= 0: inside)."""
    start = StartState.from_state(np.asarray(state, float).reshape(-1), scenario.crane.gravity)
    trolley = np.array([state[0], state[2], 0.0])
    return np.array([float(segment_distance(obstacle, trolley[None], start.position[None])[0][0])
                     for obstacle in scenario.obstacles])


def start_state_violations(scenario: Scenario, laws: FrictionLaws, state: np.ndarray, *,
                           within_margin: bool = False) -> list[str]:
    """Why no safe plan exists from the crane ``state`` (10,) (empty: no certificate found):
    the rope does not hang below the trolley, the trolley or the rope length is outside its
    limits, the rope or payload is inside or within the safety margin of an obstacle, or the
    crane is too fast to stop before the end of its travel (:func:`_stopping_violations`) or
    before an obstacle it is heading into (:func:`_obstacle_stopping_violations`).

    ``within_margin``: a start within the safety margin of an obstacle (but outside it), or one
    that will enter it whatever the forces do, is allowed, for a plan that takes the crane
    back out of the margin (a replan's ramped margin, ``ReplanOptions.margin_ramp``); the
    stopping bound then checks the obstacles themselves instead of the obstacles grown by the
    margin.

    The forces at the first knot are no certificate: with the tension, its rate and the snap
    free there, every force row can be met at t = 0 (the solver then finds out whether the
    first interval can hold them)."""
    state = np.asarray(state, float).reshape(-1)
    try:
        StartState.from_state(state, scenario.crane.gravity)  # a rope that hangs below the trolley
    except ValueError as e:
        return [str(e)]
    lim = scenario.limits
    out = []
    tol = 1e-9
    for name, value, (lo, hi), unit in (("trolley_x", state[0], lim.trolley_x, "m"),
                                        ("trolley_y", state[2], lim.trolley_y, "m"),
                                        ("rope_length", state[4], lim.rope_length, "m")):
        if not lo - tol <= value <= hi + tol:
            out.append(f"{name} = {value:.4f} {unit} is outside limits.{name} = {[lo, hi]}")
    margin = scenario.planner.safety_margin
    clearance_tol = 1e-3  # as the dense re-check's
    clearance = start_clearances(scenario, state)
    reach = np.full(len(clearance), margin - clearance_tol)
    for k, obstacle in enumerate(scenario.obstacles):
        dist = clearance[k]
        if dist < margin - clearance_tol and (dist <= 0.0 or not within_margin):
            where = "inside" if dist <= 0.0 else "within the safety margin of"
            out.append(f"the rope or payload is {where} obstacle {obstacle.name or f'obstacles[{k}]'} "
                       f"(clearance {dist * 1000:.1f} mm, planner.safety_margin {margin * 1000:g} mm)")
        elif within_margin:
            reach[k] = ON_OBSTACLE
    return (out + _stopping_violations(scenario, laws, state)
            + _obstacle_stopping_violations(scenario, laws, state, reach))


def check_start_state(scenario: Scenario, laws: FrictionLaws, state: np.ndarray, source: str = "the start state") -> None:
    """Raise :class:`PlanningFailed` if no safe plan exists from ``state`` (:func:`start_state_violations`)."""
    problems = start_state_violations(scenario, laws, state)
    if problems:
        raise PlanningFailed(f"no safe plan from {source}, found before optimization (solver status: not "
                             "started): " + "; ".join(problems))
