"""Real-time factor of the closed-loop simulation on the shared scenarios.

Usage: ``python examples/benchmarks/simulation_speed.py [--repeat N] [--plans DIR]
[--accuracy A] [--variation P] [--no-forecast]``. Plans: ``DIR/<scenario>_<model>.npz`` when
given (e.g. from ``drake-crane plan``), else the smooth rest-to-rest test plans of
``tests/crane_test_data.py`` (same horizon: plan + 3 s settling). Prints, per run, the simulated
time, the wall time, the real-time factor (simulated / wall), the same on this process's
CPU time (meaningful when other jobs share the machine), integrator steps, the runner's
switch-forecast stops and mode switches. Each case's first repeat includes the one-time
tabulation of its plan's feedforward (``simulation/feedforward.py``), as the first
simulation of a plan does. ``--no-forecast`` runs without the switch forecast
(``simulate_plan(..., switch_forecast=False)``), for comparison.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))

from drake_crane.files import load_plan  # noqa: E402
from drake_crane.scenario import load_scenario  # noqa: E402
from drake_crane.simulation import ACCURACY, simulate_plan  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--plans", type=Path, default=None)
    parser.add_argument("--accuracy", type=float, default=ACCURACY)
    parser.add_argument("--variation", type=float, default=0.0)
    parser.add_argument("--no-forecast", action="store_true", help="without the switch forecast")
    args = parser.parse_args()
    from crane_test_data import make_plan

    cases = []
    for name in ("three_obstacles", "hoist_over"):
        scenario = load_scenario(name)
        if args.plans is not None:
            for model in ("CM", "SM", "NFM"):
                path = args.plans / f"{name}_{model}.npz"
                if path.exists():
                    cases.append((f"{name}/{model} (plan file)", scenario, load_plan(path)))
        else:
            lift = 0.3 if name == "hoist_over" else 0.0
            for model in ("CM", "NFM"):
                cases.append((f"{name}/{model} (test plan, 5 s)", scenario,
                              make_plan(scenario, duration=5.0, lift=lift, model=model)))
    print(f"accuracy {args.accuracy:g}, friction variation {args.variation:g}, "
          f"switch forecast {'off' if args.no_forecast else 'on'}")
    print(f"{'case':42s} {'sim [s]':>8s} {'wall [s]':>9s} {'RTF':>7s} {'RTFcpu':>7s} {'steps':>6s} "
          f"{'stops':>6s} {'switches':>8s}")
    factors, cpu_factors, best = [], [], {}
    for label, scenario, plan in cases:
        for r in range(args.repeat):
            start, cpu = time.perf_counter(), time.process_time()
            sim = simulate_plan(scenario, plan, friction_variation=args.variation, seed=r,
                                accuracy=args.accuracy, switch_forecast=not args.no_forecast)
            wall = time.perf_counter() - start  # whole call: build + simulate + metrics
            cpu = time.process_time() - cpu
            solver = sim.metrics["solver"]
            simulated = sim.metrics["end_time"]
            factors.append(simulated / wall)
            cpu_factors.append(simulated / cpu)
            best[label] = max(best.get(label, 0.0), simulated / wall)
            print(f"{label:42s} {simulated:8.2f} {wall:9.3f} {simulated / wall:7.1f} "
                  f"{simulated / cpu:7.1f} {solver['steps']:6d} {solver['forecast_stops']:6d} "
                  f"{solver['mode_switches']:8d}")
    print(f"median real-time factor (whole call, wall clock): {statistics.median(factors):.1f}x, "
          f"min {min(factors):.1f}x")
    print(f"median real-time factor (whole call, CPU time of this process): "
          f"{statistics.median(cpu_factors):.1f}x, min {min(cpu_factors):.1f}x")
    print("best of the repeats (wall clock; least disturbed by other jobs): " +
          ", ".join(f"{label.split(' ')[0]} {v:.1f}x" for label, v in best.items()))
    print(f"load average during the run: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
