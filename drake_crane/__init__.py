"""drake-crane: time-optimal, collision-free, friction-aware trajectories for 3D overhead cranes.

The public Python API (every name is imported on first use, so ``import drake_crane.scenario``
stays light)::

    import drake_crane as dc
    scenario = dc.load_scenario("hoist_over")              # a YAML path or a built-in name
    result = dc.plan_trajectory(scenario, "CM")             # PlanResult: .plan, .success, .T [s]
    sim = dc.simulate_plan(scenario, result.plan)           # Simulation: .t, .states, .metrics
    dc.export(result.plan, "reference.csv", rate=1000.0)    # a table for a controller
    study = dc.study_scenario(scenario, "study/", runs=75)  # CM vs SM vs NFM, tuning, sweep

See examples/tutorial.ipynb and docs/ARCHITECTURE.md.
"""

from __future__ import annotations

from importlib import import_module, metadata

try:
    __version__ = metadata.version("drake-crane")
except metadata.PackageNotFoundError:  # a source tree on PYTHONPATH without an install
    __version__ = "unknown"

#: public name -> the module that defines it
_API = {
    "load_scenario": "scenario", "builtin_scenarios": "scenario", "scenario_from_text": "scenario",
    "Scenario": "scenario",
    "Plan": "files", "Simulation": "files", "load_plan": "files", "save_plan": "files",
    "load_simulation": "files", "save_simulation": "files",
    "plan_trajectory": "planning", "PlanResult": "planning", "PlannerOptions": "planning",
    "Replanner": "planning", "ReplanOptions": "planning", "ReplanResult": "planning",
    "simulate_plan": "simulation", "PIGains": "simulation", "SimulationOptions": "simulation",
    "Push": "simulation", "GoalMove": "simulation",
    "export": "simulation.export", "reference_table": "simulation.export",
    "study_scenario": "study.api", "run_sweep": "study.api", "tune_gains": "study.tuning",
    "DrakeCraneError": "errors", "UserInputError": "errors", "PlanningFailed": "errors",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    """Import a public name from its module on first use (PEP 562)."""
    if name not in _API:
        raise AttributeError(f"module 'drake_crane' has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{_API[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
