"""Drake's ``IpoptSolver`` (SPRAL) against IPOPT with MUMPS (``--solver ipopt-mumps``), one
interleaved run.

    python examples/benchmarks/solver_benchmark.py [--baseline TREE] [--groups nominal robust range]
        [--json results.json]

Every case is planned in a fresh process per side, one side after the other before the
next case, so that both see the same machine: ``--baseline TREE`` (another checkout of
drake-crane, e.g. a version that solved with Drake's IpoptSolver by default) or, without
it, this tree with ``--solver ipopt``; then this tree with ``--solver ipopt-mumps``. Groups:
``nominal`` (2 scenarios x CM/SM/NFM), ``robust`` (CM, ``--friction-uncertainty 0.3``),
``range`` (CM, ``--payload-mass 0.35:0.65`` and ``0.4:0.6`` with friction band 0.2), all from
the RRT* guess (seed 0). Prints per case and side T, the dense re-check, iterations per
stage and process CPU time [s] of the plan (imports and the numba cache load excluded),
and the CPU ratio. Ratios, not times, are the result: this machine's speed varies ~2x by
day. Each side's numba cache is filled before the first case.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

GROUPS = {
    "nominal": [(s, m, {}) for s in ("hoist_over", "three_obstacles") for m in ("CM", "SM", "NFM")],
    "robust": [(s, "CM", {"friction_uncertainty": 0.3}) for s in ("hoist_over", "three_obstacles")],
    "range": [(s, "CM", kw) for s in ("hoist_over", "three_obstacles")
              for kw in ({"payload_mass": (0.35, 0.65)},
                         {"payload_mass": (0.4, 0.6), "friction_uncertainty": 0.2})],
}

CHILD = r"""
import json, sys, time
from drake_crane.planning import plan_trajectory
try:
    from drake_crane.planning.warm import compile_ahead  # every kernel (the exact Hessian's too)
except ImportError:  # a tree from before the exact Hessian
    from drake_crane.planning.compiled import compile_ahead
from drake_crane.scenario import load_scenario
name, model, kw, solver = json.loads(sys.argv[1])
kw = {k: tuple(v) if isinstance(v, list) else v for k, v in kw.items()}
compile_ahead()
scenario = load_scenario(name)
extra = {} if solver is None else {"solver": solver}
c0 = time.process_time()
r = plan_trajectory(scenario, model, seed=0, progress=None, **extra, **kw)
cpu = time.process_time() - c0
print("RESULT " + json.dumps({"T": r.T, "success": r.success, "recheck": r.recheck.passed, "cpu": cpu,
                              "iterations": r.iterations, "stages": [[s["N"], s["iterations"]] for s in r.solves]}))
"""


def run_side(tree: str, case: tuple, solver: str | None) -> dict:
    env = {**os.environ, "PYTHONPATH": tree}
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps([*case, solver])], env=env, cwd=tree,
                         capture_output=True, text=True, check=False)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{case} with {solver} in {tree} failed:\n{out.stderr[-2000:]}")


def label(case: tuple) -> str:
    name, model, kw = case
    extra = " ".join(f"{k}={':'.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in kw.items())
    return f"{name} {model} {extra}".strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", help="another drake-crane checkout planning with its own default (old side)")
    ap.add_argument("--groups", nargs="*", default=list(GROUPS), choices=list(GROUPS))
    ap.add_argument("--json", help="also write the rows as JSON here")
    args = ap.parse_args()
    old_tree, old_solver = (os.path.abspath(args.baseline), None) if args.baseline else (HERE, "ipopt")
    sides = [("old" if args.baseline else "ipopt", old_tree, old_solver), ("ipopt-mumps", HERE, "ipopt-mumps")]
    rows = []
    print(f"{'case':<52} {'side':<12} {'T [s]':>9} {'re-check':>8} {'iters':>6} {'cpu [s]':>8}  stages (N, iterations)")
    for group in args.groups:
        for case in GROUPS[group]:
            result = {}
            for side, tree, solver in sides:
                r = result[side] = run_side(tree, case, solver)
                print(f"{label(case):<52} {side:<12} {r['T']:>9.5f} {'PASS' if r['success'] else 'FAIL':>8} "
                      f"{r['iterations']:>6} {r['cpu']:>8.1f}  {[tuple(s) for s in r['stages']]}", flush=True)
            old, new = result[sides[0][0]], result["ipopt-mumps"]
            ratio, dT = old["cpu"] / new["cpu"], new["T"] / old["T"] - 1.0
            print(f"{'':<52} {'ratio':<12} CPU {ratio:.2f}x less, T {100 * dT:+.3f} %", flush=True)
            rows.append({"case": label(case), "group": group, **{k: v for k, v in result.items()},
                         "cpu_ratio": ratio, "T_change": dT})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
