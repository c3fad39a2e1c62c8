"""Planner benchmark: per shared scenario and friction model, knots, iterations, solve wall
time (median of ``--repeat`` runs, default 3), T and the dense re-check verdict.

    python examples/benchmarks/plan_benchmark.py [--repeat 3] [--scenarios hoist_over three_obstacles]
        [--models CM SM NFM] [--solver ipopt|snopt] [--json results.json]

Each run plans from the RRT* guess (seed 0); "solve" is the wall time of the solver calls
(coarse and fine stages), "total" includes the guess, problem setup and the re-check, and
"cpu" is the process CPU time of the whole run (the machine may be shared).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenarios", nargs="*", default=["hoist_over", "three_obstacles"])
    ap.add_argument("--models", nargs="*", default=["CM", "SM", "NFM"])
    ap.add_argument("--solver", default="ipopt", choices=("ipopt", "snopt"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    header = (f"{'scenario':<16} {'model':<5} {'knots':>5} {'iters':>6} {'solve [s]':>10} "
              f"{'total [s]':>10} {'cpu [s]':>8} {'T [s]':>8}  recheck / worst force slack")
    print(header)
    print("-" * len(header))
    rows = []
    for name in args.scenarios:
        scenario = load_scenario(name)
        for model in args.models:
            runs = []
            for _ in range(args.repeat):
                c0 = time.process_time()
                r = plan_trajectory(scenario, model, seed=args.seed, progress=None, solver=args.solver)
                runs.append((r, time.process_time() - c0))
            solve = statistics.median(r.solve_time for r, _ in runs)
            total = statistics.median(r.total_time for r, _ in runs)
            cpu = statistics.median(c for _, c in runs)
            r = runs[0][0]
            worst = min(-r.recheck.worst(f).violation for f in ("force_x", "force_y", "force_hoist"))
            clear = [c for c in r.recheck.checks if c.name.startswith("clearance")]
            cmin = min((c.value for c in clear), default=float("nan"))
            verdict = "PASS" if r.success else "FAIL " + ",".join(c.name for c in r.recheck.failures)
            print(f"{name:<16} {model:<5} {r.knots:>5} {r.iterations:>6} {solve:>10.2f} {total:>10.2f} "
                  f"{cpu:>8.2f} {r.T:>8.4f}  {verdict} (force slack {worst:+.4f} N, "
                  f"min clearance {cmin * 1000:.2f} mm) stages {[(s['N'], s['iterations']) for s in r.solves]}",
                  flush=True)
            rows.append({"scenario": name, "model": model, "knots": r.knots, "iterations": r.iterations,
                         "solve_time_median": solve, "total_time_median": total, "cpu_median": cpu,
                         "T": r.T, "success": r.success, "status": r.status,
                         "solve_times": [x.solve_time for x, _ in runs],
                         "T_runs": [x.T for x, _ in runs], "stages": r.solves})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
