"""The feedforward source: a plan's reference [x_t, y_t, L] and feedforward forces u_ff.

Values come from the plan's exact quartic pieces (piecewise-constant snap, FORMAT.md)
through the flat map with the plan's friction model in its smooth form (``v_eps`` from
``plan.extras['v_eps']`` if present, else ``friction.DEFAULT_V_EPS``), i.e. the forces the
planner computed. For speed they are tabulated once: on every knot interval the six
channels are sampled with that interval's own piece at 6 Chebyshev-Lobatto nodes
(endpoints included, so the one-sided values at the knots, where u_ff jumps, are exact)
and interpolated by a degree-5 polynomial; segments are halved until the interpolant
matches the exact map to 1e-9 (m or N) between the nodes (near velocity reversals, where
tanh(v / v_eps) turns within a fraction of a knot interval). The tests check the
reproduction at random times. After the plan's end the source holds the final reference
and the static holding force (the flat map of the final payload position at rest:
[0, 0, -m_p g]). Which knot interval is output is the source's discrete state, switched by
the runner exactly at the knots (see :class:`FeedforwardSource`).
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass
import math
import warnings
from collections import OrderedDict

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPortIndex, LeafSystem
from pydrake.systems.primitives import Demultiplexer, PortSwitch, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ..flatness import FlatMap, crane_with_payload, flat_map
from ..friction import DEFAULT_V_EPS, friction_laws
from ..files import Plan
from ..scenario import Crane, Scenario

NODES = 6  # Chebyshev-Lobatto nodes per segment (interpolation degree NODES - 1)
TOLERANCE = 1e-9  # max interpolation error at the check points [m or N]


def plan_v_eps(plan: Plan) -> float:
    """The smoothing velocity the plan was made with [m/s]."""
    return float(plan.extras["v_eps"]) if "v_eps" in plan.extras else DEFAULT_V_EPS


def plan_exact_rope_reaction(plan: Plan) -> bool:
    return bool(plan.extras["exact_rope_reaction"]) if "exact_rope_reaction" in plan.extras else False


def plan_flat_map(plan: Plan, crane: Crane, scenario: Scenario, times: np.ndarray,
                  exact_rope_reaction: bool | None = None) -> tuple[np.ndarray, FlatMap]:
    """The payload derivatives (..., 3, 5) and the flat map at ``times`` [s] as the feedforward
    source sees them: the plan's friction model in its smooth form with the plan's ``v_eps``,
    and from T on the payload at rest at the goal (so u_ff at T is the static holding force)."""
    times = np.asarray(times, dtype=float)
    era = plan_exact_rope_reaction(plan) if exact_rope_reaction is None else exact_rope_reaction
    d = plan.derivatives_at(times)
    after = times >= plan.duration
    if np.any(after):
        d[after, :, 1:] = 0.0  # at rest at the goal after the end
    return d, flat_map(crane, friction_laws(scenario, plan.model), d, smooth=True, v_eps=plan_v_eps(plan),
                       exact_rope_reaction=era)


def exact_feedforward(plan: Plan, crane: Crane, scenario: Scenario, times: np.ndarray,
                      exact_rope_reaction: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Reference (..., 3) and u_ff (..., 3) at ``times`` straight from the flat map (slow path)."""
    fm = plan_flat_map(plan, crane, scenario, times, exact_rope_reaction)[1]
    return fm.state[..., 0:5:2], fm.forces


FEEDFORWARD_MODES = ("lift", "plan")  # recompute u_ff for the simulated payload / the plan's own


def scenario_with_payload(scenario: Scenario, mass: float) -> Scenario:
    """``scenario`` with its crane carrying a payload of ``mass`` [kg] (same source text: the
    mass is recorded apart, e.g. in the simulation's extras)."""
    return dataclasses.replace(scenario, crane=crane_with_payload(scenario.crane, mass))


