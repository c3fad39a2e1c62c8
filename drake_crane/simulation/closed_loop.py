"""THE closed loop: feedforward -> PI -> saturation -> stick-slip plant <- friction law.

``build_closed_loop`` (here) is the one place where the ``DiagramBuilder`` is wired;
``runner.run_closed_loop`` advances it knot by knot and ``results.simulate_plan`` runs it
and returns a :class:`files.Simulation`. A plain ``Simulator(loop.diagram).AdvanceTo(T)``
does not run the loop (the feedforward would stay on its first piece and no stick-mode
re-check would follow a knot): use ``run_closed_loop`` or ``simulate_plan``.

Choices (measured, see ``tests/test_simulation_closed_loop.py`` and
``examples/benchmarks/simulation_speed.py``):

(The defaults below are :class:`~.options.SimulationOptions`'s.)

* Settling horizon ``SETTLE = 3.0 s`` after the plan's end: about two swing periods of the
  payload at the longest rope (2 pi sqrt(0.7 / 9.81) = 1.7 s), enough to see the axes stick
  for good and to measure the residual swing (undamped in this model).
* Integrator: Drake's error-controlled RK3 (``runge_kutta3``), target accuracy
  ``ACCURACY = 1e-4``, max step ``MAX_STEP = 20 ms``.
* Knots are step boundaries: u_ff jumps at every knot of the plan (piecewise-constant snap).
  ``run_closed_loop`` advances the Simulator knot by knot, switches the feedforward source
  to the next piece exactly at the knot and re-checks the stick modes there, so no
  integration step ever straddles a jump. (With the jumps inside steps, RK3 at accuracy 1e-4
  was off by 0.15 mm on a planner plan; now 4e-7 m against an accuracy-1e-7 reference, and
  a jump falling exactly on a step limit trapped Drake's witness isolation.)
* Sampling: the logger is published by the runner (forced publish) at the knots (those at
  least ``SAMPLE_PERIOD / 2`` after the previous sample, and the plan's end) and, in knot
  intervals longer than 12.5 ms, at equally spaced points in between; after the plan's end
  every ``SAMPLE_PERIOD = 10 ms`` (100 Hz). A sample at a knot holds the values just after
  the knot. Tightening the accuracy and the isolation 10x changes the payload path by
  < 1e-6 m (test ``test_accuracy_tightened_10x_does_not_change_results``).
* Witness isolation: Drake isolates a mode switch to ``0.01 * (context accuracy) * 1 s``.
  The context accuracy is set to ``WITNESS_ISOLATION / 0.01`` *before* ``Initialize`` and the
  integrator's target accuracy to ``accuracy`` *after* it, so switches are isolated to
  ``WITNESS_ISOLATION = 1e-5 s`` independently of the integration accuracy (isolation steps
  dominated the cost when both were tied together).
* Switch forecast (``switch_forecast=True``): Drake's isolation only bisects leftward from
  the end of the step in which a witness triggered and, each time the midpoint has not
  triggered yet, carries on from there with a full step again, so a switch cost ~25 steps
  (a third to 40 % of all steps on three_obstacles). At every stop the runner predicts the
  next switch from the plant's switch conditions (linear: exact rates for the velocities, a
  secant between stops for the stick margins, ``StickSlipCranePlant.SwitchConditions``) and,
  if it falls before the next stop, stops ``FORECAST_LEAD = 0.1`` of the predicted gap
  short of it (at least one isolation window), up to ``FORECAST_STOPS = 8`` times per
  interval, and finally one window past it: Drake then isolates the switch from a bracket
  of a few windows. Only where the integrator stops changes (same isolation window, same
  accuracy): 7-43 % fewer steps on planner plans; against accuracy-1e-7 references the
  payload path error is the same as without it (and one marginal re-stick that the plain
  stepping missed is found). See docs/SIMULATION.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, Saturation

from ..files import Plan
from ..scenario import Scenario, scenario_from_text
from .controller import PIController, PIGains, RestHold
from .default_gains import default_gains
from .feedforward import FeedforwardSource, ScheduledFeedforward, plan_exact_rope_reaction
from .friction_law import FrictionLawSystem, SimFrictionLaws
from .options import SimulationOptions
from .replanning import Replan, Replanning, ReplanningSystem
from .stick_slip import StickSlipCranePlant
from .sway_damping import SwayDamping
from .uncertainty import simulator_friction

_ISOLATION_SCALE = 0.01  # Drake: isolation window = 0.01 * context accuracy * 1 s
INTEGRATOR = "runge_kutta3"
FORECAST_LEAD = 0.1  # stop this fraction of the predicted time to a switch short of it
FORECAST_STOPS = 8  # at most this many forecast stops per sample interval

# Logged ports (payload position and unsaturated command are derived from these afterwards:
# payload = dynamics.payload_position_from_state(state), command = u_ff + u_fb).
LOGGED = ("state", "applied", "feedback", "reference", "feedforward", "friction", "mode", "error")


@dataclass
class ClosedLoop:
    """The wired diagram, its blocks and its logger."""

    diagram: Diagram
    plant: StickSlipCranePlant
    friction: FrictionLawSystem
    controller: PIController
    feedforward: FeedforwardSource | ScheduledFeedforward
    saturation: Saturation
    logger: object  # the VectorLogSink of all LOGGED signals
    layout: dict[str, tuple[int, int]]  # columns of each signal in the log
    initial_payload: np.ndarray
    # The systems with a forced-publish event (the logger; the live visualizer if any): the
    # runner publishes each on its own context (Diagram.ForcedPublish visits every
    # subsystem and cost ~19 us per sample against ~1 us).
    publishers: tuple = ()
    replanning: ReplanningSystem | None = None  # with replanning (the feedforward is then scheduled)
    sway_damping: SwayDamping | None = None  # with options.sway_damping

    def signals(self, context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(sample times (M,), {signal name: (M, k) array}) from the logger in ``context``."""
        log = self.logger.FindLog(context)
        data = log.data()
        return log.sample_times().copy(), {name: data[a:b].T.copy() for name, (a, b) in self.layout.items()}


