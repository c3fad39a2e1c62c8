"""THE closed loop: feedforward -> PI -> saturation -> stick-slip plant <- friction law.

``build_closed_loop`` is the one place where the ``DiagramBuilder`` is wired;
``simulate_plan`` runs it and returns an :class:`io.Simulation`.

Choices (measured, see ``tests/test_simulation_closed_loop.py`` and
``examples/benchmarks/simulation_speed.py``):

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

import functools
import json
import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pydrake.systems.analysis import InitializeParams, ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, Saturation

from ..dynamics import payload_position_from_state
from ..files import Plan, Simulation, versions
from ..scenario import Scenario, scenario_from_text
from .controller import PIController, PIGains, RestHold
from .default_gains import RULE, default_gains
from .feedforward import FeedforwardSource, plan_exact_rope_reaction, plan_v_eps
from .metrics import compute_metrics
from .friction_law import FrictionLawSystem, SimFrictionLaws
from .stick_slip import StickSlipCranePlant
from .uncertainty import simulator_friction

SETTLE = 3.0  # settling horizon after the plan's end [s]
ACCURACY = 1e-4
WITNESS_ISOLATION = 1e-5  # [s]
_ISOLATION_SCALE = 0.01  # Drake: isolation window = 0.01 * context accuracy * 1 s
MAX_STEP = 0.02  # [s]
SAMPLE_PERIOD = 0.01  # output sampling after the plan (and at most 1.25x this during it) [s]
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
    feedforward: FeedforwardSource
    saturation: Saturation
    logger: object  # the VectorLogSink of all LOGGED signals
    layout: dict[str, tuple[int, int]]  # columns of each signal in the log
    initial_payload: np.ndarray
    # The systems with a forced-publish event (the logger; the live visualizer if any): the
    # runner publishes each on its own context (Diagram.ForcedPublish visits every
    # subsystem and cost ~19 us per sample against ~1 us).
    publishers: tuple = ()

    def signals(self, context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(sample times (M,), {signal name: (M, k) array}) from the logger in ``context``."""
        log = self.logger.FindLog(context)
        data = log.data()
        return log.sample_times().copy(), {name: data[a:b].T.copy() for name, (a, b) in self.layout.items()}


_PARSED: dict[str, Scenario] = {}  # embedded scenario texts already parsed (YAML is slow)


@functools.lru_cache(maxsize=1)
def _versions_json() -> str:
    """``io.versions()`` as JSON, once per process (package metadata lookups are slow)."""
    return json.dumps(versions(), sort_keys=True)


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


