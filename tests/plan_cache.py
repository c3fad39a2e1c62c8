"""One cache of verified plans of the built-in scenarios for the whole test session.

Planning costs seconds to a minute per solve on 2 cores; tests that only need *a* real
plan share these instead of solving again (the planning tests fill it first).
"""

from __future__ import annotations

from drake_crane.files import Plan

_PLANS: dict[tuple, Plan] = {}


def solved_plan(name: str, model: str, friction_uncertainty: float = 0.0) -> Plan:
    """The verified plan of built-in scenario ``name`` with ``model`` (seed 0), solved once;
    robust to a dry-friction band ``friction_uncertainty`` if it is > 0."""
    from drake_crane.planning import plan_trajectory
    from drake_crane.scenario import load_scenario

    key = (name, model) if friction_uncertainty == 0 else (name, model, float(friction_uncertainty))
    if key not in _PLANS:
        result = plan_trajectory(load_scenario(name), model, seed=0, progress=None,
                                 friction_uncertainty=friction_uncertainty)
        assert result.success, result.summary()
        _PLANS[key] = result.plan
    return _PLANS[key]


def remember(name: str, model: str, plan: Plan) -> None:
    """Add a plan made another way (e.g. through the CLI) with the same settings."""
    _PLANS[(name, model)] = plan
