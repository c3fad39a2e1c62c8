"""The study's tasks: plain functions a Dask worker runs, taking and returning plain data.

A task carries the scenario as YAML text and plans and simulations as the bytes of their
files (FORMAT.md), never Drake objects: a worker on another machine rebuilds everything it
needs from them. Plan failures are raised as :class:`~drake_crane.errors.PlanningFailed`
(which pickles), so the study reports them like ``drake-crane plan`` does.
"""

from __future__ import annotations

import functools
import time
from typing import TYPE_CHECKING

from ..errors import PlanningFailed
from ..files import Plan, Simulation, load_plan, load_simulation, npz_bytes
from ..notices import recorded_warnings
from ..scenario import Scenario, scenario_from_text
from ..simulation.controller import PIGains

if TYPE_CHECKING:  # imported where used: a worker loads the planner only to plan
    from ..planning.options import PlannerOptions

WARNINGS_KEY = "warnings"  # a sweep row's caught warnings, taken off before the row is written


@functools.lru_cache(maxsize=16)
def _scenario(text: str) -> Scenario:
    return scenario_from_text(text)


@functools.lru_cache(maxsize=16)
def _plan(content: bytes) -> Plan:
    return load_plan("<plan file>", content)


def _gains(tuning) -> PIGains | None:
    """The PI gains of a tuning result, a gains dict (``PIGains.to_dict``), or None: the
    simulator's default gains of each run (``default_gains.default_gains_for_run``)."""
    if tuning is None:
        return None
    if isinstance(tuning, dict):
        return PIGains.from_dict(tuning)
    return tuning.gains


def precheck(scenario: Scenario, model: str, options: PlannerOptions) -> None:
    """Raise :class:`PlanningFailed` now (milliseconds, before any cluster starts) if the limits
    are infeasible for ``model`` at the fixed start/goal knots or for the friction band: the
    same pre-checks :func:`~drake_crane.planning.plan_trajectory` runs before its guess."""
    from ..friction import friction_laws
    from ..planning.planner import path_spec
    from ..planning.precheck import check_feasibility

    check_feasibility(scenario, friction_laws(scenario, model), path_spec(options, scenario))


def plan_task(scenario_text: str, model: str, seed: int, options: PlannerOptions) -> dict:
    """Plan with ``model`` and ``options``; returns ``{"model", "T", "solve_time", "file": plan
    file bytes}``."""
    from ..planning import plan_trajectory
    from ..planning.guess_path import GuessFailed

    began = time.perf_counter()
    scenario = _scenario(scenario_text)
    try:
        result = plan_trajectory(scenario, model, options, seed=seed, progress=None)
    except GuessFailed as e:
        raise PlanningFailed(f"{scenario.name}: no initial guess for the {model} plan: {e}") from None
    if not result.plan.success:
        raise PlanningFailed(f"{scenario.name}: the {model} plan failed: {result.summary()}")
    return {"model": model, "T": result.plan.duration, "solve_time": result.plan.solve_time,
            "file": npz_bytes(result.plan.to_arrays()), "elapsed": time.perf_counter() - began}


def tune_task(scenario_text: str, nfm_plan: dict, max_evaluations: int):
    """PI gains by summed IAE + feedback effort on the NFM plan (:func:`drake_crane.study.tuning.tune_gains`)."""
    from .tuning import tune_gains

    return tune_gains(_scenario(scenario_text), _plan(nfm_plan["file"]), max_evaluations=max_evaluations)


def nominal_task(scenario_text: str, plan: dict, tuning) -> dict:
    """The plan in the nominal CM simulator; returns ``{"model", "file": simulation bytes}``."""
    from ..simulation import simulate_plan

    began = time.perf_counter()
    sim = simulate_plan(_scenario(scenario_text), _plan(plan["file"]), _gains(tuning))
    return {"model": plan["model"], "file": npz_bytes(sim.to_arrays()), "elapsed": time.perf_counter() - began}