def build_closed_loop(scenario: Scenario, plan: Plan, gains: PIGains | None = None, *,
                      friction: SimFrictionLaws | None = None, friction_variation: float = 0.0,
                      seed: int = 0, exact_rope_reaction: bool | None = None,
                      planning_scenario: Scenario | None = None, meshcat=None,
                      rest_hold: float | None = None) -> ClosedLoop:
    """Wire the closed loop for simulating ``plan`` on the crane of ``scenario``.

    ``friction`` overrides the simulator's friction laws (default: the scenario's CM,
    perturbed by ``friction_variation``/``seed``). ``planning_scenario`` provides the model
    the feedforward is computed with (default: the plan's embedded scenario). Run it with
    :func:`run_closed_loop`, which drives the feedforward knot by knot and the logger.
    ``gains=None``: :func:`default_gains.default_gains` of ``scenario``'s crane.
    ``rest_hold`` [m]: the :class:`controller.RestHold` option from the plan's end on
    (None: the paper's PI with anti-windup). With a
    ``pydrake.geometry.Meshcat``, a ``visualization.live.CraneVisualizer`` on the plant's
    state shows the run live (path ``/live``).
    """
    gains = gains or default_gains(scenario)
    era = plan_exact_rope_reaction(plan) if exact_rope_reaction is None else bool(exact_rope_reaction)
    laws = friction or simulator_friction(scenario, friction_variation, seed)
    planning_scenario = planning_scenario or plan_scenario(plan, scenario)
    initial_payload = plan.flat[0].reshape(3, 4)[:, 0].copy()
    lower, upper = scenario.limits.force_bounds()

    builder = DiagramBuilder()
    source = builder.AddNamedSystem("feedforward", FeedforwardSource(plan, planning_scenario, era))
    hold = None if rest_hold is None else RestHold(float(rest_hold), plan.duration)
    controller = builder.AddNamedSystem("pi_controllers", PIController(gains, lower, upper, hold))
    saturation = builder.AddNamedSystem("saturation", Saturation(lower, upper))
    plant = builder.AddNamedSystem("crane", StickSlipCranePlant(scenario.crane, era, initial_payload))
    law = builder.AddNamedSystem("friction_law", FrictionLawSystem(laws))

    builder.Connect(source.GetOutputPort("reference"), controller.GetInputPort("reference"))
    builder.Connect(source.GetOutputPort("feedforward"), controller.GetInputPort("feedforward"))
    builder.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("command"), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.GetInputPort("actuation"))
    builder.Connect(law.GetOutputPort("friction_law"), plant.GetInputPort("friction_law"))
    visualizer = None
    if meshcat is not None:
        from ..visualization.live import add_visualizer  # Meshcat only when asked for
        visualizer = add_visualizer(builder, plant.GetOutputPort("state"), meshcat, scenario)

    ports = {"state": plant.GetOutputPort("state"), "applied": saturation.get_output_port(),
             "feedback": controller.GetOutputPort("feedback"), "reference": source.GetOutputPort("reference"),
             "feedforward": source.GetOutputPort("feedforward"),
             "friction": plant.GetOutputPort("resolved_dynamics"),
             "mode": plant.GetOutputPort("mode"), "error": controller.GetOutputPort("error")}
    # The applied friction is logged from the plant's resolved dynamics (its entries 10-12):
    # that port's cached value (witnesses, mode checks and the forecast evaluate it at the
    # stops) serves the logger without another Python callback.
    columns = {"friction": (10, 13)}
    # One logger of all signals (a Multiplexer in front): one publish event per sample.
    sizes = [ports[name].size() for name in LOGGED]
    signals = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    for i, name in enumerate(LOGGED):
        builder.Connect(ports[name], signals.get_input_port(i))
    logger = LogVectorOutput(signals.get_output_port(), builder, {TriggerType.kForced})
    logger.set_name("logger")
    diagram = builder.Build()
    diagram.set_name("closed_loop")
    bounds = np.cumsum([0] + sizes)
    layout = {}
    for i, name in enumerate(LOGGED):
        first, end = columns.get(name, (0, sizes[i]))  # the logged columns of that port
        layout[name] = (int(bounds[i]) + first, int(bounds[i]) + end)
    return ClosedLoop(diagram=diagram, plant=plant, friction=law, controller=controller,
                      feedforward=source, saturation=saturation, logger=logger, layout=layout,
                      initial_payload=initial_payload,
                      publishers=(logger,) if visualizer is None else (logger, visualizer))


def sample_schedule(knots: Sequence[float], end_time: float, sample_period: float = SAMPLE_PERIOD
                    ) -> list[tuple[float, int | None, bool]]:
    """The times the runner stops at: (time, k, publish) after t = 0.

    Every knot is a stop (k = index of the interval starting there, ``len(knots) - 1`` at the
    plan's end; None for other stops). A knot interval longer than ``1.25 * sample_period``
    gets equally spaced stops in between. After the plan's end: every ``sample_period`` up to
    ``end_time``. ``publish`` says whether the logger records there: every stop, except knots
    closer than ``sample_period / 2`` to the previous recorded one (plans with dense knots
    keep 100-200 Hz output; the plan's end is always recorded).
    """
    out: list[tuple[float, int | None, bool]] = []
    n = len(knots) - 1
    last = knots[0]
    for k in range(n):
        a, b = knots[k], knots[k + 1]
        parts = max(1, int(np.ceil((b - a) / (1.25 * sample_period) - 1e-9)))
        for j in range(1, parts):
            out.append((a + (b - a) * j / parts, None, True))
            last = out[-1][0]
        publish = (b - last) >= 0.5 * sample_period - 1e-12 or k + 1 == n
        out.append((b, k + 1, publish))
        if publish:
            last = b
    T = knots[-1]
    count = int(np.floor((end_time - T) / sample_period + 1e-9))
    out.extend((T + j * sample_period, None, True) for j in range(1, count + 1))
    if end_time > out[-1][0] + 1e-12:
        out.append((end_time, None, True))
    return out


