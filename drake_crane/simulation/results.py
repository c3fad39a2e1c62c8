"""``simulate_plan``: build the closed loop, run it and package the FORMAT.md simulation
(metrics, solver statistics, extras, versions). The entry point of the simulator."""

from __future__ import annotations

import dataclasses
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
from .metrics import RunSignals, compute_metrics, replan_metrics
from .options import SimulationOptions
from .replanning import Replan
from .runner import run_closed_loop


def simulate_plan(scenario: Scenario, plan: Plan, gains: PIGains | None = None,
                  options: SimulationOptions | None = None, *, friction: SimFrictionLaws | None = None,
                  meshcat=None, replan: Replan | None = None, **overrides) -> Simulation:
    """Run a plan in closed loop on the scenario's crane (``drake-crane simulate``).

    The crane with the complete position- and direction-dependent friction and true stick-slip,
    PI control with anti-windup on x_t, y_t and L, and the plan's feedforward, as one Drake
    diagram, until ``settle`` seconds after the plan's end (docs/SIMULATION.md).

    Args:
        scenario: The crane to simulate (its friction is the truth the plan is judged by).
        plan: The plan to run.
        gains: The PI gains (None: the crane's default gains for the payload mass the
            controller knows, ``default_gains.default_gains_for_run``: the load's with
            ``feedforward="lift"``, the plan's nominal mass with ``"plan"``;
            ``extras["gains"]`` and ``extras["gains_source"]`` record which).
        options: How to simulate (default: ``SimulationOptions()``): friction variation and
            seed, settling time [s], the integrator, ``rest_hold`` [m], another payload mass
            [kg] and what the feedforward knows of it (:class:`~.options.SimulationOptions`).
        friction: Friction laws that replace the simulator's altogether.
        meshcat: Watch the run live in this Meshcat (paced by ``options.realtime_rate``).
        replan: A :class:`~.replanning.Replan` callable, ``replan(state, t) -> Plan | None``
            (the planner's replanner or retimer), called at ``options.replan_hz`` (both or
            neither). The options it sets up are applied where the caller left them unset
            (:meth:`~.options.SimulationOptions.resolved`): with the planner's
            ``Retimer`` (``drake_crane.planning.retimer``) the run settles the retimer's
            ``longest_extension`` longer and damps the sway, as ``simulate --retime``.
        **overrides: Fields of ``options`` to replace, as a shorthand:
            ``simulate_plan(s, plan, friction_variation=0.5, seed=11)``.

    Returns:
        The simulation: samples ``t`` [s], ``states``, applied ``forces`` [N], ``payload``
        positions [m], ``metrics`` (collisions, rest, tracking errors [m], saturation [s], ...)
        and ``extras`` (reference, feedforward and feedback forces, friction, modes, stick-slip
        events, settings, versions).

    Raises:
        TypeError: ``options`` is not a ``SimulationOptions``, or an override names no field.
        ValueError: ``replan`` without ``options.replan_hz`` or the other way round.
        OptionError: (a :class:`~drake_crane.errors.UserInputError`) an option out of range.

    A payload mass outside the plan's range is simulated with a ``UserWarning``.

    Pushes (``options.pushes``, :class:`~.disturbances.Push`): instantaneous changes of the
    payload's velocity (``disturbances.py``), listed in ``extras["pushes"]`` as rows
    (T, dv_x, dv_y, dv_z).

    A goal the operator moves (``options.new_goal``, :class:`~.disturbances.GoalMove`, with
    replanning): ``replan.set_goal(goal, t)`` at the first tick at or after its time; the goal
    metrics (``final``, ``settling``) are against the new goal; ``extras["new_goal"]`` is
    (T, x, y, z).

    Replanning (``replan`` with ``options.replan_hz``, ``replanning.py``): each new plan takes
    effect one period after the state it was planned from was measured; ``replan_budget`` [s]
    of CPU per call (default one period) is counted, not enforced. Adds ``metrics["replan"]``,
    ``extras["replan_calls"]`` (rows: tick, when its plan takes effect, CPU time [s], 1 if it
    returned a plan) and ``extras["replan_switches"]`` (when each new plan took effect [s]); the
    tracking metrics and ``planned_payload`` then follow the plan in effect, and
    ``plan_duration`` is the end of the last plan's move.
    """
    if options is not None and not isinstance(options, SimulationOptions):
        raise TypeError(f"options must be a SimulationOptions, got {type(options).__name__}")
    options = (options or SimulationOptions()).replace(**overrides).resolved(replan)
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
                             planning_scenario=planning, replan=replan)
    end_time = plan.duration + float(options.settle)
    t, data, stats, wall = run_closed_loop(loop, end_time, options)
    data["payload"] = payload_position_from_state(data["state"])
    data["command"] = data["feedforward"] + data["feedback"]
    planned, move_end = planned_payload(plan, loop, t)
    events = loop.plant.events
    judged = scenario  # the goal metrics: against a goal the operator moved, if any
    if options.new_goal is not None:
        judged = dataclasses.replace(scenario, goal=list(options.new_goal.goal))
    run = RunSignals(t, data["state"], data["payload"], planned, data["applied"], data["command"], data["error"],
                     events, final_modes=[int(m) for m in data["mode"][-1]], modes=data["mode"],
                     friction=data["friction"])
    metrics = compute_metrics(judged, run, move_end, settle_tolerance=float(options.settle_tol))
    metrics["solver"] = _solver_statistics(options, stats, len(events), wall, end_time)
    metrics["controller"] = loop.controller.describe()  # the exact gains, anti-windup and limits
    if loop.sway_damping is not None:
        metrics["controller"]["sway_damping"] = loop.sway_damping.describe()
    extras = _extras(scenario, plan, loop, options, data, planned, move_end, events, gains_source, mode)
    if loop.replanning is not None:
        metrics["replan"], more = replan_results(loop.replanning)
        extras.update(more)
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
            move_end: float, events: list, gains_source: str, mode: str | None) -> dict:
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
        "plan_duration": np.array(move_end),
        "exact_rope_reaction": np.array(bool(loop.plant.exact_rope_reaction)),
        "v_eps": np.array(plan_v_eps(plan)),
        "versions": np.array(json.dumps(versions(), sort_keys=True)),
        "payload_mass": np.array(float(scenario.crane.mass_payload)),
        "feedforward": np.array(mode or "plan"),
    }
    if options.sway_damping:
        extras["sway_damping"] = np.array(float(options.sway_damping))
    if options.new_goal is not None:
        extras["new_goal"] = np.array([options.new_goal.time, *options.new_goal.goal], dtype=float)
    if options.pushes:
        extras["pushes"] = np.array([[p.time, *p.velocity] for p in options.pushes], dtype=float).reshape(-1, 4)
    if plan.payload_mass is not None:
        extras["plan_payload_mass"] = np.array(plan.payload_mass, float)
    return extras


