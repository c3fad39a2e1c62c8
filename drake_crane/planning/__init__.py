"""Trajectory planning: RRT* initial guess, the flat NLP (Drake + IPOPT), dense re-check.

Public entry point: :func:`plan_trajectory` (returns a :class:`PlanResult`).
"""

from .planner import PlanResult, plan_trajectory
from .recheck import RecheckReport, recheck

__all__ = ["PlanResult", "plan_trajectory", "RecheckReport", "recheck"]
