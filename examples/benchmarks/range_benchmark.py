"""Range plans against the nominal plan, side by side in one run.

    python examples/benchmarks/range_benchmark.py [--scenarios hoist_over three_obstacles]
        [--repeat 1] [--json results.json]

Per scenario, in this order and repeated ``--repeat`` times (so the cases see the same
machine): the nominal CM plan, the CM plan for ``--payload-mass 0.35:0.65`` and the one for
``--payload-mass 0.4:0.6 --friction-uncertainty 0.2``, each from the RRT* guess (seed 0).
Prints per case T, the T cost against the nominal plan, the dense re-check, iterations, the
stages (N, iterations), wall and process CPU time, and the CPU ratio to the nominal plan of
the same repeat. Ratios, not times, are the result: this machine's speed varies ~2x by day.
"""

from __future__ import annotations

import argparse
import json
import time

from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario

CASES = {"nominal": {}, "0.35:0.65": {"payload_mass": (0.35, 0.65)},
         "0.4:0.6 P 0.2": {"payload_mass": (0.4, 0.6), "friction_uncertainty": 0.2}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="*", default=["hoist_over", "three_obstacles"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    print(f"{'scenario':<16} {'case':<14} {'T [s]':>8} {'cost':>7} {'recheck':>7} {'iters':>6} "
          f"{'wall [s]':>9} {'cpu [s]':>8} {'cpu ratio':>9}  stages (N, iterations)")
    rows = []
    for name in args.scenarios:
        scenario = load_scenario(name)
        for rep in range(args.repeat):
            base_T = base_cpu = None
            for case, kw in CASES.items():
                c0, w0 = time.process_time(), time.perf_counter()
                r = plan_trajectory(scenario, "CM", seed=0, progress=None, **kw)
                cpu, wall = time.process_time() - c0, time.perf_counter() - w0
                if case == "nominal":
                    base_T, base_cpu = r.T, cpu
                row = {"scenario": name, "case": case, "repeat": rep, "T": r.T, "success": r.success,
                       "iterations": r.iterations, "wall": wall, "cpu": cpu, "cpu_ratio": cpu / base_cpu,
                       "T_cost": r.T / base_T - 1.0, "stages": [(s["N"], s["iterations"]) for s in r.solves]}
                rows.append(row)
                print(f"{name:<16} {case:<14} {r.T:>8.4f} {100 * row['T_cost']:>+6.1f}% "
                      f"{'PASS' if r.success else 'FAIL':>7} {r.iterations:>6} {wall:>9.1f} {cpu:>8.1f} "
                      f"{row['cpu_ratio']:>8.2f}x  {row['stages']}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
