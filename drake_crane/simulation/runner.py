"""The runner of the closed loop (:func:`run_closed_loop`): it advances Drake's
``Simulator`` sample by sample over the plan's knots (:func:`sample_schedule`), switches
the feedforward to the next piece and re-checks the plant's stick modes at each knot, and
stops short of predicted mode switches (:class:`_SwitchForecast`). The choices and their
measurements are in ``closed_loop.py``'s docstring.

A plain ``Simulator(loop.diagram).AdvanceTo(T)`` does *not* run this loop: without the
runner the feedforward stays on its first piece (no knot switches) and no mode re-check
follows a jump of u_ff. Use :func:`run_closed_loop` or
:func:`~drake_crane.simulation.simulate_plan`.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np
from pydrake.systems.analysis import InitializeParams, ResetIntegratorFromFlags, Simulator

from .closed_loop import _ISOLATION_SCALE, FORECAST_LEAD, FORECAST_STOPS, INTEGRATOR, ClosedLoop
from .options import SAMPLE_PERIOD, SimulationOptions
from .stick_slip import StickSlipCranePlant

EVENT_MERGE = 1e-9  # [s] a stop this close to an event time is moved onto it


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


def with_event_stops(schedule: list[tuple[float, int | None, bool]], times: Sequence[float]
                     ) -> list[tuple[float, int | None, bool]]:
    """``schedule`` with a recorded stop at each of ``times`` [s] (pushes, replanning ticks)
    up to its end. A stop within ``EVENT_MERGE`` of an event time moves onto it (a knot a
    rounding away from a tick: one stop, at the tick, switching the piece there)."""
    if not times:
        return schedule
    stops = list(schedule)
    known = np.array([t for t, _, _ in stops])
    end = known[-1]
    for e in sorted({float(e) for e in times}):
        if e > end + EVENT_MERGE:
            continue
        near = int(np.argmin(np.abs(known - e)))
        if abs(known[near] - e) <= EVENT_MERGE:
            stops[near] = (e, stops[near][1], True)
            known[near] = e
        else:
            stops.append((e, None, True))
    return sorted(stops, key=lambda stop: stop[0])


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

    def forget(self) -> None:
        """Drop the terms seen at the previous stop (the state jumped: no secant across it)."""
        self._last = None

    def stop_before(self, now: float, target: float, isolation: float) -> float | None:
        """Where to stop before advancing to ``target`` (None: go straight there): a lead
        of FORECAST_LEAD times the predicted gap (at least ``isolation``) short of the
        predicted switch, or ``isolation`` past it once it is within two isolation windows
        (then Drake isolates it from a bracket of a few windows)."""
        gap = self.time - now
        stop = self.time - max(FORECAST_LEAD * gap, isolation) if gap > 2.0 * isolation else self.time + isolation
        return stop if now < stop < target - isolation else None


class _Stepper:
    """The Simulator of a closed loop and what the runner does at its stops: advance (with
    the switch forecast's stops), switch the feedforward's piece and re-check the modes,
    handle the events due now, publish the loggers. Counts the solver statistics."""

    def __init__(self, loop: ClosedLoop, options: SimulationOptions, integrator: str):
        self.loop, self.accuracy, self.isolation = loop, options.accuracy, options.witness_isolation
        self.simulator = simulator = Simulator(loop.diagram)
        simulator.set_target_realtime_rate(float(options.realtime_rate))
        ResetIntegratorFromFlags(simulator, integrator, options.max_step)
        self.integ = simulator.get_mutable_integrator()
        self.context = context = simulator.get_mutable_context()
        context.SetAccuracy(options.witness_isolation / _ISOLATION_SCALE)
        self.plant_context = loop.plant.GetMyMutableContextFromRoot(context)
        self.source_context = loop.feedforward.GetMyMutableContextFromRoot(context)
        loop.plant.SetRestState(self.plant_context, loop.initial_payload)
        loop.feedforward.SetSegment(self.source_context, 0)
        loop.plant.ClearEvents()
        if loop.replanning is not None:
            loop.replanning.ClearRecords()
        self.stats = {"steps": 0, "derivative_evaluations": 0, "reinitializations": 0, "forecast_stops": 0}
        self.published = [(system, system.GetMyContextFromRoot(context)) for system in loop.publishers]
        self.forecast = _SwitchForecast(loop.plant, self.plant_context) if options.switch_forecast else None

    def collect(self) -> None:
        self.stats["steps"] += self.integ.get_num_steps_taken()
        self.stats["derivative_evaluations"] += self.integ.get_num_derivative_evaluations()

    def publish(self) -> None:
        for system, system_context in self.published:
            system.ForcedPublish(system_context)

    def initialize(self) -> None:
        self.simulator.Initialize()
        self.integ.set_target_accuracy(self.accuracy)  # after Initialize, which copies the context accuracy

    def advance(self, t: float) -> None:
        """To ``t`` [s], stopping short of predicted mode switches on the way."""
        forecast = self.forecast
        if forecast is not None:
            for _ in range(FORECAST_STOPS):
                stop = forecast.stop_before(self.context.get_time(), t, self.isolation)
                if stop is None:
                    break
                self.simulator.AdvanceTo(stop)
                self.stats["forecast_stops"] += 1
                forecast.observe(stop)
        self.simulator.AdvanceTo(t)

    def set_segment(self, k: int) -> None:
        """The feedforward on piece ``k`` from now on; a stuck axis its jump pushed beyond its
        bound breaks away now (then the Simulator re-reads the witnesses)."""
        self.loop.feedforward.SetSegment(self.source_context, k)
        if self.loop.plant.ResolveIfInconsistent(self.plant_context):
            # Modes changed outside an event: the Simulator must re-read the witnesses.
            self.collect()
            self.simulator.Initialize(InitializeParams(suppress_initialization_events=True))
            self.integ.set_target_accuracy(self.accuracy)
            self.stats["reinitializations"] += 1

    def handle_events(self) -> None:
        """The events due now (pushes, replanning ticks), at once: the state after them."""
        self.simulator.AdvancePendingEvents()
        if self.forecast is not None:
            self.forecast.forget()

    def observe(self, t: float) -> None:
        if self.forecast is not None:
            self.forecast.observe(t)


def run_closed_loop(loop: ClosedLoop, end_time: float, options: SimulationOptions | None = None, *,
                    integrator: str = INTEGRATOR) -> tuple[np.ndarray, dict[str, np.ndarray], dict, float]:
    """Simulate from rest to ``end_time`` [s]: returns (t, signals, solver statistics, wall [s]).

    The simulation advances sample by sample (``sample_schedule``): at each knot the
    feedforward source switches to the next piece and the plant re-checks its stick modes
    (a stuck axis whose bound the jump of u_ff exceeded breaks away right there), then the
    logger is published (so a sample at a knot holds the values just after it). With
    ``switch_forecast`` it also stops just short of predicted mode switches (see the module
    docstring; no samples there). Statistics: integrator steps and derivative evaluations,
    re-initializations after a knot check, forecast stops. The integrator's settings, the
    sample period, the forecast and the pace (``realtime_rate`` > 0: that multiple of real
    time, for watching it live) are ``options``'s (default :class:`SimulationOptions`).

    Event times are stops too: the plant's pushes (``StickSlipCranePlant.push_times``) and,
    with replanning, the ticks of ``loop.replanning``. There the runner lets the Simulator
    handle the events at once (``AdvancePendingEvents``, after the knot's switch), so the
    sample recorded there holds the values just after them. When a new plan takes effect at
    a tick, the stops are made anew from its knots (shifted to its start), the feedforward
    starts on its first piece and the run ends ``end_time - plan.duration`` (the settling
    time) after the new plan's end.
    """
    options = options or SimulationOptions()
    sample_period = options.sample_period
    run = _Stepper(loop, options, integrator)
    replanning = loop.replanning
    replan_context = None if replanning is None else replanning.GetMyContextFromRoot(run.context)
    current = None if replanning is None else replanning.scheduled(replan_context)
    knots = loop.feedforward.knots if current is None else current.knots
    settle = end_time - knots[-1]

    def stops(knots: list[float], end: float) -> tuple[list, set]:
        ticks = [] if replanning is None else replanning.tick_times(end)
        events = {e for e in (*loop.plant.push_times, *ticks) if e >= knots[0]}
        return with_event_stops(sample_schedule(knots, end, sample_period), events - {knots[0]}), events

    wall = time.perf_counter()
    run.initialize()
    schedule, events = stops(knots, end_time)
    if 0.0 in events:  # a push or the first tick at the start
        run.handle_events()
    run.publish()
    run.observe(run.context.get_time())
    i = 0
    while i < len(schedule):
        t, knot, sample = schedule[i]
        i += 1
        run.advance(t)
        if knot is not None:
            run.set_segment(knot)
        if t in events:
            run.handle_events()
            if replanning is not None and replanning.scheduled(replan_context) is not current:
                current = replanning.scheduled(replan_context)  # a new plan in effect from t
                schedule, events = stops(current.knots, current.end + settle)
                i = 0
                run.set_segment(0)
        run.observe(t)
        if sample:
            run.publish()
    run.collect()
    wall = time.perf_counter() - wall
    t, data = loop.signals(run.context)
    return t, data, run.stats, wall
