"""Trajectory planning: RRT* initial guess, the flat NLP (Drake + IPOPT), dense re-check.

Public entry point: :func:`plan_trajectory` (returns a :class:`PlanResult`), tuned by a
:class:`PlannerOptions` (from rest or from a crane state, ``initial_state``); the rest of a
move from a measured state: :class:`Replanner` (:class:`ReplanOptions`, :class:`ReplanResult`).
"""

from .options import PlannerOptions, StageTuning, load_planner_options
from .planner import PlanResult, plan_trajectory
from .recheck import RecheckOptions, RecheckReport, recheck
from .replanner import Replanner, ReplanOptions, ReplanResult

__all__ = ["PlanResult", "PlannerOptions", "StageTuning", "load_planner_options", "plan_trajectory", "RecheckReport",
           "RecheckOptions", "recheck", "Replanner", "ReplanOptions", "ReplanResult"]
