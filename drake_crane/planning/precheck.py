"""Cheap feasibility pre-check of the NLP, before the initial guess and the solver.

The goal knot is fixed by the boundary conditions (rest at the goal, zero snap in the last
interval), so the path rows of the last sample of the last interval are known before any
optimization. If one of them violates its bounds the NLP is infeasible whatever the
solver does; IPOPT would only find that out after minutes ("Local infeasibility"). The
typical case is an actuator force range with no room for the dry friction at rest: the
force rows use a conservative friction sign near zero speed (see
:class:`~drake_crane.planning.evaluator.PathEvaluator`), so at rest each axis needs its
holding force plus and minus the dry friction inside its limits.
"""

from __future__ import annotations

import numpy as np

from ..errors import PlanningFailed
from .evaluator import PathEvaluator

_OUTPUTS = {0: ("force_x", "upper"), 1: ("force_y", "upper"), 2: ("force_hoist", "upper"),
            3: ("force_x", "lower"), 4: ("force_y", "lower"), 5: ("force_hoist", "lower"),
            6: ("trolley_x", None), 7: ("trolley_y", None), 8: ("rope_length", None),
            9: ("z_acc_plus_g", "lower")}


def boundary_violations(evaluator: PathEvaluator, tol: float = 1e-6) -> list[str]:
    """Descriptions of the path rows violated at rest at the goal (empty: no certificate)."""
    s = evaluator.scenario
    Y = np.zeros((1, 3, 4))
    Y[0, :, 0] = s.goal
    rows, _ = evaluator.evaluate(Y, np.zeros((1, 3)), np.ones(1), s.planner.dt, jacobian=False)
    rows = rows[0]
    lo, hi = evaluator.lower, evaluator.upper
    bad = (rows < lo - tol) | (rows > hi + tol)
    out: list[str] = []
    seen = set()
    for r in np.flatnonzero(bad):
        o = int(evaluator.row_output[r])
        if o in seen:
            continue
        seen.add(o)
        name, side = _OUTPUTS.get(o, (f"clearance row {o - 10}", None))
        bound = hi[r] if rows[r] > hi[r] else lo[r]
        if o < 6:
            what = ("pushing against the dry friction in the + direction" if side == "upper"
                    else "pushing against the dry friction in the - direction")
            out.append(f"{name} ({side} limit): at rest at the goal {list(s.goal)}, breaking away "
                       f"({what}) needs {rows[r]:+.4g} N but the planner's bound is {bound:+.4g} N "
                       f"(limits.{name} = {getattr(s.limits, name)}, less a {evaluator.spec.force_backoff:g} N "
                       f"back-off)")
        else:
            out.append(f"{name}: {rows[r]:+.4g} at rest at the goal, bound {bound:+.4g}")
    return out


def check_boundary_feasibility(evaluator: PathEvaluator) -> None:
    """Raise :class:`PlanningFailed` if the NLP is infeasible at its fixed goal knot."""
    problems = boundary_violations(evaluator)
    if problems:
        raise PlanningFailed(
            "infeasible limits, found before optimization (solver status: not started): the "
            "planner's constraints are violated at the fixed goal knot, so no trajectory can "
            "satisfy them; widen the limits. Violated: " + "; ".join(problems))
