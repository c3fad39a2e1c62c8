"""Live progress of a running solve: the user sees iteration, objective and
constraint violation while IPOPT runs, and watching changes nothing.

* The live lines come from the running solve: their iteration numbers grow, and the last
  one is the solve's own end (its iteration count, cost and a feasible iterate).
* The solution with live lines is bit-identical to the one without.
"""

from __future__ import annotations

import re

from drake_crane.friction import DEFAULT_V_EPS, FrictionModel, friction_laws
from drake_crane.planning import live
from drake_crane.planning.initial_guess import make_initial_guess
from drake_crane.planning.planner import DEFAULT_SCALES, guess_on_mesh
from drake_crane.planning.mesh import Mesh
from drake_crane.planning.problem import TrajectoryProblem
from drake_crane.scenario import load_scenario

LINE = re.compile(r"^  cold: iteration (\d+), objective (\S+), constraint violation (\S+), \d+ s$")


def test_live_lines_follow_the_solve_and_leave_its_iterates_alone(monkeypatch):
    scenario = load_scenario("hoist_over")
    laws = friction_laws(scenario, FrictionModel.CM)
    guess = make_initial_guess(scenario, laws, 0, v_eps=DEFAULT_V_EPS, progress=None)
    N, h = 32, 0.08  # the planner's cold 80 ms stage of this scenario

    def solve(**kw):
        problem = TrajectoryProblem(scenario, laws, Mesh(N, N * h), v_eps=DEFAULT_V_EPS,
                                    scales=DEFAULT_SCALES)
        return problem.solve(guess_on_mesh(guess, N), **kw)

    quiet = solve()
    monkeypatch.setattr(live, "PERIOD", 0.0)  # a line at every chance, not once a second
    lines: list[str] = []
    loud = solve(progress=lines.append, label="cold")
    assert loud.converged and quiet.converged
    assert loud.trajectory.flat.tobytes() == quiet.trajectory.flat.tobytes()
    assert loud.iterations == quiet.iterations
    parsed = [LINE.match(line) for line in lines]
    assert lines and all(parsed), lines[:5]
    iterations = [int(m.group(1)) for m in parsed]
    assert iterations == sorted(iterations) and len(set(iterations)) > loud.iterations // 2, iterations
    last = parsed[-1]
    assert loud.iterations - 1 <= int(last.group(1)) <= loud.iterations
    assert abs(float(last.group(2)) - loud.cost) <= 1e-3 * loud.cost
    assert float(last.group(3)) <= 1e-6