class _SwitchForecast:
    """Linear forecast of the next mode switch from the plant's switch conditions
    (``StickSlipCranePlant.SwitchConditions``) at the runner's stops: the time at which the
    first decreasing term reaches zero, with the exact rate of a slipping axis's term
    (its acceleration) and, for a stuck axis, the secant through the last two stops in the
    same mode set (inf when nothing is predicted)."""

    def __init__(self, plant: StickSlipCranePlant, plant_context):
        self._plant, self._context = plant, plant_context
        self._last: tuple | None = None
        self.time = math.inf

    def observe(self, t: float) -> None:
        modes, terms, rates = self._plant.SwitchConditions(self._context)
        last = self._last
        best = math.inf
        secant = last is not None and last[0] == modes and t > last[1]
        for k, (w, rate) in enumerate(zip(terms, rates)):
            if rate is None and secant:
                rate = (w - last[2][k]) / (t - last[1])
            if rate is not None and rate < 0.0 and w > 0.0:
                best = min(best, t - w / rate)
        self._last = (modes, t, terms)
        self.time = best

    def stop_before(self, now: float, target: float, isolation: float) -> float | None:
        """Where to stop before advancing to ``target`` (None: go straight there): a lead
        of FORECAST_LEAD times the predicted gap (at least ``isolation``) short of the
        predicted switch, or ``isolation`` past it once it is within two isolation windows
        (then Drake isolates it from a bracket of a few windows)."""
        gap = self.time - now
        stop = self.time - max(FORECAST_LEAD * gap, isolation) if gap > 2.0 * isolation else self.time + isolation
        return stop if now < stop < target - isolation else None


def run_closed_loop(loop: ClosedLoop, end_time: float, *, accuracy: float = ACCURACY,
                    max_step: float = MAX_STEP, integrator: str = INTEGRATOR,
                    witness_isolation: float = WITNESS_ISOLATION, sample_period: float = SAMPLE_PERIOD,
                    switch_forecast: bool = True, realtime_rate: float = 0.0
                    ) -> tuple[np.ndarray, dict[str, np.ndarray], dict, float]:
    """Simulate from rest to ``end_time`` [s]: returns (t, signals, solver statistics, wall [s]).

    The simulation advances sample by sample (``sample_schedule``): at each knot the
    feedforward source switches to the next piece and the plant re-checks its stick modes
    (a stuck axis whose bound the jump of u_ff exceeded breaks away right there), then the
    logger is published (so a sample at a knot holds the values just after it). With
    ``switch_forecast`` it also stops just short of predicted mode switches (see the module
    docstring; no samples there). Statistics: integrator steps and derivative evaluations,
    re-initializations after a knot check, forecast stops. ``realtime_rate`` > 0 paces the
    run to that multiple of real time (for watching it live; 0 = as fast as possible).
    """
    simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(float(realtime_rate))
    ResetIntegratorFromFlags(simulator, integrator, max_step)
    integ = simulator.get_mutable_integrator()
    context = simulator.get_mutable_context()
    context.SetAccuracy(witness_isolation / _ISOLATION_SCALE)
    plant_context = loop.plant.GetMyMutableContextFromRoot(context)
    source_context = loop.feedforward.GetMyMutableContextFromRoot(context)
    loop.plant.SetRestState(plant_context, loop.initial_payload)
    loop.feedforward.SetSegment(source_context, 0)
    loop.plant.ClearEvents()
    stats = {"steps": 0, "derivative_evaluations": 0, "reinitializations": 0, "forecast_stops": 0}

    def collect() -> None:
        stats["steps"] += integ.get_num_steps_taken()
        stats["derivative_evaluations"] += integ.get_num_derivative_evaluations()

    published = [(system, system.GetMyContextFromRoot(context)) for system in loop.publishers]

    def publish() -> None:
        for system, system_context in published:
            system.ForcedPublish(system_context)

    wall = time.perf_counter()
    simulator.Initialize()
    integ.set_target_accuracy(accuracy)  # after Initialize, which copies the context accuracy
    publish()
    forecast = _SwitchForecast(loop.plant, plant_context) if switch_forecast else None
    if forecast is not None:
        forecast.observe(context.get_time())
    for t, knot, sample in sample_schedule(loop.feedforward.knots, end_time, sample_period):
        if forecast is not None:
            for _ in range(FORECAST_STOPS):
                stop = forecast.stop_before(context.get_time(), t, witness_isolation)
                if stop is None:
                    break
                simulator.AdvanceTo(stop)
                stats["forecast_stops"] += 1
                forecast.observe(stop)
        simulator.AdvanceTo(t)
        if knot is not None:
            loop.feedforward.SetSegment(source_context, knot)
            if loop.plant.ResolveIfInconsistent(plant_context):
                # Modes changed outside an event: the Simulator must re-read the witnesses.
                collect()
                simulator.Initialize(InitializeParams(suppress_initialization_events=True))
                integ.set_target_accuracy(accuracy)
                stats["reinitializations"] += 1
        if forecast is not None:
            forecast.observe(t)
        if sample:
            publish()
    collect()
    wall = time.perf_counter() - wall
    t, data = loop.signals(context)
    return t, data, stats, wall


