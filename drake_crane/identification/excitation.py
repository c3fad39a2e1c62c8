"""An excitation motion for friction identification (``drake-crane excite``).

The motion is a plan (io.Plan, FORMAT.md) of the payload -- the flat output -- so that the
closed-loop simulator and a real crane's controller can run it like any planned
trajectory: reference positions [x_t, y_t, L] and feedforward forces come from the flat map
with the scenario's own (prior) friction model.

Sequence, from rest at the scenario's start: position the payload at the low end of the x
travel; for each speed (slowest first) one pass + to the high end and one pass - back; the
same for y, then for the hoist (rope length); finally return to the start. Every move is
rest to rest along one axis with a piecewise-constant snap pattern (+s, -s, -s, +s) of
``h`` each to accelerate to the cruise speed V, a cruise, and the mirrored pattern to stop
(peak acceleration V / (2 h)). With the payload at rest at both ends of a move the trolley
stays between them (it leads the payload while accelerating, lags while braking), so the
passes cover the travel minus ``margin`` at each end. ``h >= H_MIN`` keeps the trolley's
velocity from reversing inside a move (the trolley runs L x_p'''/g ahead of the payload).
All knot intervals are multiples of ``KNOT = 40 ms``, so the simulator samples it at a
uniform 10 ms.

Speeds: per axis the top speed V_max follows from the force limits and the scenario's
prior friction: the feedforward of the fastest pass must stay ``force_headroom`` inside
the limits (checked on the whole motion through the flat map: from a cautious first guess
the speeds of an axis are scaled down by 10 % until it does, then up by 8 % while it still
does, at most 8 times). The ``speeds`` passes run at V_max / 2^k (k = speeds-1
.. 0). Obstacles of the scenario are ignored (run it with a clear workspace);
:func:`obstacle_hits` lists the boxes the motion passes through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserInputError
from ..flatness import flat_map
from ..friction import DEFAULT_V_EPS, friction_laws
from ..shapes import point_distance
from ..files import Plan
from ..scenario import Scenario, polynomial

KNOT = 0.04  # knot spacing [s] (a multiple of the simulator's 10 ms sampling)
H_MIN = 0.32  # shortest constant-snap phase [s] (no trolley velocity reversal up to L = 0.8 m)
DWELL = 0.52  # rest between moves [s]
GROW, GROW_STEPS = 1.08, 8  # top speeds are raised by GROW at most GROW_STEPS times while they fit
AXES = ("x", "y", "hoist")
COLUMNS = ("t", "x_t", "y_t", "L", "F_x", "F_y", "F_l")  # the excitation CSV


@dataclass(frozen=True)
class ExcitationSettings:
    """Knobs of the excitation: passes per direction, force headroom [N], peak payload
    acceleration [m/s^2], distance kept from the travel ends [m], slowest allowed speed [m/s]."""

    speeds: int = 3
    force_headroom: float = 0.75
    max_acceleration: float = 0.2
    margin: float = 0.02
    min_speed: float = 0.01


@dataclass(frozen=True)
class Move:
    """One rest-to-rest move of payload coordinate ``axis`` (0 x, 1 y, 2 z) to ``target`` [m]
    at cruise speed ``speed`` [m/s]; ``label`` names the axis whose friction it excites."""

    axis: int
    target: float
    speed: float
    label: str


def _move_snaps(distance: float, speed: float, max_acceleration: float) -> list[tuple[int, float]]:
    """(knot count, snap) phases of a rest-to-rest move over ``distance`` (signed) [m]."""
    sign = 1.0 if distance >= 0 else -1.0
    d = abs(distance)
    h = max(H_MIN, speed / (2.0 * max_acceleration))
    n_h = max(1, int(math.ceil(h / KNOT - 1e-9)))
    h = n_h * KNOT
    # Distance of the two ramps at cruise speed V: 4 h V; the cruise covers the rest.
    cruise_time = max(0.0, d / speed - 4.0 * h)
    n_c = int(round(cruise_time / KNOT))
    V = d / (4.0 * h + n_c * KNOT)  # exact distance with the quantized cruise
    s = sign * V / (2.0 * h ** 3)  # V = 2 s h^3 for the pattern (+s, -s, -s, +s)
    ramp = [(n_h, s), (n_h, -s), (n_h, -s), (n_h, s)]
    brake = [(n, -v) for n, v in ramp]
    return ramp + ([(n_c, 0.0)] if n_c else []) + brake


def _integrate(state: np.ndarray, snap: float, tau: float) -> np.ndarray:
    """Exact quartic step of [p, v, a, j] under constant snap for ``tau`` [s]."""
    p, v, a, j = state
    return np.array([p + tau * (v + tau * (a / 2 + tau * (j / 6 + tau * snap / 24))),
                     v + tau * (a + tau * (j / 2 + tau * snap / 6)),
                     a + tau * (j + tau * snap / 2), j + tau * snap])


def moves_to_plan(scenario: Scenario, start: np.ndarray, moves: list[Move],
                  max_acceleration: float) -> Plan:
    """The plan of ``moves`` from rest at payload position ``start`` (a dwell before each)."""
    flat = [np.zeros((3, 4))]
    flat[0][:, 0] = start
    snaps: list[np.ndarray] = []
    labels: list[str] = []

    def step(axis: int, snap: float, label: str) -> None:
        cur = flat[-1].copy()
        snap3 = np.zeros(3)
        snap3[axis] = snap
        cur[axis] = _integrate(cur[axis], snap, KNOT)
        flat.append(cur)
        snaps.append(snap3)
        labels.append(label)

    for move in moves:
        for _ in range(int(round(DWELL / KNOT))):
            step(move.axis, 0.0, "dwell")
        distance = move.target - flat[-1][move.axis, 0]
        for count, snap in _move_snaps(distance, move.speed, max_acceleration):
            for _ in range(count):
                step(move.axis, snap, move.label)
        flat[-1][move.axis] = [move.target, 0.0, 0.0, 0.0]  # remove round-off at the rest end
    for _ in range(int(round(DWELL / KNOT))):
        step(0, 0.0, "dwell")
    flat_arr = np.stack([f.reshape(12) for f in flat])
    snap_arr = np.stack(snaps)
    t = KNOT * np.arange(len(flat_arr))
    derivatives = np.concatenate([flat_arr.reshape(-1, 3, 4), np.zeros((len(flat_arr), 3, 1))], axis=-1)
    derivatives[:-1, :, 4] = snap_arr
    fm = flat_map(scenario.crane, friction_laws(scenario, "CM"), derivatives, smooth=True,
                  v_eps=DEFAULT_V_EPS)
    return Plan(t=t, flat=flat_arr, snap=snap_arr, states=fm.state, forces=fm.forces, model="CM",
                scenario=scenario.source_text, solve_time=0.0, success=True,
                extras={"excitation": np.array(True), "excitation_labels": np.array(labels),
                        "v_eps": np.array(DEFAULT_V_EPS)})


def _peak_acceleration(speed: float, max_acceleration: float) -> tuple[float, float]:
    """(peak payload acceleration V / (2 h) [m/s^2], ramp phase h [s]) of a move at ``speed``."""
    h = KNOT * math.ceil(max(H_MIN, speed / (2.0 * max_acceleration)) / KNOT - 1e-9)
    return speed / (2.0 * h), h


def _fastest(force_at, budget: float) -> float:
    """Largest speed V in (0, 2] m/s with force_at(V) <= budget (bisection; 0 if none)."""
    if force_at(0.0) > budget:
        return 0.0
    lo, hi = 0.0, 2.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if force_at(mid) <= budget else (lo, mid)
    return lo


def _top_speeds(scenario: Scenario, settings: ExcitationSettings, rope: float) -> np.ndarray:
    """First guess of V_max per axis (x, y, hoist) from the prior friction and force limits [m/s]."""
    c, lim, f = scenario.crane, scenario.limits, scenario.crane.friction
    lower, upper = lim.force_bounds()
    head, a_max = settings.force_headroom, settings.max_acceleration
    out = []
    for i, (name, mass) in enumerate((("x", c.mass_x), ("y", c.mass_y))):
        axis = getattr(f, name)
        lo, hi = (lim.trolley_x, lim.trolley_y)[i]
        grid = np.linspace(lo, hi, 201)
        c_pos = float(np.max(polynomial(np.asarray(axis.dry_pos, float), grid)))
        c_neg = float(np.max(polynomial(np.asarray(axis.dry_neg, float), grid)))

        def inertia(v: float) -> float:
            # The trolley runs L x_p''/g ahead: its acceleration peaks near a (1 + L / (g h^2)).
            a, h = _peak_acceleration(v, a_max)
            return (mass * (1.0 + rope / (c.gravity * h * h)) + c.mass_payload) * a

        v_pos = _fastest(lambda v: c_pos + axis.viscous_pos * v + inertia(v), upper[i] - head)
        v_neg = _fastest(lambda v: c_neg + axis.viscous_neg * v + inertia(v), -lower[i] - head)
        out.append(min(v_pos, v_neg))
    hold = -c.mass_payload * c.gravity

    def hoist(v: float) -> float:
        return f.hoist.dry + f.hoist.viscous * v + (c.mass_payload + c.inertia_hoist) * _peak_acceleration(v, a_max)[0]

    out.append(min(_fastest(hoist, upper[2] - head - hold), _fastest(hoist, hold - lower[2] - head)))
    return np.array(out)


def build_excitation(scenario: Scenario, settings: ExcitationSettings = ExcitationSettings()) -> Plan:
    """The excitation plan for ``scenario`` (see the module docstring).

    Raises :class:`UserInputError` if the force limits leave no room for the slowest speed.
    """
    if settings.speeds < 1:
        raise UserInputError(f"must be at least 1, got {settings.speeds}", field="--speeds")
    lim = scenario.limits
    m = settings.margin
    travel = [lim.trolley_x, lim.trolley_y, lim.rope_length]
    for name, (lo, hi), limit in zip(AXES, travel, ("trolley_x", "trolley_y", "rope_length")):
        if hi - lo <= 4 * m:
            raise UserInputError(f"{name} travel {lo}..{hi} m is too short for an excitation with "
                                 f"{m} m margins", field=f"limits.{limit}")
    start = np.asarray(scenario.start, float)
    rope = -start[2]
    speeds = _top_speeds(scenario, settings, max(rope, lim.rope_length[1]))
    lower, upper = lim.force_bounds()
    def over_limits(plan: Plan) -> np.ndarray:
        """Per axis: does the feedforward come closer than the headroom to a limit?"""
        forces = plan_forces(plan, scenario)
        head = settings.force_headroom - 1e-9
        return ((forces > upper - head) | (forces < lower + head)).any(axis=0)

    for _ in range(40):  # down in 10 % steps until the whole motion fits
        for name, v in zip(AXES, speeds):
            v_slow = v / 2 ** (settings.speeds - 1)
            if v_slow < settings.min_speed:
                raise UserInputError(
                    f"the force limits leave no room to move the {name} axis at {settings.min_speed} m/s "
                    f"with {settings.force_headroom} N headroom against the scenario's friction "
                    f"(top speed {max(v, 0.0):.3g} m/s for {settings.speeds} speeds); lower --speeds or "
                    "--force-headroom", field="limits")
        plan = _plan_for(scenario, settings, start, speeds)
        over = over_limits(plan)
        if not over.any():
            break
        speeds = speeds * np.where(over, 0.9, 1.0)
    else:
        raise UserInputError("could not fit the excitation inside the force limits", field="limits")
    growing = np.ones(3, bool)
    for _ in range(GROW_STEPS):  # then up in GROW steps while it still fits (the first guess is cautious)
        trial = speeds * np.where(growing, GROW, 1.0)
        trial_plan = _plan_for(scenario, settings, start, trial)
        over = over_limits(trial_plan)
        growing &= ~over
        if over.any():
            continue
        speeds, plan = trial, trial_plan
        if not growing.any():
            break
    plan.extras["excitation_top_speeds"] = np.asarray(speeds, float)
    return plan


def _plan_for(scenario: Scenario, settings: ExcitationSettings, start: np.ndarray,
              speeds: np.ndarray) -> Plan:
    lim = scenario.limits
    m = settings.margin
    x_lo, x_hi = lim.trolley_x[0] + m, lim.trolley_x[1] - m
    y_lo, y_hi = lim.trolley_y[0] + m, lim.trolley_y[1] - m
    z_hi, z_lo = -(lim.rope_length[0] + m), -(lim.rope_length[1] - m)  # z = -L
    levels = [2.0 ** -k for k in range(settings.speeds - 1, -1, -1)]  # slowest first
    vx, vy, vl = speeds
    moves = [Move(0, x_lo, vx, "position")]
    for f in levels:
        moves += [Move(0, x_hi, vx * f, "x+"), Move(0, x_lo, vx * f, "x-")]
    moves.append(Move(1, y_lo, vy, "position"))
    for f in levels:
        moves += [Move(1, y_hi, vy * f, "y+"), Move(1, y_lo, vy * f, "y-")]
    moves.append(Move(2, z_hi, vl, "position"))
    for f in levels:  # L increases when z decreases: lowering is the hoist's + direction
        moves += [Move(2, z_lo, vl * f, "hoist+"), Move(2, z_hi, vl * f, "hoist-")]
    moves += [Move(2, float(start[2]), vl, "return"),
              Move(0, float(start[0]), vx, "return"),
              Move(1, float(start[1]), vy, "return")]
    return moves_to_plan(scenario, start, moves, settings.max_acceleration)


def excitation_samples(plan: Plan, scenario: Scenario, period: float = 0.01) -> np.ndarray:
    """The excitation table (M, 7): ``COLUMNS`` = t, reference x_t, y_t, L [m], u_ff [N]."""
    from ..simulation.feedforward import exact_feedforward  # the simulator's own feedforward map

    t = np.arange(0.0, plan.duration + 0.5 * period, period)
    reference, forces = exact_feedforward(plan, scenario.crane, scenario, t)
    return np.column_stack([t, reference, forces])


def plan_forces(plan: Plan, scenario: Scenario) -> np.ndarray:
    """Feedforward forces (M, 3) [N] on both sides of every knot and between them."""
    from ..simulation.feedforward import exact_feedforward

    t = np.concatenate([plan.t[:-1] + 1e-9, plan.t[1:] - 1e-9, 0.5 * (plan.t[:-1] + plan.t[1:])])
    return exact_feedforward(plan, scenario.crane, scenario, t)[1]


def obstacle_hits(plan: Plan, scenario: Scenario) -> list[str]:
    """Names of the scenario's obstacles that the planned payload passes through."""
    t = np.arange(0.0, plan.duration, 0.05)
    payload = plan.derivatives_at(t)[..., 0]
    hits = []
    for i, obstacle in enumerate(scenario.obstacles):
        if np.any(np.asarray(point_distance(obstacle, payload)) <= 0.0):
            hits.append(obstacle.name or f"obstacles[{i}]")
    return hits


def trolley_path(plan: Plan, scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """Planned [x_t, y_t, L] (M, 3) at ``t`` (for checks and figures)."""
    d = plan.derivatives_at(t)
    fm = flat_map(scenario.crane, friction_laws(scenario, "CM"), d, smooth=True)
    return fm.state[..., 0:5:2]


__all__ = ["COLUMNS", "ExcitationSettings", "Move", "build_excitation", "excitation_samples",
           "moves_to_plan", "obstacle_hits", "plan_forces", "trolley_path"]
