"""The price of one plan for every load: T against the width of the payload-mass range.

Usage::

    python examples/payload_range_price.py OUT_DIR [--scenarios three_obstacles hoist_over]
        [--widths 0,0.1,0.2,0.3] [--uncertainty 0,0.3] [--runs 20] [--jobs 2] [--plot-only]

Per scenario, width w and friction band P: the CM plan for ``--payload-mass`` 0.5 (1 -+ w) kg
(w = 0: the nominal plan) with ``--friction-uncertainty P``; a range the hoist cannot carry
is recorded as infeasible (the pre-check's message). Every plan then runs the same
random-load sweep, so the collision rates compare: ``runs`` simulations with the default
gains, run i carrying a payload drawn uniformly in 0.35-0.65 kg and a dry-friction variation
drawn uniformly in 2 %..30 % (seeded by i), with the lift feedforward (recomputed for the
run's mass) and with the plan's. Writes ``price.csv`` (one row per plan), ``runs.csv`` and
``price.png``/``.svg`` (T against the range width, one line per P, the collision rates
written beside the points) and prints a Markdown table. Plans are cached in OUT_DIR;
``--plot-only`` (as in examples/robust_tradeoff.py) only redraws the figure and the table
from OUT_DIR/price.csv.
"""

from __future__ import annotations

import argparse
import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from drake_crane.errors import PlanningFailed
from drake_crane.files import load_plan, save_plan
from drake_crane.notices import WarningSummary, recorded_warnings
from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan

LOADS = (0.35, 0.65)  # the sweep's payload masses [kg]
VARIATIONS = (0.02, 0.3)  # the sweep's dry-friction variations


def _plan(name: str, folder: Path, width: float, P: float):
    """(plan, planning wall time [s]) or (None, reason) for one width and band."""
    path = folder / f"{name}_w{width:g}_P{P:g}.npz"
    if path.exists():
        plan = load_plan(path)
        return plan, float(plan.extras.get("planning_wall_time", np.nan))
    scenario = load_scenario(name)
    m = scenario.crane.mass_payload
    masses = None if width == 0 else (m * (1 - width), m * (1 + width))
    try:
        result = plan_trajectory(scenario, "CM", seed=0, progress=None, payload_mass=masses, friction_uncertainty=P)
    except PlanningFailed as e:
        return None, str(e)
    if not result.success:
        return None, f"no verified plan: {result.status}"
    result.plan.extras["planning_wall_time"] = np.array(result.total_time)
    save_plan(path, result.plan)
    print(f"  {name} width {width:g} P {P:g}: T = {result.T:.3f} s ({result.total_time:.0f} s)", flush=True)
    return result.plan, result.total_time