def feedforward_for_mass(plan: Plan, scenario: Scenario, mass: float, times: np.ndarray | None = None,
                         exact_rope_reaction: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The feedforward of the lift: reference [x_t, y_t, L] (..., 3) [m] and u_ff [F_x, F_y, F_l]
    (..., 3) [N] for a payload of ``mass`` [kg], recomputed from the plan's flat trajectory.

    ``scenario`` is the crane model the feedforward uses (normally the plan's own, whose
    friction model ``plan.model`` selects); ``times`` [s] default to the plan's knots (each
    with the snap of the interval that starts there: the plan's ``forces`` at its nominal
    mass). The reference does not depend on the mass (the payload path is the flat output);
    along it the forces are affine in the mass."""
    times = plan.t if times is None else times
    return exact_feedforward(plan, crane_with_payload(scenario.crane, mass), scenario, times,
                             exact_rope_reaction)


def payload_mass_warning(plan: Plan, nominal: float, mass: float) -> str | None:
    """Why simulating ``mass`` [kg] leaves the plan's guarantees (None: it is inside the plan's
    payload-mass range, or the plan's only mass ``nominal``)."""
    made_for = plan.payload_mass or (float(nominal), float(nominal))
    lo, hi = made_for
    if lo - 1e-12 <= mass <= hi + 1e-12:
        return None
    what = f"the payload-mass range {lo:g}-{hi:g} kg" if plan.payload_mass else f"the payload mass {lo:g} kg only"
    return (f"the payload mass {mass:g} kg is outside the plan's range: it was made for {what}, so its "
            "force limits and break-away checks are not guaranteed for this load (plan --payload-mass LO:HI)")


def carry_payload(plan: Plan, scenario: Scenario, planning: Scenario, payload_mass: float | None,
                  feedforward: str | None) -> tuple[Scenario, Scenario, Scenario, str | None]:
    """(simulated scenario, feedforward scenario, scenario of the default gains, mode) for a run
    of ``plan`` carrying ``payload_mass`` [kg] (None: the scenario's) with ``feedforward``
    (``lift``, the default with a mass, or ``plan``); ``planning`` is the plan's own scenario.
    Warns (``UserWarning``) for a mass outside the plan's range; ``ValueError`` for bad values."""
    if feedforward not in (None, *FEEDFORWARD_MODES):
        raise ValueError(f"feedforward must be one of {FEEDFORWARD_MODES}, got {feedforward!r}")
    if payload_mass is None:
        return scenario, planning, scenario, None
    if not (math.isfinite(payload_mass) and payload_mass > 0.0):
        raise ValueError(f"payload_mass must be a positive mass in kg, got {payload_mass}")
    mode = feedforward or "lift"
    warning = payload_mass_warning(plan, planning.crane.mass_payload, float(payload_mass))
    if warning:
        warnings.warn(warning, UserWarning, stacklevel=3)
    carried = scenario_with_payload(scenario, payload_mass)
    if mode == "lift":
        return carried, scenario_with_payload(planning, payload_mass), carried, mode
    return carried, planning, scenario, mode