def sweep_task(scenario_text: str, plan: dict, tuning, labels: dict, run: int, variation: float,
               seed: int, payload_mass: float | None = None, feedforward: str | None = None,
               replan_hz: float | None = None, loop: str = "replan") -> dict:
    """One robustness run: the plan with the simulator's dry friction perturbed by
    ``variation`` (seeded), carrying ``payload_mass`` [kg] with that ``feedforward`` mode if given
    (``simulate_plan``), with ``loop`` called at ``replan_hz`` if given: ``"replan"``, the
    planner's replanner (its budget counted, not enforced: the run is the same on any
    machine), or ``"retime"``, the path-velocity retimer (which sets up its run as with ``simulate
    --retime``: the settling time after the slowest retimed move would end, the sway damping;
    :meth:`~drake_crane.simulation.options.SimulationOptions.resolved`); returns its
    :func:`record` with ``labels`` in front."""
    from ..simulation import simulate_plan

    began = time.perf_counter()
    scenario, loaded = _scenario(scenario_text), _plan(plan["file"])
    replan = None if replan_hz is None else _loop(loop, scenario, loaded, replan_hz)
    with recorded_warnings() as caught:  # summarized once per study (runner), not per run
        sim = simulate_plan(scenario, loaded, _gains(tuning), friction_variation=variation, seed=seed,
                            payload_mass=payload_mass, feedforward=feedforward, replan=replan, replan_hz=replan_hz)
    row = record(labels, plan["model"], run, variation, seed, sim)
    if caught:
        row[WARNINGS_KEY] = caught
    if payload_mass is not None:
        row["payload_mass"] = float(sim.extras["payload_mass"])
        row["feedforward"] = str(sim.extras["feedforward"])
    if replan_hz is not None and loop == "retime":
        row.update(retime_fields(sim.metrics["replan"], replan),
                   sway_damping=float(sim.extras.get("sway_damping", 0.0)))  # the gain the run used
    elif replan_hz is not None:
        row.update(replan_fields(sim.metrics["replan"]))
    row["wall_time"] = time.perf_counter() - began
    return row


def _loop(loop: str, scenario: Scenario, plan: Plan, hz: float):
    """The run's replan callable for ``loop``."""
    from ..simulation.closed_loop import plan_scenario

    if loop == "retime":
        from ..planning.retimer import Retimer

        return Retimer(plan_scenario(plan, scenario), plan)
    if loop != "replan":
        raise ValueError(f"loop must be 'replan' or 'retime', got {loop!r}")
    from ..planning.loop_replanner import loop_replanner

    return loop_replanner(plan_scenario(plan, scenario), plan, hz)


def replan_fields(block: dict) -> dict:
    """A replanning run's row fields from its ``metrics["replan"]`` (times in seconds)."""
    return {"replan_hz": float(block["hz"]), "replan_count": int(block["count"]),
            "replan_solve_time_median": block["solve_time_median"], "replan_solve_time_p99": block["solve_time_p99"],
            "replan_misses": int(block["misses"]), "replan_failures": int(block["failures"]),
            "replan_switches": int(block["switches"]), "replan_budget": float(block["budget"])}


def retime_fields(block: dict, retimer) -> dict:
    """A retimed run's row fields from its ``metrics["replan"]`` and its
    :class:`~drake_crane.planning.retimer.Retimer`: the calls, the retimed plans that took
    effect, CPU per call (seconds), the holds and whether the move was stopped."""
    done = retimer.summary()
    return {"loop": "retime", "replan_hz": float(block["hz"]), "replan_count": int(block["count"]),
            "replan_solve_time_median": block["solve_time_median"], "replan_solve_time_p99": block["solve_time_p99"],
            "replan_switches": int(block["switches"]), "retime_holds": int(done["holds"]),
            "retime_stopped": done["stopped_at"] is not None}


def simulation_from(result: dict) -> Simulation:
    return load_simulation("<simulation file>", result["file"])


def held_axes(metrics: dict) -> str | None:
    """The axes held by dry friction at their force limit at the end, joined by ``+`` (``x``,
    ``x+y``; empty when none is; None for metrics without the ``force_limited`` block)."""
    block = metrics.get("force_limited")
    if block is None:
        return None
    return "+".join(name for name, a in block["axes"].items() if a["held_at_end"])


def record(labels: dict, model: str, run: int, variation: float, seed: int, sim: Simulation) -> dict:
    """One sweep run as a flat, self-describing JSON row (labels: scenario, variant, ...)."""
    m = sim.metrics
    col = m["collisions"]
    stop = m["stop_time"]
    return {
        **labels, "model": model, "run": int(run), "variation": float(variation),
        "seed": int(seed), "collision": bool(col["any"]),
        "payload_collision_samples": col["payload"]["samples"],
        "rope_collision_samples": col["rope"]["samples"],
        "max_penetration": max(col["payload"]["max_depth"], col["rope"]["max_depth"]),
        "stop_time": stop["crane"], "stop_time_trolley": stop["trolley"], "stop_time_rope": stop["rope"],
        "rest_state": m.get("rest", {}).get("state"),  # at rest / creeping / hunting / moving
        "goal_error": m["final"]["goal_error"],  # the final rest point's distance to the goal [m]
        "force_limited": held_axes(m),
        "residual_oscillation": m["residual_oscillation"],
        "max_tracking_error": m["tracking"]["max"], "rms_tracking_error": m["tracking"]["rms"],
        "saturation_x": m["saturation_time"]["x"], "saturation_y": m["saturation_time"]["y"],
        "saturation_hoist": m["saturation_time"]["hoist"],
        "iae_sum": float(sum(m["iae"].values())),
        "real_time_factor": m.get("solver", {}).get("real_time_factor"),
    }
