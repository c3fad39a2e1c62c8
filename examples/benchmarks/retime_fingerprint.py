"""The retimer's CPU per call on friction-sweep runs, with a fingerprint of everything it decided,
to compare two checkouts of the package run for run.

    PYTHONPATH=CHECKOUT python examples/benchmarks/retime_fingerprint.py run SCENARIO PLAN.npz OUT.jsonl RUNS
        [--tag NAME] [--profile OUT.prof]
    python examples/benchmarks/retime_fingerprint.py compare OUT.jsonl [--old old] [--new new]

``run``: RUNS are comma-separated sweep indices i (the study's 75-run sweep: friction variation
``variation_levels(75)[i]``, seed i, default gains; the retimer at 10 Hz with its default
options and the default sway damping, as ``retime_sweep.py``'s ``retime`` mode). One JSON line
per run: the sweep row's fields (collision, clearance, rest, goal error, stop time, settling,
retimes, holds, failures, slowest rate, lag, deviation), every call's status and CPU time [s]
(median, p99, max), and a SHA-256 over every call's predicted state, result (status, time,
base time, rate, reason, lag, deviation), clock, and every plan returned (knots, flat outputs,
snaps, states, forces) to the bit. ``--profile`` writes a cProfile of the runs.

``compare``: per (plan, run) with both tags, whether the rows and fingerprints are the same, and
the CPU per call of each tag [ms] with the p99 ratio (a markdown table). Compare CPU times only
from one session on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import cProfile
import collections
import hashlib
import json
import time

import numpy as np

SAME = ("collision", "min_clearance", "rest", "goal_error", "stop_time", "settling", "plan_duration", "calls", "retimes",
        "holds", "failures", "slowest_rate", "max_lag", "max_deviation", "standstill", "stopped_at", "status",
        "fingerprint")


def _run(args) -> None:
    from drake_crane import files
    from drake_crane.planning.retimer import RetimeOptions, Retimer
    from drake_crane.scenario import load_scenario
    from drake_crane.simulation.closed_loop import plan_scenario
    from drake_crane.simulation.results import simulate_plan
    from drake_crane.study.runner import variation_levels

    class Fingerprinted(Retimer):
        """The retimer, hashing what each call saw, decided and returned."""

        def __call__(self, state, t_next):
            plan = super().__call__(state, t_next)
            h, r = self.digest, self.results[-1]
            h.update(np.asarray(state, float).tobytes())
            if plan is not None:
                for a in (plan.t, plan.flat, plan.snap, plan.states, plan.forces):
                    h.update(np.ascontiguousarray(a, float).tobytes())
            h.update(repr((r.status, r.t, r.tau0, r.rho, r.reason, r.lag, r.deviation)).encode())
            if self.later is not None:
                h.update(repr(self.later).encode())
            h.update(repr(self.clock).encode())
            return plan

    scenario, plan = load_scenario(args.scenario), files.load_plan(args.plan)
    levels = variation_levels(75)
    profile = cProfile.Profile() if args.profile else None
    with open(args.out, "a") as fh:
        for i in (int(a) for a in args.runs.split(",")):
            t0 = time.time()
            retimer = Fingerprinted(plan_scenario(plan, scenario), plan, RetimeOptions())
            retimer.digest = hashlib.sha256()
            if profile:
                profile.enable()
            sim = simulate_plan(scenario, plan, friction_variation=float(levels[i]), seed=i, replan=retimer,
                                replan_hz=10.0)  # the retimer sets up its run (settling, damping)
            if profile:
                profile.disable()
            m, done = sim.metrics, retimer.summary()
            col, cpu = m["collisions"], [r.cpu_time for r in retimer.results]
            row = {"tag": args.tag, "scenario": args.scenario, "plan": args.plan, "run": i,
                   "collision": bool(col["any"]),
                   "min_clearance": min(col["payload"]["min_clearance"], col["rope"]["min_clearance"]),
                   "rest": m["rest"]["state"], "goal_error": m["final"]["goal_error"],
                   "stop_time": m["stop_time"]["crane"], "settling": m["settling"].get("time"),
                   "plan_duration": m["plan_duration"],
                   **{k: done[k] for k in ("calls", "retimes", "holds", "failures", "standstill", "stopped_at")},
                   "slowest_rate": done["slowest_rate"], "max_lag": done["max_lag"],
                   "max_deviation": done["max_deviation"], "fingerprint": retimer.digest.hexdigest(),
                   "cpu_median": float(np.median(cpu)), "cpu_p99": float(np.percentile(cpu, 99)),
                   "cpu_max": max(cpu), "cpu": cpu, "status": [r.status for r in retimer.results],
                   "wall": time.time() - t0}
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(f"{i} {row['fingerprint'][:12]} cpu per call: median {1e3 * row['cpu_median']:.1f} ms, "
                  f"p99 {1e3 * row['cpu_p99']:.1f} ms, max {1e3 * row['cpu_max']:.1f} ms", flush=True)
    if profile:
        profile.dump_stats(args.profile)


def _compare(args) -> None:
    pairs = collections.defaultdict(dict)
    with open(args.out) as fh:
        for line in fh:
            row = json.loads(line)
            pairs[(row["plan"], row["run"])][row["tag"]] = row
    same = differ = 0
    print(f"| plan | run | calls | median {args.old} | median {args.new} | p99 {args.old} | p99 {args.new} | "
          f"p99 ratio | max {args.old} | max {args.new} |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (plan, run), tags in pairs.items():
        if args.old not in tags or args.new not in tags:
            continue
        old, new = tags[args.old], tags[args.new]
        changed = [f for f in SAME if old[f] != new[f]]
        same, differ = same + (not changed), differ + bool(changed)
        mark = f" (differs: {', '.join(changed)})" if changed else ""
        print(f"| {plan}{mark} | {run} | {new['calls']} | {1e3 * old['cpu_median']:.1f} | {1e3 * new['cpu_median']:.1f} | "
              f"{1e3 * old['cpu_p99']:.1f} | {1e3 * new['cpu_p99']:.1f} | {old['cpu_p99'] / new['cpu_p99']:.1f} | "
              f"{1e3 * old['cpu_max']:.1f} | {1e3 * new['cpu_max']:.1f} |")
    print(f"\n{same} runs identical (rows and fingerprints), {differ} different")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run")
    for name in ("scenario", "plan", "out", "runs"):
        run.add_argument(name)
    run.add_argument("--tag", default="new")
    run.add_argument("--profile", metavar="OUT.prof")
    compare = sub.add_parser("compare")
    compare.add_argument("out")
    compare.add_argument("--old", default="old")
    compare.add_argument("--new", default="new")
    args = parser.parse_args()
    (_run if args.command == "run" else _compare)(args)


if __name__ == "__main__":
    main()
