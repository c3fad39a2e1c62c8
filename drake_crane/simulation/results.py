"""``simulate_plan``: build the closed loop, run it and package the FORMAT.md simulation
(metrics, solver statistics, extras, versions). The entry point of the simulator."""

from __future__ import annotations

import json

import numpy as np

from ..dynamics import payload_position_from_state
from ..files import Plan, Simulation, versions
from ..scenario import Scenario
from .closed_loop import INTEGRATOR, build_closed_loop, plan_scenario
from .controller import PIGains
from .default_gains import default_gains_for_run
from .feedforward import carry_payload, plan_v_eps
from .friction_law import SimFrictionLaws
from .metrics import compute_metrics
from .options import SimulationOptions
from .runner import run_closed_loop


def simulate_plan(scenario: Scenario, plan: Plan, gains: PIGains | None = None,
                  options: SimulationOptions | None = None, *, friction: SimFrictionLaws | None = None,
                  meshcat=None, **overrides) -> Simulation:
    """Closed-loop simulation of ``plan`` on ``scenario``'s crane; see the module docstring.

    ``options`` (default :class:`~.options.SimulationOptions`) says how; keyword ``overrides``
    of its fields are a shorthand: ``simulate_plan(s, plan, friction_variation=0.5, seed=11)``
    runs with ``SimulationOptions(friction_variation=0.5, seed=11)``; an unknown keyword is a
    ``TypeError``.

    ``friction_variation`` p (a fraction, 0..1.5) with ``seed``: the simulated dry friction
    differs from the scenario's by up to p of it at every position (``uncertainty.py``);
    ``friction`` replaces the simulator's friction laws altogether.
    ``settle`` [s]: simulated time after the plan's end; ``accuracy`` (relative), ``max_step``
    [s], ``witness_isolation`` [s] and ``sample_period`` [s] (of the logged samples) set the
    integrator.

    ``gains=None``: the default gains of ``scenario``'s crane (``default_gains.py``, a
    pole-placement rule) for the payload mass the controller knows
    (:func:`default_gains.default_gains_for_run`). ``extras["gains"]`` holds the gains used,
    ``extras["gains_source"]`` where they came from (``gains_source``, else "default for this
    crane carrying ... kg ..." or "given by the caller").
    ``rest_hold`` [m]: hold each axis's integrator within this error band after the plan's
    end (:class:`controller.RestHold`, an option; None = the paper's PI).

    ``meshcat``: watch the run live in this Meshcat (see :func:`build_closed_loop`).
    ``switch_forecast``: stop short of predicted mode switches (see :func:`run_closed_loop`).
    ``realtime_rate``: pace the run to this multiple of real time (0: as fast as possible).

    ``payload_mass`` M [kg]: the simulated crane carries M instead of its ``mass_payload``;
    ``feedforward`` then says what the feedforward knows: ``"lift"`` (default) recomputes it
    for M from the plan's flat trajectory (:func:`feedforward.feedforward_for_mass`), ``"plan"``
    feeds the plan's stored one (its nominal mass: the operator does not know the load). The
    default gains follow the same knowledge (the rule for the load M, or for the plan's
    nominal mass). A mass
    outside the plan's range is simulated with a ``UserWarning``
    (:func:`feedforward.payload_mass_warning`).

    Returns the FORMAT.md simulation with metrics and extras (reference, u_ff, u_fb, planned
    payload, friction, modes, stick-slip events, settings, versions).
    """
    if options is not None and not isinstance(options, SimulationOptions):
        raise TypeError(f"options must be a SimulationOptions, got {type(options).__name__}")
    options = (options or SimulationOptions()).replace(**overrides)
    planning = plan_scenario(plan, scenario)
    source = "given by the caller"
    if gains is None:
        gains, source = default_gains_for_run(scenario, planning.crane.mass_payload, options.payload_mass,
                                              options.feedforward)
    gains_source = options.gains_source or source
    mode = None
    if options.payload_mass is not None or options.feedforward is not None:
        scenario, planning, _, mode = carry_payload(plan, scenario, planning, options.payload_mass,
                                                    options.feedforward)
    loop = build_closed_loop(scenario, plan, gains, options, friction=friction, meshcat=meshcat,
                             planning_scenario=planning)
    end_time = plan.duration + float(options.settle)
    t, data, stats, wall = run_closed_loop(loop, end_time, options)
    data["payload"] = payload_position_from_state(data["state"])
    data["command"] = data["feedforward"] + data["feedback"]
    planned = plan.derivatives_at(t)[..., 0]
    events = loop.plant.events
    metrics = compute_metrics(scenario, t, data["state"], data["payload"], planned, data["applied"],
                              data["command"], data["error"], plan.duration, events,
                              final_modes=[int(m) for m in data["mode"][-1]], modes=data["mode"],
                              settle_tolerance=float(options.settle_tol))
    metrics["solver"] = _solver_statistics(options, stats, len(events), wall, end_time)
    metrics["controller"] = loop.controller.describe()  # the exact gains, anti-windup and limits
    extras = _extras(scenario, plan, loop, options, data, planned, events, gains_source, mode)
    return Simulation(t=t, states=data["state"], forces=data["applied"], payload=data["payload"],
                      metrics=metrics, extras=extras)


