"""Closed-loop runs of the friction sweep with replanning, and why the replans failed.

    python examples/benchmarks/replan_sweep_failures.py SCENARIO PLAN.npz OUT.jsonl
        [RUNS (default 10,20,...,70)] [REPLAN_OPTIONS as JSON, e.g. '{"max_iter": 300}']

Run i of the 75-run sweep (``study.runner.variation_levels(75)[i]``, seed i) simulated in the
closed loop with default gains and ``Replanner(scenario, plan, ReplanOptions(period=0.1,
budget=inf, **REPLAN_OPTIONS))`` at 10 Hz. One JSON line per run: collision and the smallest
clearance [m], the rest state, the goal error [m], the replans by status, the failed ones by
kind (``precheck:margin``, ``precheck:stopping``, ``recheck:<rows>``, IPOPT's status) and each
failure's time and reason. Printed: one line per run.
"""

from __future__ import annotations

import collections
import json
import math
import re
import sys
import time

from drake_crane import files
from drake_crane.planning.replanner import ReplanOptions, Replanner
from drake_crane.scenario import load_scenario
from drake_crane.simulation.results import simulate_plan
from drake_crane.study.runner import variation_levels


def kind(reason: str) -> str:
    """The kind of a failed replan's reason."""
    if "re-check" in reason:
        rows = sorted(set(re.findall(r"FAIL (\S+?)(?:\[|\s)", reason)))
        return "recheck:" + ",".join(rows) if rows else "recheck"
    if "safety margin" in reason:
        return "precheck:margin"
    if "runs into" in reason:
        return "precheck:stopping"
    if "no safe plan" in reason:
        return "precheck:other"
    return reason[:60]


def main() -> None:
    name, plan_path, out_path = sys.argv[1:4]
    runs = [int(a) for a in sys.argv[4].split(",")] if len(sys.argv) > 4 else list(range(10, 80, 10))
    extra = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
    scenario, plan, levels = load_scenario(name), files.load_plan(plan_path), variation_levels(75)
    with open(out_path, "a") as out:
        for i in runs:
            t0 = time.time()
            replanner = Replanner(scenario, plan, ReplanOptions(period=0.1, budget=math.inf, **extra))
            sim = simulate_plan(scenario, plan, friction_variation=float(levels[i]), seed=i, replan=replanner,
                                replan_hz=10.0)
            m, results = sim.metrics, replanner.results
            col = m["collisions"]
            row = {"scenario": name, "run": i, "collision": bool(col["any"]), "rest": m["rest"]["state"],
                   "goal_error": m["final"]["goal_error"],
                   "min_clearance": min(col["payload"]["min_clearance"], col["rope"]["min_clearance"]),
                   "replans": len(results), "status": dict(collections.Counter(r.status for r in results)),
                   "fail_kinds": dict(collections.Counter(kind(r.reason) for r in results if r.status == "failed")),
                   "reasons": [(round(r.t, 2), r.reason[:300]) for r in results if r.status == "failed"],
                   "options": extra, "wall": time.time() - t0}
            out.write(json.dumps(row) + "\n")
            out.flush()
            print(name, i, row["collision"], f"{row['min_clearance'] * 1000:+.1f} mm", row["rest"],
                  f"{row['goal_error'] * 1000:.1f} mm", row["status"], row["fail_kinds"], flush=True)


if __name__ == "__main__":
    main()
