"""Old against new, side by side in one run: ratios that survive a shared, noisy machine.

    python examples/benchmarks/ab_compare.py plan --old OLD_CHECKOUT [--new NEW_CHECKOUT]
        [--repeat 1] [--scenarios ...] [--models ...] [--json out.json]
    python examples/benchmarks/ab_compare.py sim --old OLD_CHECKOUT --plans DIR [--repeat 5]
        [--gains default|paper]

OLD_CHECKOUT / NEW_CHECKOUT are checkouts with their own ``.venv`` (default NEW: this
one), e.g. a worktree of the commit before a change:
``git worktree add ../base <commit> && cd ../base && python3 -m venv .venv &&
.venv/bin/pip install -q -e .``. Each case runs in a fresh process of each checkout,
alternating old, new, old, new, ..., so both see the same machine load; every run reports
wall and process CPU time.

``plan``: ``plan_trajectory`` from the RRT* guess (seed 0) per scenario and model: solve
time (the solver calls), CPU time of the run, iterations, T and the dense re-check.
``sim``: ``simulate_plan`` on ``DIR/<scenario>_<model>.npz`` (warm: each process runs the
plan once first), real-time factor per repeat; also checks that both give the same
payload path (max distance) and the same stick/slip switch sequence. ``--gains paper`` runs
both sides with ``PIGains()`` (the fixed 200/100 gains, the default before the crane-derived
ones), so that checkouts from before and after that change simulate the same closed loop;
``default`` (the default) lets each side use its own default gains.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

NEW = Path(__file__).resolve().parents[2]

PLAN_CHILD = r"""
import json, sys, time
from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario
name, model = sys.argv[1], sys.argv[2]
c0, w0 = time.process_time(), time.perf_counter()
r = plan_trajectory(load_scenario(name), model, seed=0, progress=None)
print(json.dumps({"solve": r.solve_time, "wall": time.perf_counter() - w0, "cpu": time.process_time() - c0,
                  "iterations": r.iterations, "T": r.T, "success": bool(r.success),
                  "stages": [(s["N"], s["iterations"]) for s in r.solves]}))
"""

SIM_CHILD = r"""
import json, sys, time
import numpy as np
from drake_crane.files import load_plan
from drake_crane.scenario import load_scenario
from drake_crane.simulation import PIGains, simulate_plan
name, path, repeat, out, gains = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
scenario, plan = load_scenario(name), load_plan(path)
gains = PIGains() if gains == "paper" else None
simulate_plan(scenario, plan, gains)  # warm: feedforward tables, imports, compiled code
rtf, cpu = [], []
for r in range(repeat):
    c0, w0 = time.process_time(), time.perf_counter()
    sim = simulate_plan(scenario, plan, gains)
    wall, c = time.perf_counter() - w0, time.process_time() - c0
    rtf.append(sim.metrics["end_time"] / wall)
    cpu.append(sim.metrics["end_time"] / c)
