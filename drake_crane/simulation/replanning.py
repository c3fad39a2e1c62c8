"""Replanning in the closed loop (``simulate --replan HZ``): :class:`ReplanningSystem`, a Drake
discrete system that samples the crane's state at HZ, asks an injected :class:`Replan`
callable for the rest of the move and hands the new plan to the feedforward one period later.

The callable (a planner's replanner; the simulator does not import the planner, the command
wires it) is ``replan(state, t) -> Plan | None``: the rest of the move from the 10-state
``state`` at simulated time ``t`` [s], as a plan whose time 0 is ``t``, or None to keep the
plan in effect. (A replanner that keeps its own current plan sees every plan it returned
take effect: the simulator never discards one.)

Latency, honestly: at the tick ``t_k = k / HZ`` the system measures the state x(t_k), but the
new plan can only take effect at ``t_k+1 = t_k + 1 / HZ`` (it takes that long to compute on
the crane's computer), so it is planned from the state predicted for ``t_k+1``: the plan in
effect's reference state at ``t_k+1`` plus the measured error ``e = x(t_k) - x_ref(t_k)``
carried over the period h (:func:`predicted_state`): the trolley's and the rope's errors at
constant rate (position += h rate; the PI pulls them back meanwhile, second order over one
period), the swing angles' errors as the free linearized pendulum, ``e'' = -w^2 e`` with
``w^2 = g / L`` (a payload swinging after a push keeps swinging, and turns within a period
at 10 Hz: a constant-rate swing error would overshoot the turn). At ``t_k+1`` the new plan takes effect: the feedforward source
(:class:`~.feedforward.ScheduledFeedforward`) follows it with its time 0 at ``t_k+1`` (the
reference jumps by the prediction's error). Replans stop once the plan in effect ends
within the next period; the PI then holds the goal. A goal the operator moves
(``GoalMove``) is handed to the replanner (``set_goal``) at the first tick at or after the
move, and the ticks replan (also after the plan's end) until a plan to it is handed over.

Reproducible on any machine: a new plan takes effect exactly one period later in simulated
time whatever the CPU took. The CPU time of each call (``time.process_time``, this process)
is recorded and compared with the budget (default: one period): over it counts as a miss,
reported (``metrics["replan"]``) but not enforced here. A replanner that enforces its own
budget returns None for a miss (a failure here too), which makes the run depend on the
machine's speed: only when asked for.

Learning the friction (``Replanning.learn_friction``): the system also samples the plant's
state and the applied forces (input port ``applied``) every
:data:`~.friction_estimate.SAMPLE_PERIOD` and keeps a running estimate of each axis's dry
friction scale (:mod:`.friction_estimate`); before each replan it hands the scales to the
replanner (``replan.set_friction_scale(scales, t)``), which plans and re-checks with them. A
new plan that records the scales it was planned with (``extras["friction_scale"]``) gets its
feedforward computed with that scaled friction.

Leaving the PI its force (``Replanning.force_bias``): the system also reads the PI's
integrator force I (input port ``integral``) and hands it to the replanner before each
replan (``replan.set_force_bias(I, t)``), which then plans with each axis's force limits
shifted by it: the planned force plus the PI's stays within the limits, so that a replan
does not take the force the PI adds to hold the crane on the plan. (The integrator, not the
whole feedback: a new plan starts at the crane's predicted state, where the proportional
part restarts near zero and the PI adds its integrator's force.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from ..errors import PlanningFailed
from ..files import Plan
from ..flatness import trolley_coordinates
from ..friction import friction_laws, scaled_dry_friction
from ..scenario import Scenario
from .disturbances import GoalMove
from .feedforward import FeedforwardTable, ScheduledPlan
from .friction_estimate import SAMPLE_PERIOD, FrictionEstimate


class Replan(Protocol):
    """What the simulator calls to replan (``simulate_plan(..., replan=...)``): any callable
    ``replan(state, t) -> Plan | None``, e.g. the planner's replanner. A run whose goal moves
    (:class:`~.disturbances.GoalMove`) also calls its ``set_goal(goal, t)`` once, at the first
    tick at or after the move, before that tick's replan. With ``Replanning.learn_friction`` it
    also gets ``set_friction_scale(scales, t)`` before every replan: the dry friction scales
    (s_x, s_y, s_l) estimated from the run so far, to plan and re-check with; with
    ``Replanning.force_bias`` ``set_force_bias(bias, t)``: the PI's integrator force [N] at
    the tick, for which the replan leaves room within the force limits.

    Optional attributes the simulator reads (absent: false, or 0):

    * ``learns_friction`` / ``uses_force_bias``: the run hands over the friction estimate /
      the PI's integrator force (``Replanning.learn_friction`` / ``force_bias``).
    * ``longest_extension`` [s]: how much longer than the plan the replanner may make the move
      (the planner's retimer: all of it at its slowest rate). A run that leaves
      ``SimulationOptions.settle`` unset settles that much longer after the plan's end
      (:meth:`~.options.SimulationOptions.resolved`).
    * ``wants_sway_damping``: a run that leaves ``SimulationOptions.sway_damping`` unset damps
      the payload's sway with :data:`~.sway_damping.RETIME_GAIN`.
    """

    def __call__(self, state: np.ndarray, t: float) -> Plan | None:
        """The rest of the move from a crane state.

        Args:
            state: The 10-state (docs/FORMAT.md order) predicted for ``t``.
            t: Simulated time [s] at which the returned plan takes effect.

        Returns:
            A plan whose time 0 is ``t``, or None to keep the plan in effect.
        """


@dataclass(frozen=True)
class Replanning:
    """Replanning in a run: ``replan`` called at ``hz`` [1/s]; ``budget`` [s] of CPU per call
    beyond which a call counts as a miss (None: one period). The values are checked where they
    come from (``SimulationOptions.replan_hz``, ``replan_budget``)."""

    replan: Replan
    hz: float
    budget: float | None = None
    goal_move: GoalMove | None = None  # the operator moves the goal (``replan.set_goal``)
    learn_friction: bool = False  # estimate the dry friction online (``replan.set_friction_scale``)
    force_bias: bool = False  # hand over the PI's integrator force (``replan.set_force_bias``)

    @property
    def period(self) -> float:
        return 1.0 / float(self.hz)

    @property
    def cpu_budget(self) -> float:
        return self.period if self.budget is None else float(self.budget)


@dataclass(frozen=True)
class ReplanRecord:
    """One call: the tick ``time`` [s], when its plan would take effect (``effective``), the
    call's CPU time [s] and whether it returned a plan."""

    time: float
    effective: float
    solve_time: float
    replanned: bool


@dataclass(frozen=True)
class _Schedule:
    """The abstract state: the plan in effect, the one waiting for its tick, the last tick done."""

    active: ScheduledPlan
    pending: ScheduledPlan | None
    last_tick: float
    goal_open: bool = False  # the goal moved and no plan to it has been handed over yet

    def __deepcopy__(self, memo):  # immutable: Drake's state copies need not copy the plans
        return self


def reference_states(scheduled: ScheduledPlan, times, gravity: float) -> np.ndarray:
    """The plan in effect's reference 10-states (..., 10) at simulated ``times`` [s] (the flat
    map's states; at rest at the plan's ends outside it)."""
    d = scheduled.plan.derivatives_at(np.asarray(times, float) - scheduled.start)
    jets = trolley_coordinates(d, gravity)
    return np.stack([v for j in jets for v in (j.v, j.d)], axis=-1)


def predicted_state(scheduled: ScheduledPlan, measured: np.ndarray, t: float, t_next: float,
                    gravity: float) -> np.ndarray:
    """The state predicted for ``t_next`` [s] from the state ``measured`` at ``t``: the
    reference at ``t_next`` plus the error at ``t`` carried over ``h = t_next - t``: x_t, y_t, L
    at constant rate, alpha and beta as the free linearized pendulum (module docstring)."""
    ref = reference_states(scheduled, [t, t_next], gravity)
    x = np.asarray(measured, float)
    error = x - ref[0]
    h = t_next - t
    carried = error.copy()
    carried[0:6:2] += h * error[1:6:2]
    w = math.sqrt(gravity / x[4])
    c, s = math.cos(w * h), math.sin(w * h)
    for i in (6, 8):  # alpha, beta and their rates
        carried[i] = error[i] * c + error[i + 1] * s / w
        carried[i + 1] = error[i + 1] * c - error[i] * w * s
    return ref[1] + carried


class ReplanningSystem(LeafSystem):
    """Samples the crane's state at ``replanning.hz`` and replans (see the module docstring).

    Input port ``state`` (the plant's 10-state); with ``learn_friction`` also ``applied`` (3):
    the applied forces [N]; with ``force_bias`` also ``integral`` (3): the PI's integrator
    force I [N]. Output port ``plan`` (abstract): the
    :class:`~.feedforward.ScheduledPlan` in effect; ``plan_end`` (1): its end [s] (where the
    rest hold starts). State (abstract): the plan in effect,
    the new plan waiting for the next tick and the last tick handled. One periodic
    unrestricted update event at ``k / hz`` (k = 0, 1, ...), declared here; with
    ``learn_friction`` a second abstract state, the :class:`~.friction_estimate.FrictionEstimate`,
    updated by a periodic event every ``SAMPLE_PERIOD``.

    ``scenario``: the model of the feedforward (the plan's scenario); ``exact_rope_reaction``
    as the plant. Records of the last run (kept on the system, as the plant's switch record;
    the runner clears them): :attr:`records` (one :class:`ReplanRecord` per call) and
    :attr:`switches` (the plans in effect, in order, the first one included); with
    ``learn_friction`` :attr:`friction_scales`: (tick [s], scales (3,)) handed to each replan;
    with ``force_bias`` :attr:`force_biases`: (tick [s], I (3,) [N]) handed to each replan.
    """

    def __init__(self, plan: Plan, scenario: Scenario, exact_rope_reaction: bool, replanning: Replanning):
        super().__init__()
        self.replanning = replanning
        if replanning.goal_move is not None and not callable(getattr(replanning.replan, "set_goal", None)):
            raise ValueError("a moved goal needs a replan callable with a set_goal(goal, t) method")
        if replanning.learn_friction and not callable(getattr(replanning.replan, "set_friction_scale", None)):
            raise ValueError("learning the friction needs a replan callable with a set_friction_scale(scales, t) method")
        if replanning.force_bias and not callable(getattr(replanning.replan, "set_force_bias", None)):
            raise ValueError("a force bias needs a replan callable with a set_force_bias(bias, t) method")
        self._scenario, self._era = scenario, bool(exact_rope_reaction)
        self._gravity = float(scenario.crane.gravity)
        self._first = ScheduledPlan(plan, 0.0, FeedforwardTable.of(plan, scenario, self._era))
        self._state = self.DeclareVectorInputPort("state", 10)
        self._schedule = self.DeclareAbstractState(AbstractValue.Make(_Schedule(self._first, None, -math.inf)))
        self.DeclareAbstractOutputPort("plan", lambda: AbstractValue.Make(self._first), self._calc_plan,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._schedule)})
        self.DeclareVectorOutputPort("plan_end", 1, self._calc_end,
                                     prerequisites_of_calc={self.abstract_state_ticket(self._schedule)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(replanning.period, 0.0, self._on_tick)
        self.records: list[ReplanRecord] = []
        self.switches: list[ScheduledPlan] = [self._first]
        self.friction_scales: list[tuple[float, np.ndarray]] = []
        self.force_biases: list[tuple[float, np.ndarray]] = []
        if replanning.force_bias:
            self._integral = self.DeclareVectorInputPort("integral", 3)
        if replanning.learn_friction:
            self._applied = self.DeclareVectorInputPort("applied", 3)
            self._laws = friction_laws(scenario, "CM")  # the model the scales multiply
            self._estimate = self.DeclareAbstractState(AbstractValue.Make(FrictionEstimate()))
            self.DeclarePeriodicUnrestrictedUpdateEvent(SAMPLE_PERIOD, 0.0, self._on_sample)

    def ClearRecords(self) -> None:
        """Forget the last run's records (call before a new simulation)."""
        self.records, self.switches, self.friction_scales, self.force_biases = [], [self._first], [], []

    def tick_times(self, end_time: float) -> list[float]:
        """The ticks k / hz up to ``end_time`` [s], as Drake times the event (k * period)."""
        period = self.replanning.period
        return [k * period for k in range(int(math.floor(end_time / period + 1e-9)) + 1)]

    def scheduled(self, context) -> ScheduledPlan:
        """The plan in effect in this system's ``context``."""
        return context.get_abstract_state(self._schedule).get_value().active

    def _calc_plan(self, context, output) -> None:
        output.set_value(self.scheduled(context))

    def _calc_end(self, context, output) -> None:
        output.SetFromVector([self.scheduled(context).end])

    def _on_tick(self, context, state):
        t = float(context.get_time())
        schedule = context.get_abstract_state(self._schedule).get_value()
        if t <= schedule.last_tick:  # the tick again after the runner re-initialized the Simulator
            return EventStatus.DidNothing()
        active, pending = schedule.active, schedule.pending
        if pending is not None and pending.start <= t:
            active, pending = pending, None
            self.switches.append(active)
        period = self.replanning.period
        t_next = (round(t / period) + 1) * period
        goal_open = schedule.goal_open
        move = self.replanning.goal_move
        if move is not None and schedule.last_tick < move.time - 1e-9 <= t:  # the first tick since the move
            self.replanning.replan.set_goal(np.asarray(move.goal, float), t)
            goal_open = True
        if t_next < active.end or goal_open:
            measured = self._state.Eval(context)
            predicted = predicted_state(active, measured, t, t_next, self._gravity)
            if self.replanning.learn_friction:
                scales = context.get_abstract_state(self._estimate).get_value().scales()
                self.replanning.replan.set_friction_scale(scales, t)
                self.friction_scales.append((t, scales))
            if self.replanning.force_bias:
                bias = np.array(self._integral.Eval(context), float)
                self.replanning.replan.set_force_bias(bias, t)
                self.force_biases.append((t, bias))
            cpu = time.process_time()
            try:
                plan = self.replanning.replan(predicted, t_next)
            except PlanningFailed:
                plan = None
            cpu = time.process_time() - cpu
            self.records.append(ReplanRecord(t, t_next, cpu, plan is not None))
            if plan is not None:
                pending = ScheduledPlan(plan, t_next, FeedforwardTable.of(plan, self._feedforward_model(plan), self._era))
                goal_open = False
        state.get_mutable_abstract_state(self._schedule).set_value(_Schedule(active, pending, t, goal_open))
        return EventStatus.Succeeded()

    def _feedforward_model(self, plan: Plan) -> Scenario:
        """The scenario a new plan's feedforward is computed with: the plan's scenario, its dry
        friction scaled as the plan was planned with (``extras["friction_scale"]``, if any)."""
        scales = plan.extras.get("friction_scale")
        return self._scenario if scales is None else scaled_dry_friction(self._scenario, scales)

    def _on_sample(self, context, state):
        t = float(context.get_time())
        estimate = context.get_abstract_state(self._estimate).get_value()
        if estimate.last is not None and t <= estimate.last[0]:  # again after a re-initialization
            return EventStatus.DidNothing()
        estimate = estimate.sampled(t, self._state.Eval(context), self._applied.Eval(context),
                                    self._scenario.crane, self._laws, self._era)
        state.get_mutable_abstract_state(self._estimate).set_value(estimate)
        return EventStatus.Succeeded()
