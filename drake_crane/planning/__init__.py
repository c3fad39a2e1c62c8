"""Trajectory planning: RRT* initial guess, the flat NLP (Drake + IPOPT), dense re-check.

Public entry point: :func:`plan_trajectory` (returns a :class:`PlanResult`), tuned by a
:class:`PlannerOptions`.
"""

from .options import PlannerOptions, StageTuning, load_planner_options
from .planner import PlanResult, plan_trajectory
from .recheck import RecheckReport, recheck

__all__ = ["PlanResult", "PlannerOptions", "StageTuning", "load_planner_options", "plan_trajectory", "RecheckReport",
           "recheck"]
