"""One cache of verified plans of the built-in scenarios for the whole test session.

Planning costs seconds to a minute per solve on 2 cores; tests that only need *a* real
plan share these instead of solving again (the planning tests fill it first).
"""

from __future__ import annotations

from drake_crane.io import Plan

_PLANS: dict[tuple[str, str], Plan] = {}


def solved_plan(name: str, model: str) -> Plan:
    """The verified plan of built-in scenario ``name`` with ``model`` (seed 0), solved once."""
    from drake_crane.planning import plan_trajectory
    from drake_crane.scenario import load_scenario

    key = (name, model)
    if key not in _PLANS:
        result = plan_trajectory(load_scenario(name), model, seed=0, progress=None)
        assert result.success, result.summary()
        _PLANS[key] = result.plan
    return _PLANS[key]


def remember(name: str, model: str, plan: Plan) -> None:
    """Add a plan made another way (e.g. through the CLI) with the same settings."""
    _PLANS[(name, model)] = plan