def planned_payload(plan: Plan, loop, t: np.ndarray) -> tuple[np.ndarray, float]:
    """The planned payload (M, 3) [m] at the sample times ``t`` [s] and the end of the move
    [s]: the plan's, or with replanning the plan in effect at each sample's (right-continuous
    at the switches) and the last one's end."""
    if loop.replanning is None:
        return plan.derivatives_at(t)[..., 0], plan.duration
    switches = loop.replanning.switches
    which = np.searchsorted([s.start for s in switches], t, side="right") - 1
    planned = np.empty((len(t), 3))
    for i, scheduled in enumerate(switches):
        mine = which == i
        planned[mine] = scheduled.plan.derivatives_at(t[mine] - scheduled.start)[..., 0]
    return planned, switches[-1].end


def replan_results(system) -> tuple[dict, dict]:
    """``metrics["replan"]`` and the replanning extras of a run (see :func:`simulate_plan`)
    from its :class:`~.replanning.ReplanningSystem`."""
    records, replanning = system.records, system.replanning
    metrics = replan_metrics([r.solve_time for r in records], [r.replanned for r in records],
                             len(system.switches) - 1, replanning.hz, replanning.cpu_budget)
    calls = np.array([[r.time, r.effective, r.solve_time, float(r.replanned)] for r in records], float)
    return metrics, {"replan_calls": calls.reshape(-1, 4),
                     "replan_switches": np.array([s.start for s in system.switches[1:]], float)}
