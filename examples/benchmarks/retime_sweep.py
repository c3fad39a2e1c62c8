"""Path-velocity retiming on friction-sweep runs: one JSON line per (run, mode).

    python examples/benchmarks/retime_sweep.py SCENARIO PLAN.npz OUT.jsonl RUNS [MODES]
        [--hz 10] [--sway-damping C] [--option NAME=VALUE ...]

RUNS: comma-separated sweep indices i (the study's 75-run sweep: friction variation
``variation_levels(75)[i]``, seed i, default gains). MODES: comma-separated ``plain`` (the
plan alone) and/or ``retime`` (:class:`~drake_crane.planning.retimer.Retimer` at ``--hz`` with
``--option`` fields of its ``RetimeOptions``; the retimer sets up its run as ``simulate
--retime``: the default settling time after the slowest retimed move could end, and the sway
damping, ``RETIME_GAIN`` unless ``--sway-damping`` gives the gain, 0: off). Each line:
collision, the smallest clearance [m], the rest state, goal error [m], the crane's stop time
and the settling time [s], the end of the last plan in effect [s], and for ``retime`` the
sway damping's gain [s], the calls, retimed plans, holds, whether the move was stopped for a
stuck axis, re-check failures, slowest rate, the largest path lag [s] and axis deviation [m]
the retimer saw, and the CPU time per call [s] (median, p99, max).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from drake_crane import files
from drake_crane.planning.retimer import RetimeOptions, Retimer
from drake_crane.scenario import load_scenario
from drake_crane.simulation.closed_loop import plan_scenario
from drake_crane.simulation.results import simulate_plan
from drake_crane.study.runner import variation_levels


def _value(default, text: str):
    """``text`` as a value of the type of ``default`` (a tuple: comma-separated floats; a bool: 1/true/yes/on)."""
    if isinstance(default, bool):
        return text.strip().lower() in ("1", "true", "yes", "on")
    if isinstance(default, tuple):
        return tuple(float(x) for x in text.split(",") if x)
    return text if isinstance(default, str) else type(default)(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("plan")
    parser.add_argument("out")
    parser.add_argument("runs")
    parser.add_argument("modes", nargs="?", default="plain,retime")
    parser.add_argument("--hz", type=float, default=10.0)
    parser.add_argument("--sway-damping", type=float, default=None, metavar="C",
                        help="the sway damping's gain [s] of the retimed runs (default: the retimer's, 0: off)")
    parser.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                        help="a RetimeOptions field (repeatable), e.g. evaluate=friction, max_step=0.05")
    args = parser.parse_args()
    given = dict(text.split("=", 1) for text in args.option)
    options = RetimeOptions(**{k: _value(getattr(RetimeOptions(), k), v) for k, v in given.items()})
    scenario, plan = load_scenario(args.scenario), files.load_plan(args.plan)
    levels = variation_levels(75)
    with open(args.out, "a") as fh:
        for i in (int(a) for a in args.runs.split(",")):
            for mode in args.modes.split(","):
                t0 = time.time()
                kw, retimer = {}, None
                if mode == "retime":
                    retimer = Retimer(plan_scenario(plan, scenario), plan, options)
                    kw = dict(replan=retimer, replan_hz=args.hz, sway_damping=args.sway_damping)
                sim = simulate_plan(scenario, plan, friction_variation=float(levels[i]), seed=i, **kw)
                m = sim.metrics
                col = m["collisions"]
                row = {"scenario": args.scenario, "run": i, "variation": float(levels[i]), "mode": mode,
                       "options": given if retimer else None, "hz": args.hz,
                       "sway_damping": float(sim.extras.get("sway_damping", 0.0)) if retimer else None,
                       "collision": bool(col["any"]),
                       "min_clearance": min(col["payload"]["min_clearance"], col["rope"]["min_clearance"]),
                       "rest": m["rest"]["state"], "goal_error": m["final"]["goal_error"],
                       "stop_time": m["stop_time"]["crane"], "settling": m["settling"].get("time"),
                       "plan_duration": m["plan_duration"], "wall": time.time() - t0}
                if retimer is not None:
                    cpu = [r.cpu_time for r in retimer.results]
                    done = retimer.summary()
                    row.update(calls=done["calls"], retimes=done["retimes"], holds=done["holds"],
                               stopped=done["stopped_at"] is not None, failures=done["failures"],
                               slowest=done["slowest_rate"], max_lag=done["max_lag"],
                               max_deviation=done["max_deviation"],
                               cpu_median=float(np.median(cpu)) if cpu else None,
                               cpu_p99=float(np.percentile(cpu, 99)) if cpu else None,
                               cpu_max=max(cpu) if cpu else None)
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