np.savez(out, payload=sim.payload, t=sim.t, events=sim.extras["switch_events"])
print(json.dumps({"rtf": rtf, "rtf_cpu": cpu, "steps": sim.metrics["solver"]["steps"]}))
"""


def child(checkout: Path, code: str, *args: str) -> dict:
    python = checkout / ".venv" / "bin" / "python"
    out = subprocess.run([str(python), "-c", code, *args], capture_output=True, text=True,
                         cwd="/", check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def plan(args) -> list[dict]:
    rows = []
    print(f"{'case':<22} {'side':<4} {'solve [s]':>9} {'cpu [s]':>8} {'iters':>6} {'T [s]':>9}  re-check")
    for name in args.scenarios:
        for model in args.models:
            runs = {"old": [], "new": []}
            for _ in range(args.repeat):
                for side, checkout in (("old", args.old), ("new", args.new)):
                    r = child(checkout, PLAN_CHILD, name, model)
                    runs[side].append(r)
                    print(f"{name + '/' + model:<22} {side:<4} {r['solve']:9.2f} {r['cpu']:8.2f} "
                          f"{r['iterations']:6d} {r['T']:9.5f}  {'PASS' if r['success'] else 'FAIL'}",
                          flush=True)
            med = {s: {k: statistics.median(x[k] for x in v) for k in ("solve", "cpu", "wall")}
                   for s, v in runs.items()}
            row = {"scenario": name, "model": model, "old": runs["old"], "new": runs["new"],
                   "solve_ratio": med["old"]["solve"] / med["new"]["solve"],
                   "cpu_ratio": med["old"]["cpu"] / med["new"]["cpu"],
                   "T_change": runs["new"][0]["T"] / runs["old"][0]["T"] - 1.0}
            rows.append(row)
            print(f"{'':<22} old/new: solve {row['solve_ratio']:.2f}x, cpu {row['cpu_ratio']:.2f}x, "
                  f"T {row['T_change'] * 100:+.4f} %", flush=True)
    return rows


def sim(args) -> list[dict]:
    import numpy as np
    rows = []
    tmp = Path(args.scratch)
    tmp.mkdir(parents=True, exist_ok=True)
    for path in sorted(Path(args.plans).glob("*.npz")):
        name = next(s for s in ("three_obstacles", "hoist_over") if path.name.startswith(s))
        res = {}
        for side, checkout in (("old", args.old), ("new", args.new), ("old2", args.old), ("new2", args.new)):
            res[side] = child(checkout, SIM_CHILD, name, str(path), str(args.repeat), str(tmp / f"{side}.npz"),
                              args.gains)
        old = res["old"]["rtf"] + res["old2"]["rtf"]
        new = res["new"]["rtf"] + res["new2"]["rtf"]
        a, b = np.load(tmp / "old.npz"), np.load(tmp / "new.npz")
        same_t = a["t"].shape == b["t"].shape and np.allclose(a["t"], b["t"], atol=1e-12)
        dist = float(np.max(np.linalg.norm(a["payload"] - b["payload"], axis=1))) if same_t else float("nan")
        ea, eb = a["events"], b["events"]
        same_switches = ea.shape == eb.shape and np.array_equal(ea[:, 1:], eb[:, 1:])
        row = {"plan": path.name, "rtf_old": statistics.median(old), "rtf_new": statistics.median(new),
               "rtf_cpu_old": statistics.median(res["old"]["rtf_cpu"] + res["old2"]["rtf_cpu"]),
               "rtf_cpu_new": statistics.median(res["new"]["rtf_cpu"] + res["new2"]["rtf_cpu"]),
               "steps_old": res["old"]["steps"], "steps_new": res["new"]["steps"],
               "payload_max_diff": dist, "same_switch_sequence": bool(same_switches),
               "switch_time_max_diff": float(np.max(np.abs(ea[:, 0] - eb[:, 0]))) if same_switches and len(ea) else 0.0}
        row["ratio"] = row["rtf_new"] / row["rtf_old"]
        rows.append(row)
        print(f"{path.name:<26} RTF old {row['rtf_old']:6.1f}x new {row['rtf_new']:6.1f}x ({row['ratio']:.2f}x; "
              f"cpu {row['rtf_cpu_old']:.1f}x -> {row['rtf_cpu_new']:.1f}x), steps {row['steps_old']} -> "
              f"{row['steps_new']}, payload max diff {dist:.2e} m, same switches {same_switches}", flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("plan", "sim"))
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--new", type=Path, default=NEW)
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--scenarios", nargs="*", default=["hoist_over", "three_obstacles"])
    ap.add_argument("--models", nargs="*", default=["CM", "SM", "NFM"])
    ap.add_argument("--plans", help="sim: folder of <scenario>_<model>.npz plans")
    ap.add_argument("--gains", choices=("default", "paper"), default="default",
                    help="sim: each side's default gains, or PIGains() on both")
    ap.add_argument("--scratch", default="/tmp/drake_crane_ab")
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.what == "plan":
        args.repeat = args.repeat or 1
        rows = plan(args)
    else:
        if not args.plans:
            ap.error("sim needs --plans DIR")
        args.repeat = args.repeat or 5
        rows = sim(args)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
