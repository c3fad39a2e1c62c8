"""The planner's :class:`~.replanner.Replanner` as the closed loop's replan callable
(``simulate --replan HZ``, ``study --replan HZ``), set up the one way both use it."""

from __future__ import annotations

import math

from ..files import Plan
from ..scenario import Scenario
from .replanner import ReplanOptions, Replanner


def loop_replanner(scenario: Scenario, plan: Plan, hz: float, budget: float | None = None, *,
                   enforce_budget: bool = False, learn_friction: bool = False,
                   continuity: str = "state", force_bias: bool = False) -> Replanner:
    """A :class:`Replanner` of ``plan`` (made for ``scenario``) replanning at ``hz`` [1/s].

    Its own CPU budget (``budget`` [s], default one period) is enforced only with
    ``enforce_budget`` (the run then depends on the machine's speed); otherwise the
    simulator counts the misses against the budget and every solved replan is used.
    ``learn_friction``: the replans plan with the dry friction estimated from the run
    (``ReplanOptions.learn_friction``). ``continuity``: what a replan's start takes over from
    the plan in effect (``ReplanOptions.continuity``). ``force_bias``: the replans leave the PI
    the force it adds (``ReplanOptions.force_bias``)."""
    period = 1.0 / float(hz)
    limit = (period if budget is None else float(budget)) if enforce_budget else math.inf
    options = ReplanOptions(period=period, budget=limit, learn_friction=bool(learn_friction), continuity=continuity,
                            force_bias=bool(force_bias))
    return Replanner(scenario, plan, options)