_PARSED: dict[str, Scenario] = {}  # embedded scenario texts already parsed (YAML is slow)


def plan_scenario(plan: Plan, fallback: Scenario) -> Scenario:
    """The scenario the plan was made for (its embedded YAML), else ``fallback``."""
    text = plan.scenario
    if not text.strip() or text == fallback.source_text:
        return fallback
    if text not in _PARSED:
        try:
            _PARSED[text] = scenario_from_text(text, source="<plan scenario>")
        except Exception:  # a plan with a broken embedded scenario: use the simulated one
            return fallback
    return _PARSED[text]


def build_closed_loop(scenario: Scenario, plan: Plan, gains: PIGains | None = None,
                      options: SimulationOptions | None = None, *, friction: SimFrictionLaws | None = None,
                      planning_scenario: Scenario | None = None, meshcat=None,
                      replan: Replan | None = None) -> ClosedLoop:
    """Wire the closed loop for simulating ``plan`` on the crane of ``scenario``.

    ``options`` (default :class:`SimulationOptions`): its ``friction_variation`` and ``seed``
    perturb the simulator's friction (the scenario's CM) unless ``friction`` gives the
    simulator's friction laws; ``exact_rope_reaction`` (None: as the plan was made);
    ``rest_hold`` [m]: the :class:`controller.RestHold` option from the end of the plan in
    effect on (the plan's; with replanning the replanned one's) (None:
    the paper's PI with anti-windup). ``planning_scenario`` provides the model the feedforward
    is computed with (default: the plan's embedded scenario). Run it with
    :func:`run_closed_loop`, which drives the feedforward knot by knot and the logger.
    ``gains=None``: :func:`default_gains.default_gains` of ``scenario``'s crane. With a
    ``pydrake.geometry.Meshcat``, a ``visualization.live.CraneVisualizer`` on the plant's
    state shows the run live (path ``/live``). ``options.pushes``: changes of the payload's
    velocity that the plant applies at their times (``disturbances.py``). ``replan`` (a
    :class:`~.replanning.Replan` callable, with ``options.replan_hz``): a
    :class:`~.replanning.ReplanningSystem` samples the plant's state at that rate, calls it
    and hands new plans to a :class:`~.feedforward.ScheduledFeedforward` (``replanning.py``);
    a callable whose ``learns_friction`` is true also gets the applied forces, for the online
    friction estimate it is handed before each replan (``set_friction_scale``); one whose
    ``uses_force_bias`` is true the PI's integrator force before each replan (``set_force_bias``).
    ``options.sway_damping`` (a gain [s]; unset: as ``replan`` asks,
    :meth:`~.options.SimulationOptions.resolved`): a :class:`~.sway_damping.SwayDamping`
    between the feedforward's ``reference`` and the PI shifts the trolleys' references
    against the payload's sway (``sway_damping.py``; the logged ``reference`` stays the plan's).
    """
    options = options or SimulationOptions()
    if (replan is None) != (options.replan_hz is None):
        raise ValueError("replanning needs both a replan callable and the option replan_hz")
    options = options.resolved(replan)
    gains = gains or default_gains(scenario)
    era = plan_exact_rope_reaction(plan) if options.exact_rope_reaction is None else bool(options.exact_rope_reaction)
    laws = friction or simulator_friction(scenario, options.friction_variation, options.seed)
    planning_scenario = planning_scenario or plan_scenario(plan, scenario)
    initial_payload = plan.flat[0].reshape(3, 4)[:, 0].copy()
    lower, upper = scenario.limits.force_bounds()

    builder = DiagramBuilder()
    replanner = None
    if replan is None:
        source = builder.AddNamedSystem("feedforward", FeedforwardSource(plan, planning_scenario, era))
    else:
        replanning = Replanning(replan, float(options.replan_hz), options.replan_budget, options.new_goal,
                                learn_friction=bool(getattr(replan, "learns_friction", False)),
                                force_bias=bool(getattr(replan, "uses_force_bias", False)))
        source = builder.AddNamedSystem("feedforward", ScheduledFeedforward())
        replanner = builder.AddNamedSystem("replanning", ReplanningSystem(plan, planning_scenario, era, replanning))
        builder.Connect(replanner.GetOutputPort("plan"), source.GetInputPort("plan"))
    # The hold starts at the end of the plan in effect: the plan's, or the replanned one's.
    after = plan.duration if replanner is None else None
    hold = None if options.rest_hold is None else RestHold(float(options.rest_hold), after)
    controller = builder.AddNamedSystem("pi_controllers", PIController(gains, lower, upper, hold))
    saturation = builder.AddNamedSystem("saturation", Saturation(lower, upper))
    plant = builder.AddNamedSystem("crane", StickSlipCranePlant(scenario.crane, era, initial_payload, options.pushes))
    law = builder.AddNamedSystem("friction_law", FrictionLawSystem(laws))

    reference = source.GetOutputPort("reference")
    damper = None
    if options.sway_damping:  # the trolleys' references shifted against the payload's sway
        damper = builder.AddNamedSystem("sway_damping", SwayDamping(
            options.sway_damping, [a.kp for a in gains.axes], lower, upper, plan if replanner is None else None))
        builder.Connect(reference, damper.GetInputPort("reference"))
        builder.Connect(source.GetOutputPort("feedforward"), damper.GetInputPort("feedforward"))
        builder.Connect(controller.GetOutputPort("integral"), damper.GetInputPort("integral"))
        builder.Connect(plant.GetOutputPort("state"), damper.GetInputPort("state"))
        if replanner is not None:
            builder.Connect(replanner.GetOutputPort("plan"), damper.GetInputPort("plan"))
        reference = damper.GetOutputPort("reference")
    builder.Connect(reference, controller.GetInputPort("reference"))
    builder.Connect(source.GetOutputPort("feedforward"), controller.GetInputPort("feedforward"))
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("command"), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.GetInputPort("actuation"))
    builder.Connect(law.GetOutputPort("friction_law"), plant.GetInputPort("friction_law"))
    if replanner is not None:
        builder.Connect(plant.GetOutputPort("state"), replanner.GetInputPort("state"))
        if replanning.learn_friction:
            builder.Connect(saturation.get_output_port(), replanner.GetInputPort("applied"))
        if replanning.force_bias:
            builder.Connect(controller.GetOutputPort("integral"), replanner.GetInputPort("integral"))
        if hold is not None and hold.after is None:
            builder.Connect(replanner.GetOutputPort("plan_end"), controller.GetInputPort("hold_after"))
    visualizer = None
    if meshcat is not None:
        from ..visualization.live import add_visualizer  # Meshcat only when asked for
        visualizer = add_visualizer(builder, plant.GetOutputPort("state"), meshcat, scenario)

    ports = {"state": plant.GetOutputPort("state"), "applied": saturation.get_output_port(),
             "feedback": controller.GetOutputPort("feedback"), "reference": source.GetOutputPort("reference"),
             "feedforward": source.GetOutputPort("feedforward"),
             "friction": plant.GetOutputPort("resolved_dynamics"),
             "mode": plant.GetOutputPort("mode"), "error": controller.GetOutputPort("error")}
    logger, layout = _add_logger(builder, ports)
    diagram = builder.Build()
    diagram.set_name("closed_loop")
    return ClosedLoop(diagram=diagram, plant=plant, friction=law, controller=controller,
                      feedforward=source, saturation=saturation, logger=logger, layout=layout,
                      initial_payload=initial_payload,
                      publishers=(logger,) if visualizer is None else (logger, visualizer),
                      replanning=replanner, sway_damping=damper)


def _add_logger(builder: DiagramBuilder, ports: dict):
    """One logger of the :data:`LOGGED` signals (a Multiplexer in front: one publish event per
    sample), and the layout ``{name: (first, end)}`` of their columns in its log."""
    # The applied friction is logged from the plant's resolved dynamics (its entries 10-12):
    # that port's cached value (witnesses, mode checks and the forecast evaluate it at the
    # stops) serves the logger without another Python callback.
    columns = {"friction": (10, 13)}
    sizes = [ports[name].size() for name in LOGGED]
    signals = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    for i, name in enumerate(LOGGED):
        builder.Connect(ports[name], signals.get_input_port(i))
    logger = LogVectorOutput(signals.get_output_port(), builder, {TriggerType.kForced})
    logger.set_name("logger")
    bounds = np.cumsum([0] + sizes)
    layout = {}
    for i, name in enumerate(LOGGED):
        first, end = columns.get(name, (0, sizes[i]))  # the logged columns of that port
        layout[name] = (int(bounds[i]) + first, int(bounds[i]) + end)
    return logger, layout
