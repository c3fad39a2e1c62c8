"""Replanning benchmark: in-process CPU time per replan along a simulated run, per scenario.

    python examples/benchmarks/replan_benchmark.py [--scenarios hoist_over three_obstacles]
        [--hz 10] [--friction-variation 0.5] [--seed 1] [--states tracking|simulated]
        [--plan-dir DIR] [--budget 0.25] [--json results.json]

Per scenario: a CM plan (read from ``--plan-dir`` if it holds ``<scenario>_CM.npz``, else
planned and written there), simulated in the closed loop with the dry friction off by up to
``--friction-variation`` (the real stick-slip simulator, default gains), and a
:class:`~drake_crane.planning.replanner.Replanner` asked for the rest of the move every
1 / ``--hz`` s from the plan's start to half a second after its end. The state it gets:

* ``tracking`` (default): the state its current plan (the last replan, or the plan) passes
  at that time, plus the tracking error the simulated run accumulated over the last period
  (the change of simulated state minus plan state): a closed loop in which each replan
  starts its plan at the measured state and the PI then tracks it as it tracks the first;
* ``simulated``: the simulated state itself (the run tracks the first plan only, so later
  replans see the growing difference between it and their own plans: pessimistic).

Printed per scenario: the replans' CPU time (``time.process_time``: setup, IPOPT's arrays,
the solve, the re-check) as median, p90, p99 and max, the misses (over ``--budget``) and
failures, and where the time goes (the sum of each part over the run). The one-time
preparation of the replanner (its twin of the plan, before the move) is printed apart.
Run it alone on the machine (the CPU times of two jobs sharing a core are not comparable).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from drake_crane.files import load_plan, save_plan
from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning import plan_trajectory
from drake_crane.planning.replanner import Replanner, ReplanOptions
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan


def the_plan(name: str, plan_dir: Path | None):
    """The scenario's CM plan: from ``plan_dir`` if there, else planned (and kept there)."""
    path = None if plan_dir is None else plan_dir / f"{name}_CM.npz"
    if path is not None and path.exists():
        return load_plan(path)
    result = plan_trajectory(load_scenario(name), "CM", progress=None)
    assert result.success, result.summary()
    if path is not None:
        plan_dir.mkdir(parents=True, exist_ok=True)
        save_plan(path, result.plan)
    return result.plan


def plan_state(scenario, laws, plan, t: float) -> np.ndarray:
    return flat_map(scenario.crane, laws, plan.derivatives_at(np.array([t]))).state[0]


def run(name: str, args) -> dict:
    scenario = load_scenario(name)
    laws = friction_laws(scenario, "CM")
    plan = the_plan(name, args.plan_dir)
    sim = simulate_plan(scenario, plan, friction_variation=args.friction_variation, seed=args.seed)

    def simulated(t: float) -> np.ndarray:
        return np.array([np.interp(t, sim.t, sim.states[:, i]) for i in range(10)])

    extra = json.loads(args.options) if args.options else {}
    replanner = Replanner(scenario, plan, ReplanOptions(period=1.0 / args.hz, budget=args.budget, **extra))
    times = np.arange(1, int((plan.duration + 0.5) * args.hz) + 1) / args.hz
    for t in times:
        measured = simulated(t)
        if args.states == "tracking":
            before = t - 1.0 / args.hz
            error = (measured - plan_state(scenario, laws, plan, t)
                     - (simulated(before) - plan_state(scenario, laws, plan, before)))
            current = replanner.plan
            measured = plan_state(scenario, laws, current, t - replanner.plan_start) + error
        replanner.replan(measured, float(t))
    results = replanner.results
    cpu = np.array([r.cpu_time for r in results if r.status != "settled"]) * 1000.0
    parts = {k: 1000.0 * sum(r.times[k] for r in results) for k in results[0].times}
    row = {"scenario": name, "replans": len(cpu), "settled": sum(r.status == "settled" for r in results),
           "replanned": sum(r.replanned for r in results), "misses": replanner.misses,
           "failures": replanner.failures, "median_ms": float(np.median(cpu)),
           "p90_ms": float(np.percentile(cpu, 90)), "p99_ms": float(np.percentile(cpu, 99)),
           "max_ms": float(cpu.max()), "parts_ms": parts, "prepare_s": replanner.prepare_time,
           "prepare": replanner.prepare_status,
           "iterations": [r.iterations for r in results if r.status != "settled"],
           "failed": [(round(r.t, 3), r.reason) for r in results if r.status in ("failed", "miss")]}
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="*", default=["hoist_over", "three_obstacles"])
    ap.add_argument("--hz", type=float, default=10.0, help="replans per second")
    ap.add_argument("--friction-variation", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--states", choices=("tracking", "simulated"), default="tracking")
    ap.add_argument("--budget", type=float, default=0.25, help="CPU budget of one replan [s]")
    ap.add_argument("--plan-dir", type=Path, default=None)
    ap.add_argument("--options", default=None, help="ReplanOptions fields as JSON, e.g. '{\"spacing\": 0.05}'")
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    rows = []
    for name in args.scenarios:
        row = run(name, args)
        rows.append(row)
        parts = ", ".join(f"{k} {v:.0f} ms" for k, v in row["parts_ms"].items())
        print(f"{name}: {row['replans']} replans at {args.hz:g} Hz ({args.states} states, friction off by up to "
              f"{args.friction_variation:.0%}, seed {args.seed}): CPU per replan median {row['median_ms']:.0f} ms, "
              f"p90 {row['p90_ms']:.0f} ms, p99 {row['p99_ms']:.0f} ms, max {row['max_ms']:.0f} ms; "
              f"replanned {row['replanned']}, misses {row['misses']}, failures {row['failures']}, "
              f"settled {row['settled']}")
        print(f"  where the time goes (sum over the run): {parts}")
        print(f"  prepared before the move in {row['prepare_s']:.2f} s CPU ({row['prepare']})")
        print(f"  iterations: {row['iterations']}")
        for t, why in row["failed"]:
            print(f"  kept at t = {t:.2f} s: {why[:160]}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