def _solver_statistics(options: SimulationOptions, stats: dict, mode_switches: int, wall: float,
                       end_time: float) -> dict:
    """The integrator's settings and counts, wall time [s] and real-time factor of a run."""
    return {"integrator": INTEGRATOR, "accuracy": options.accuracy, "max_step": options.max_step,
            "witness_isolation": options.witness_isolation,
            "sample_period": options.sample_period, "settle": float(options.settle),
            "steps": int(stats["steps"]),
            "derivative_evaluations": int(stats["derivative_evaluations"]),
            "reinitializations": int(stats["reinitializations"]),
            "switch_forecast": bool(options.switch_forecast),
            "forecast_stops": int(stats["forecast_stops"]),
            "mode_switches": mode_switches, "wall_time": wall,
            "real_time_factor": end_time / wall if wall > 0 else float("inf")}


def _extras(scenario: Scenario, plan: Plan, loop, options: SimulationOptions, data: dict, planned: np.ndarray,
            events: list, gains_source: str, mode: str | None) -> dict:
    """The FORMAT.md extras of a run: its signals, settings, gains and versions."""
    extras = {
        "reference": data["reference"], "u_ff": data["feedforward"], "u_fb": data["feedback"],
        "u_command": data["command"], "planned_payload": planned, "friction": data["friction"],
        "modes": data["mode"].astype(np.int8),
        "switch_events": np.array([[e[0], *e[1], *e[2]] for e in events], dtype=float).reshape(-1, 7),
        "scenario": np.array(scenario.source_text), "plan_model": np.array(plan.model),
        "friction_variation": np.array(float(options.friction_variation)), "seed": np.array(int(options.seed)),
        "gains": np.array(json.dumps(loop.controller.gains.to_dict(), sort_keys=True)),
        "gains_source": np.array(str(gains_source)),
        "rest_hold": np.array(float("nan") if options.rest_hold is None else float(options.rest_hold)),
        "sample_period": np.array(float(options.sample_period)), "settle": np.array(float(options.settle)),
        "plan_duration": np.array(plan.duration),
        "exact_rope_reaction": np.array(bool(loop.plant.exact_rope_reaction)),
        "v_eps": np.array(plan_v_eps(plan)),
        "versions": np.array(json.dumps(versions(), sort_keys=True)),
        "payload_mass": np.array(float(scenario.crane.mass_payload)),
        "feedforward": np.array(mode or "plan"),
    }
    if plan.payload_mass is not None:
        extras["plan_payload_mass"] = np.array(plan.payload_mass, float)
    return extras