def _channels(plan: Plan, scenario: Scenario, laws, era: bool, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """[x_t, y_t, L, F_x, F_y, F_l] (..., 6) on piece ``k`` at local times ``tau``."""
    fm = flat_map(scenario.crane, laws, plan.piece_derivatives(k, tau), smooth=True,
                  v_eps=plan_v_eps(plan), exact_rope_reaction=era)
    return np.concatenate([fm.state[..., 0:5:2], fm.forces], axis=-1)


def feedforward_segments(plan: Plan, scenario: Scenario, exact_rope_reaction: bool | None = None,
                         tolerance: float = TOLERANCE) -> tuple[list[list[tuple]], np.ndarray]:
    """Polynomial segments of [x_t, y_t, L, F_x, F_y, F_l] per knot interval, and the rest values.

    Per knot interval k: a list of ``(a, b, coefficients)`` with the degree-5 polynomial in
    ``s = (t - a) / (b - a)`` (coefficients (NODES, 6), highest degree first) interpolating
    the exact piece at NODES Chebyshev-Lobatto nodes of [a, b]; a segment whose interpolant
    misses the exact map by more than ``tolerance`` at the midpoints between nodes is halved
    (where ``tanh(v / v_eps)`` turns quickly, near a velocity reversal), up to 12 times.
    """
    era = plan_exact_rope_reaction(plan) if exact_rope_reaction is None else exact_rope_reaction
    laws = friction_laws(scenario, plan.model)
    nodes = 0.5 * (1.0 - np.cos(np.pi * np.arange(NODES) / (NODES - 1)))
    checks = 0.5 * (nodes[:-1] + nodes[1:])
    basis = np.array([[np.prod([(c - nodes[m]) / (nodes[j] - nodes[m]) for m in range(NODES) if m != j])
                       for j in range(NODES)] for c in checks])
    inverse_vandermonde = np.linalg.inv(np.vander(nodes, NODES))  # values -> coefficients
    k = np.arange(len(plan.snap))
    a = plan.t[:-1].copy()
    b = plan.t[1:].copy()
    segments: list[list[tuple]] = [[] for _ in range(len(plan.snap))]
    for level in range(13):
        times = a[:, None] + (b - a)[:, None] * nodes
        start = plan.t[k][:, None]
        values = _channels(plan, scenario, laws, era, np.repeat(k, NODES), (times - start).ravel())
        values = values.reshape(len(k), NODES, 6)
        check_times = a[:, None] + (b - a)[:, None] * checks
        exact = _channels(plan, scenario, laws, era, np.repeat(k, NODES - 1),
                          (check_times - start).ravel()).reshape(len(k), NODES - 1, 6)
        error = np.abs(np.einsum("cj,sjv->scv", basis, values) - exact).max(axis=(1, 2))
        good = (error <= tolerance) | (level == 12)
        coefficients = np.einsum("ij,sjv->siv", inverse_vandermonde, values)
        for i in np.flatnonzero(good):
            segments[k[i]].append((float(a[i]), float(b[i]), coefficients[i]))
        bad = ~good
        if not np.any(bad):
            break
        mid = 0.5 * (a[bad] + b[bad])
        k = np.repeat(k[bad], 2)
        a, b = np.stack([a[bad], mid], 1).ravel(), np.stack([mid, b[bad]], 1).ravel()
    for pieces in segments:
        pieces.sort(key=lambda seg: seg[0])
    rest = np.zeros((3, 5))
    rest[:, 0] = plan.flat[-1].reshape(3, 4)[:, 0]
    final = flat_map(scenario.crane, laws, rest, smooth=True, v_eps=plan_v_eps(plan), exact_rope_reaction=era)
    return segments, np.concatenate([final.state[0:5:2], final.forces])


def _segment_polynomials(segments: list[tuple]) -> list[np.ndarray]:
    """Per segment ``(a, b, coefficients)``: a (6, 1) matrix of Drake ``Polynomial`` in local
    time t - a, from the coefficients in s = (t - a) / (b - a) (highest degree first). The
    scaling is done for all segments at once (numpy), the Polynomials one by one."""
    if not segments:
        return []
    coefficients = np.stack([c for _, _, c in segments])  # (S, NODES, 6)
    widths = np.array([b - a for a, b, _ in segments])
    scale = widths[:, None] ** -np.arange(NODES)  # c_j s^j = (c_j / width^j) (t - a)^j
    ascending = np.ascontiguousarray((coefficients[:, ::-1, :] * scale[:, :, None]).transpose(0, 2, 1))
    out = []
    for rows in ascending:  # (6 channels, NODES)
        matrix = np.empty((6, 1), dtype=object)
        for v in range(6):
            matrix[v, 0] = Polynomial(rows[v])
        out.append(matrix)
    return out


_TABLES: "OrderedDict[tuple, tuple]" = OrderedDict()  # the study simulates a plan many times


def _tables(plan: Plan, scenario: Scenario, exact_rope_reaction: bool | None):
    """(segments, held values, (even, odd) PiecewisePolynomial) for a plan, memoized on the
    plan object and the model inputs (a few entries; the cache keeps the plan alive, so its
    id is not reused while cached)."""
    era = plan_exact_rope_reaction(plan) if exact_rope_reaction is None else exact_rope_reaction
    key = (id(plan), plan.model, plan.duration, len(plan.t), scenario.source_text,
           float(scenario.crane.mass_payload), bool(era), plan_v_eps(plan))  # the mass: scenario_with_payload
    if key in _TABLES:
        _TABLES.move_to_end(key)
        return _TABLES[key][1:]
    segments, held_values = feedforward_segments(plan, scenario, era)
    n = len(segments)
    T = float(plan.t[-1])
    far = T + 1e4
    held = np.array([[Polynomial([float(v)])] for v in held_values])
    trajectories = []
    for parity in (0, 1):
        pieces = [seg for k in range(parity, n, 2) for seg in segments[k]]
        matrices = _segment_polynomials(pieces)
        breaks = [a for a, _, _ in pieces]
        # The last segment of piece k runs on to the next break: the start of the next piece
        # of this parity, t_k+2 (or the held values), so piece k covers [t_k, t_k+1].
        if (n - parity) % 2 == 0:  # this parity holds the rest values after the end (k = n)
            breaks.append(T)
            matrices.append(held)
        breaks.append(far)
        trajectories.append(PiecewisePolynomial(matrices, breaks))
    _TABLES[key] = (plan, segments, held_values, tuple(trajectories))
    while len(_TABLES) > 8:
        _TABLES.popitem(last=False)
    return segments, held_values, tuple(trajectories)


class FeedforwardSource(Diagram):
    """Outputs ``reference`` [x_t, y_t, L] [m] and ``feedforward`` u_ff [N] of a plan over time.

    u_ff jumps at the knots (piecewise-constant snap). The runner
    (``runner.run_closed_loop``) advances the simulation knot by knot and calls
    :meth:`SetSegment` at each knot, so that every integration step sees one smooth piece,
    including the one-sided value at its end (a jump inside a step costs explicit RK methods
    their order -- measured 0.15 mm of payload error at accuracy 1e-4 on a planner plan --
    and can trap Drake's witness isolation).

    Inside (C++ only in the loop): two ``TrajectorySource`` -- the even and the odd knot
    intervals, each piece continued up to the start of the next piece of the same parity, so
    piece k is valid on all of [t_k, t_k+1] -- a ``PortSwitch`` selecting the current
    parity (its selector input is fixed in the context by :meth:`SetSegment`), and a
    ``Demultiplexer``. ``scenario`` provides the crane and the friction of the plan's model.
    """

    def __init__(self, plan: Plan, scenario: Scenario, exact_rope_reaction: bool | None = None):
        super().__init__()
        self.plan = plan
        self._segments, self._held, trajectories = _tables(plan, scenario, exact_rope_reaction)
        self._table = FeedforwardTable(plan.t.tolist(), self._segments, self._held)  # for values()
        self._knots = plan.t.tolist()
        builder = DiagramBuilder()
        self._switch = builder.AddNamedSystem("piece_switch", PortSwitch(6))
        ports = []
        for parity, name in ((0, "even_pieces"), (1, "odd_pieces")):
            source = builder.AddNamedSystem(name, TrajectorySource(trajectories[parity]))
            port = self._switch.DeclareInputPort(name)
            builder.Connect(source.get_output_port(), port)
            ports.append(port.get_index())
        self._parity_ports = ports
        # The selector values of the two parities, made once (SetSegment runs at every knot).
        self._selectors = [AbstractValue.Make(InputPortIndex(int(p))) for p in ports]
        split = builder.AddNamedSystem("split", Demultiplexer([3, 3]))
        builder.Connect(self._switch.get_output_port(), split.get_input_port())
        builder.ExportOutput(split.get_output_port(0), "reference")
        builder.ExportOutput(split.get_output_port(1), "feedforward")
        builder.BuildInto(self)

    @property
    def knots(self) -> list[float]:
        """Knot times of the plan [s]."""
        return self._knots

    @property
    def hold_segment(self) -> int:
        return self._table.hold_segment

    def segment_at(self, t: float) -> int:
        """The knot interval containing ``t`` (right-continuous; ``hold_segment`` from T on)."""
        return self._table.segment_at(t)

    def SetSegment(self, context, k: int) -> None:
        """Output knot interval ``k`` (``hold_segment``: after the end) from now on; ``context``
        is this diagram's context. Fixes the piece switch's selector (an input of the
        switch left unconnected on purpose) in the context."""
        switch_context = self.GetMutableSubsystemContext(self._switch, context)
        self._switch.get_port_selector_input_port().FixValue(switch_context, self._selectors[int(k) % 2])

    def values(self, t: float, k: int | None = None) -> np.ndarray:
        """[x_t, y_t, L, F_x, F_y, F_l] at time ``t`` [s] on piece ``k`` (default: the piece
        containing t, right-continuous at the knots), evaluated in Python."""
        return self._table.values(t, k)


class FeedforwardTable:
    """A plan's tabulated reference and u_ff (:func:`feedforward_segments`), evaluated in
    Python: ``values(t, k)`` = [x_t, y_t, L, F_x, F_y, F_l] at plan time ``t`` [s] on knot
    interval ``k`` (``len(knots) - 1``: the held values after the end)."""

    def __init__(self, knots: list[float], segments: list[list[tuple]], held: np.ndarray):
        self.knots = knots
        self._segments, self._held = segments, held
        self._starts = [[seg[0] for seg in p] for p in segments]

    @staticmethod
    def of(plan: Plan, scenario: Scenario, exact_rope_reaction: bool | None = None) -> "FeedforwardTable":
        """The table of ``plan`` with ``scenario``'s crane and the plan's friction model."""
        segments, held = feedforward_segments(plan, scenario, exact_rope_reaction)
        return FeedforwardTable(plan.t.tolist(), segments, held)

    @property
    def hold_segment(self) -> int:
        return len(self._segments)

    def segment_at(self, t: float) -> int:
        """The knot interval containing ``t`` (right-continuous; ``hold_segment`` from T on)."""
        if t >= self.knots[-1]:
            return self.hold_segment
        return max(0, bisect.bisect_right(self.knots, t) - 1)

    def values(self, t: float, k: int | None = None) -> np.ndarray:
        """[x_t, y_t, L, F_x, F_y, F_l] at ``t`` [s] on piece ``k`` (default: the piece containing t)."""
        k = self.segment_at(t) if k is None else int(k)
        if k >= len(self._segments):
            return self._held
        pieces = self._segments[k]
        a, b, c = pieces[max(0, bisect.bisect_right(self._starts[k], t) - 1)] if len(pieces) > 1 else pieces[0]
        s = (t - a) / (b - a)
        value = c[0]
        for row in c[1:]:
            value = value * s + row
        return value


@dataclass(frozen=True)
class ScheduledPlan:
    """A plan in effect from simulated time ``start`` [s] on (its t = 0), with its table."""

    plan: Plan
    start: float
    table: FeedforwardTable

    def __deepcopy__(self, memo):  # immutable: Drake's copies of a context's values share it
        return self

    @property
    def end(self) -> float:
        """When the plan's move ends [s] (simulated time)."""
        return self.start + self.plan.duration

    @property
    def knots(self) -> list[float]:
        """The plan's knots in simulated time [s]."""
        return [self.start + k for k in self.table.knots]


class ScheduledFeedforward(LeafSystem):
    """The feedforward source of a run with replanning: ``reference`` [x_t, y_t, L] [m] and
    ``feedforward`` u_ff [N] of the plan in effect, read from the abstract input ``plan`` (a
    :class:`ScheduledPlan`, from ``replanning.ReplanningSystem``), at the plan's time
    ``t - start``: the same values as :class:`FeedforwardSource` for that plan, shifted.

    The knot interval on output is this system's discrete state, set by the runner at the
    plan's knots (:meth:`SetSegment`, as for :class:`FeedforwardSource`); the runner sets it
    to 0 when a new plan takes effect. Evaluated in Python (the tables of a plan are made
    when it arrives; no C++ trajectory can change inside a built diagram)."""

    def __init__(self):
        super().__init__()
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(None))
        self._segment = self.DeclareDiscreteState(1)
        # [reference, u_ff] once per context (Drake caches the port), sliced by the two outputs.
        channels = self.DeclareVectorOutputPort("channels", 6, self._calc_channels)
        self.DeclareVectorOutputPort("reference", 3, lambda c, o: o.SetFromVector(channels.Eval(c)[:3]))
        self.DeclareVectorOutputPort("feedforward", 3, lambda c, o: o.SetFromVector(channels.Eval(c)[3:]))

    def scheduled(self, context) -> ScheduledPlan:
        """The plan in effect in this system's ``context``."""
        return self._plan.Eval(context)

    def SetSegment(self, context, k: int) -> None:
        """Output knot interval ``k`` of the plan in effect from now on (``context``: this
        system's)."""
        context.SetDiscreteState(self._segment, [float(k)])

    def _calc_channels(self, context, output) -> None:
        scheduled = self._plan.Eval(context)
        k = int(context.get_discrete_state(self._segment).value()[0])
        output.SetFromVector(scheduled.table.values(context.get_time() - scheduled.start, k))