def simulate_plan(scenario: Scenario, plan: Plan, gains: PIGains | None = None,
                  friction_variation: float = 0.0, seed: int = 0, *, settle: float = SETTLE,
                  accuracy: float = ACCURACY, max_step: float = MAX_STEP,
                  witness_isolation: float = WITNESS_ISOLATION, exact_rope_reaction: bool | None = None, sample_period: float = SAMPLE_PERIOD,
                  friction: SimFrictionLaws | None = None, meshcat=None, switch_forecast: bool = True,
                  realtime_rate: float = 0.0, gains_source: str | None = None,
                  rest_hold: float | None = None) -> Simulation:
    """Closed-loop simulation of ``plan`` on ``scenario``'s crane; see the module docstring.

    ``gains=None``: the default gains of ``scenario``'s crane (``default_gains.py``, a
    pole-placement rule). ``extras["gains"]`` holds the gains used, ``extras["gains_source"]``
    where they came from (``gains_source``, else "default rule ..." or "given by the caller").
    ``rest_hold`` [m]: hold each axis's integrator within this error band after the plan's
    end (:class:`controller.RestHold`, an option; None = the paper's PI).

    ``meshcat``: watch the run live in this Meshcat (see :func:`build_closed_loop`).
    ``switch_forecast``: stop short of predicted mode switches (see :func:`run_closed_loop`).
    ``realtime_rate``: pace the run to this multiple of real time (0: as fast as possible).

    Returns the FORMAT.md simulation with metrics and extras (reference, u_ff, u_fb, planned
    payload, friction, modes, stick-slip events, settings, versions).
    """
    if gains_source is None:
        gains_source = f"default for this crane ({RULE})" if gains is None else "given by the caller"
    loop = build_closed_loop(scenario, plan, gains, friction=friction, meshcat=meshcat,
                             friction_variation=friction_variation, seed=seed,
                             exact_rope_reaction=exact_rope_reaction, rest_hold=rest_hold)
    end_time = plan.duration + float(settle)
    t, data, stats, wall = run_closed_loop(loop, end_time, accuracy=accuracy, max_step=max_step,
                                           witness_isolation=witness_isolation, sample_period=sample_period,
                                           switch_forecast=switch_forecast, realtime_rate=realtime_rate)
    data["payload"] = payload_position_from_state(data["state"])
    data["command"] = data["feedforward"] + data["feedback"]
    planned = plan.derivatives_at(t)[..., 0]
    events = loop.plant.events
    metrics = compute_metrics(scenario, t, data["state"], data["payload"], planned, data["applied"],
                              data["command"], data["error"], plan.duration, events,
                              final_modes=[int(m) for m in data["mode"][-1]], modes=data["mode"])
    metrics["solver"] = {"integrator": INTEGRATOR, "accuracy": accuracy, "max_step": max_step,
                         "witness_isolation": witness_isolation,
                         "sample_period": sample_period, "settle": float(settle),
                         "steps": int(stats["steps"]),
                         "derivative_evaluations": int(stats["derivative_evaluations"]),
                         "reinitializations": int(stats["reinitializations"]),
                         "switch_forecast": bool(switch_forecast),
                         "forecast_stops": int(stats["forecast_stops"]),
                         "mode_switches": len(events), "wall_time": wall,
                         "real_time_factor": end_time / wall if wall > 0 else float("inf")}
    gains = loop.controller.gains
    extras = {
        "reference": data["reference"], "u_ff": data["feedforward"], "u_fb": data["feedback"],
        "u_command": data["command"], "planned_payload": planned, "friction": data["friction"],
        "modes": data["mode"].astype(np.int8),
        "switch_events": np.array([[e[0], *e[1], *e[2]] for e in events], dtype=float).reshape(-1, 7),
        "scenario": np.array(scenario.source_text), "plan_model": np.array(plan.model),
        "friction_variation": np.array(float(friction_variation)), "seed": np.array(int(seed)),
        "gains": np.array(json.dumps(gains.to_dict(), sort_keys=True)),
        "gains_source": np.array(str(gains_source)),
        "rest_hold": np.array(float("nan") if rest_hold is None else float(rest_hold)),
        "sample_period": np.array(float(sample_period)), "settle": np.array(float(settle)),
        "plan_duration": np.array(plan.duration),
        "exact_rope_reaction": np.array(bool(loop.plant.exact_rope_reaction)),
        "v_eps": np.array(plan_v_eps(plan)),
        "versions": np.array(_versions_json()),
    }
    return Simulation(t=t, states=data["state"], forces=data["applied"], payload=data["payload"],
                      metrics=metrics, extras=extras)
