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
    """
    options = options or SimulationOptions()
    accuracy, witness_isolation = options.accuracy, options.witness_isolation
    simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(float(options.realtime_rate))
    ResetIntegratorFromFlags(simulator, integrator, options.max_step)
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
    forecast = _SwitchForecast(loop.plant, plant_context) if options.switch_forecast else None
    if forecast is not None:
        forecast.observe(context.get_time())
    for t, knot, sample in sample_schedule(loop.feedforward.knots, end_time, options.sample_period):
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
