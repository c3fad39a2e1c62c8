"""The claims map at scale: wall time of ``drake-crane study --vary force_scale=...`` and the
speed-up from 1 to 2 Dask workers.

Usage::

    python examples/benchmarks/study_map_benchmark.py [OUT_DIR]
        [--values 1,1.25,1.5,2] [--runs 75] [--scenarios three_obstacles hoist_over] [--jobs 2]
        [--speedup-values 1] [--speedup-runs 75] [--speedup-scenarios hoist_over] [--no-speedup]
        [--sweep-speedup VARIANT_FOLDER --sweep-runs 10]

1. The map: ``drake-crane study SCENARIOS --vary force_scale=VALUES --runs RUNS --jobs JOBS``
   (default: the issue's full map, both shared scenarios x 4 force scales x 3 models x 75
   runs); prints its wall time and which claims hold at which force scale (from claims.csv).
2. The speed-up: the same kind of study (``--speedup-*``: by default one scenario, one force
   scale) run with 1 and then 2 workers, back to back in fresh folders; prints both wall times
   and their ratio. (Timings on a shared machine are noisy: compare ratios from one run.)
3. ``--sweep-speedup FOLDER``: only the sweep phase, on the plans and gains of a finished
   variant folder (e.g. ``OUT/map/hoist_over/force_scale_2``), with 1 and then 2 workers
   (``drake_crane.study.run_sweep``, ``--sweep-runs`` runs per model); skips steps 1 and 2.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent / "drake-crane"


def study(out: Path, scenarios: list[str], values: str, runs: int, jobs: int) -> float:
    """Run one study in a fresh folder; returns its wall time [s]."""
    command = [str(BIN), "study", *scenarios, "-o", str(out), "--runs", str(runs), "--jobs", str(jobs),
               "--vary", f"force_scale={values}"]
    print("$ " + " ".join(command), flush=True)
    began = time.perf_counter()
    result = subprocess.run(command, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - began
    if result.returncode != 0:
        raise SystemExit(f"study failed with exit status {result.returncode}")
    return wall


def print_map(claims_csv: Path) -> None:
    rows = list(csv.DictReader(open(claims_csv, newline="")))
    mark = {"reproduced": "R", "not reproduced": "-", "n/a": "n/a"}
    print(f"\n{'scenario':<16} {'force_scale':>11}  claim 1..5   (R reproduced, - not, n/a)")
    keys = list(dict.fromkeys((r["scenario"], r["value"]) for r in rows))
    for scenario, value in keys:
        verdicts = {int(r["claim"]): mark[r["verdict"]] for r in rows if (r["scenario"], r["value"]) == (scenario, value)}
        print(f"{scenario:<16} {value:>11}  " + " ".join(f"{verdicts[i]:>3}" for i in range(1, 6)))
    print("\nnumbers:")
    for r in rows:
        print(f"  {r['scenario']} force_scale {r['value']} claim {r['claim']} ({r['verdict']}): {r['numbers']}")


def sweep_speedup(folder: Path, runs: int) -> None:
    from drake_crane.scenario import load_scenario
    from drake_crane.simulation.controller import PIGains
    from drake_crane.study import run_sweep

    scenario = load_scenario(folder / "scenario.yaml")
    plans = {m: folder / f"plan_{m}.npz" for m in ("CM", "SM", "NFM")}
    gains = PIGains.load(folder / "gains.json")
    walls = {}
    for jobs in (1, 2):
        began = time.perf_counter()
        run_sweep(scenario, plans, gains, runs, jobs=jobs, progress=False)
        walls[jobs] = time.perf_counter() - began
    print(f"sweep speed-up ({folder}, {3 * runs} runs, cluster start included): 1 worker {walls[1]:.1f} s, "
          f"2 workers {walls[2]:.1f} s, speed-up {walls[1] / walls[2]:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", nargs="?", help="output folder (default: a temporary folder)")
    parser.add_argument("--values", default="1,1.25,1.5,2")
    parser.add_argument("--runs", type=int, default=75)
    parser.add_argument("--scenarios", nargs="+", default=["three_obstacles", "hoist_over"])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--speedup-values", default="1")
    parser.add_argument("--speedup-runs", type=int, default=75)
    parser.add_argument("--speedup-scenarios", nargs="+", default=["hoist_over"])
    parser.add_argument("--no-speedup", action="store_true")
    parser.add_argument("--sweep-speedup", type=Path, metavar="VARIANT_FOLDER")
    parser.add_argument("--sweep-runs", type=int, default=10)
    args = parser.parse_args()
    if args.sweep_speedup:
        sweep_speedup(args.sweep_speedup, args.sweep_runs)
        return
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="drake_crane_map_"))
    wall = study(root / "map", args.scenarios, args.values, args.runs, args.jobs)
    n = len(args.scenarios) * len(args.values.split(","))
    print(f"\nmap: {len(args.scenarios)} scenarios x {n // len(args.scenarios)} force scales x 3 models x "
          f"{args.runs} runs = {3 * n * args.runs} sweep runs + {3 * n} plans + {n} tunings, "
          f"{args.jobs} workers: wall time {wall:.0f} s ({wall / 60:.1f} min)")
    print_map(root / "map" / "claims.csv")
    if args.no_speedup:
        return
    walls = {}
    for jobs in (1, 2):
        walls[jobs] = study(root / f"speedup_{jobs}", args.speedup_scenarios, args.speedup_values,
                            args.speedup_runs, jobs)
    print(f"\nspeed-up ({' '.join(args.speedup_scenarios)}, force_scale={args.speedup_values}, "
          f"{args.speedup_runs} runs): 1 worker {walls[1]:.0f} s, 2 workers {walls[2]:.0f} s, "
          f"speed-up {walls[1] / walls[2]:.2f}x")
    print(f"folders: {root}")


if __name__ == "__main__":
    main()
