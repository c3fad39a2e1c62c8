"""Wall time of the full study: 2 shared scenarios x 3 models x 75 sweep runs.

Usage::

    python examples/benchmarks/study_benchmark.py [OUT_DIR] [--runs 75] [--jobs N]

Runs ``drake-crane study`` (planning, PI tuning, nominal runs, sweep, figures, report) and
prints the total wall time and, per scenario, the compute time of each phase summed over the
Dask tasks (phases of different scenarios overlap), read from the study's own ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from drake_crane.cli import main


def run(out: Path, runs: int, jobs: int | None) -> None:
    argv = ["study", "three_obstacles", "hoist_over", "-o", str(out), "--runs", str(runs)]
    if jobs:
        argv += ["--jobs", str(jobs)]
    began = time.perf_counter()
    status = main(argv)
    total = time.perf_counter() - began
    if status != 0:
        raise SystemExit(f"study failed with exit status {status}")
    summary = json.loads((out / "summary.json").read_text())
    print(f"\nfull study, {runs} runs per model, {jobs or os.cpu_count()} workers, "
          f"{os.cpu_count()} cores")
    print(f"{'scenario':<16} {'planning':>9} {'tuning':>8} {'nominal':>8} {'sweep':>7}   [task s]")
    for name, s in summary["scenarios"].items():
        w = s["wall_time"]
        print(f"{name:<16} {w['planning']:9.1f} {w['tuning']:8.1f} {w['nominal']:8.1f} {w['sweep']:7.1f}")
    print(f"total wall time {total:.1f} s ({total / 60:.1f} min); report {out / 'report.md'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", nargs="?", help="output folder (default: a temporary folder)")
    parser.add_argument("--runs", type=int, default=75)
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args()
    folder = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="drake_crane_study_"))
    run(folder, args.runs, args.jobs)