def _run(args) -> dict:
    name, path, i, mode = args
    rng = np.random.default_rng([25, i])
    mass, variation = float(rng.uniform(*LOADS)), float(rng.uniform(*VARIATIONS))
    with recorded_warnings() as caught:  # a load outside the plan's range: summarized in main
        m = simulate_plan(load_scenario(name), load_plan(path), friction_variation=variation, seed=i,
                          payload_mass=mass, feedforward=mode).metrics
    return {"run": i, "feedforward": mode, "payload_mass": mass, "variation": variation, "warnings": caught,
            "collision": bool(m["collisions"]["any"]), "rest_state": m["rest"]["state"],
            "max_tracking_error": m["tracking"]["max"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--scenarios", nargs="+", default=["three_obstacles", "hoist_over"])
    ap.add_argument("--widths", default="0,0.1,0.2,0.3")
    ap.add_argument("--uncertainty", default="0,0.3")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--plot-only", action="store_true", help="redraw figure and table from OUT/price.csv")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.plot_only:
        rows = _read_csv(out / "price.csv")
        _figure(rows, out / "price", a.runs)
        print(_table(rows, a.runs))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    widths = [float(w) for w in a.widths.split(",")]
    bands = [float(p) for p in a.uncertainty.split(",")]
    rows, runs = [], []
    summary = WarningSummary()
    for name in a.scenarios:
        for P in bands:
            for w in widths:
                plan, info = _plan(name, out, w, P)
                row = {"scenario": name, "width": w, "P": P, "T": None, "planning_time": None, "note": ""}
                if plan is None:
                    row["note"] = "infeasible: " + info.split("Violated: ")[-1][:160]
                    rows.append(row)
                    continue
                row["T"], row["planning_time"] = plan.duration, info
                path = str(out / f"{name}_w{w:g}_P{P:g}.npz")
                jobs = [(name, path, i, mode) for i in range(a.runs) for mode in ("lift", "plan")]
                with ProcessPoolExecutor(a.jobs) as pool:
                    done = list(pool.map(_run, jobs))
                for r in done:
                    summary.add(r.pop("warnings"))
                for mode in ("lift", "plan"):
                    mine = [r for r in done if r["feedforward"] == mode]
                    row[f"collisions_{mode}"] = sum(r["collision"] for r in mine)
                    row[f"at_rest_{mode}"] = sum(r["rest_state"] == "at rest" for r in mine)
                runs += [{"scenario": name, "width": w, "P": P, **r} for r in done]
                rows.append(row)
    _write_csv(out / "price.csv", rows)
    _write_csv(out / "runs.csv", runs)
    _figure(rows, out / "price", a.runs)
    print(_table(rows, a.runs))
    for line in summary.lines():
        print(f"warning: {line}", file=sys.stderr)
    return 0


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)


def _read_csv(path: Path) -> list[dict]:
    """The rows of price.csv with numbers as numbers (empty cells: None)."""
    def value(key: str, text: str):
        if text == "" or key == "note" or key == "scenario":
            return None if text == "" and key not in ("note", "scenario") else text
        return float(text) if key in ("width", "P", "T", "planning_time") else int(float(text))
    with open(path, newline="") as f:
        return [{k: value(k, v) for k, v in row.items()} for row in csv.DictReader(f)]


def _table(rows: list[dict], runs: int) -> str:
    lines = ["| scenario | payload mass | P | T [s] | T vs nominal | collisions (lift / plan feedforward) "
             f"of {runs} | at rest (lift / plan) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        base = next((b["T"] for b in rows if b["scenario"] == r["scenario"] and b["width"] == 0 and b["P"] == 0), None)
        masses = "0.5 kg" if r["width"] == 0 else f"0.5 kg +-{r['width']:.0%}"
        if r["T"] is None:
            lines.append(f"| {r['scenario']} | {masses} | {r['P']:g} | - | {r['note']} | - | - |")
            continue
        cost = f"{100 * (r['T'] / base - 1):+.1f} %" if base else "-"
        lines.append(f"| {r['scenario']} | {masses} | {r['P']:g} | {r['T']:.3f} | {cost} | "
                     f"{r['collisions_lift']} / {r['collisions_plan']} | {r['at_rest_lift']} / {r['at_rest_plan']} |")
    return "\n".join(lines)


def _figure(rows: list[dict], path: Path, runs: int) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({r["scenario"] for r in rows})
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for P in sorted({r["P"] for r in rows}):
            pts = [r for r in rows if r["scenario"] == name and r["P"] == P and r["T"] is not None]
            x = [100 * r["width"] for r in pts]
            ax.plot(x, [r["T"] for r in pts], "o-", label=f"P = {P:g}")
            for xi, r in zip(x, pts):
                ax.annotate(f"{r['collisions_lift']}/{r['collisions_plan']}", (xi, r["T"]), textcoords="offset points",
                            xytext=(4, 4), fontsize=8)
        ax.set_title(f"{name}: T of the CM plan")
        ax.set_xlabel("payload-mass range +- [% of 0.5 kg]")
        ax.set_ylabel("T [s]")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle(f"labels: collisions of {runs} random-load runs (0.35-0.65 kg, friction 2-30 %), "
                 "lift / plan feedforward", fontsize=9, y=0.02, va="bottom")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    for ext in ("png", "svg"):
        fig.savefig(path.with_suffix(f".{ext}"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
