"""The price of robustness: T against collision rate for robust plans and force headroom.

Usage::

    python examples/robust_tradeoff.py OUT_DIR [--scenarios three_obstacles hoist_over]
        [--uncertainty 0,0.1,0.2,0.3,0.4] [--headroom 0.25,0.5,0.75] [--runs 75] [--jobs 2]

Per scenario: the PI gains are tuned on the NFM plan (the study's procedure); CM
plans are made robust to a dry-friction band P (``--friction-uncertainty``) and, for
comparison, with a uniform force headroom N (``--force-headroom``); each plan runs the
study's sweep (``runs`` simulations, dry friction perturbed 2 %..150 %, run i with seed i).
Writes ``tradeoff.csv`` (one row per plan), ``runs.csv`` (every run) and
``tradeoff.png``/``.svg`` (T against the collision rate among the runs with variation
<= P, and among all runs; headroom plans beside them at their own T), and prints a table.
Plans and gains are cached in OUT_DIR (a second call only re-simulates); ``--plot-only``
redraws the figure from ``tradeoff.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from drake_crane.files import load_plan, save_plan
from drake_crane.planning import plan_trajectory
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.controller import PIGains
from drake_crane.study import variation_levels
from drake_crane.study.tuning import tune_gains


def _plan(scenario, folder: Path, model: str, uncertainty: float = 0.0, headroom: float = 0.0):
    path = folder / f"{model}_P{uncertainty:g}_H{headroom:g}.npz"
    if path.exists():
        return path, load_plan(path)
    result = plan_trajectory(scenario, model, seed=0, progress=None, friction_uncertainty=uncertainty,
                             force_headroom=headroom)
    if not result.success:
        raise SystemExit(f"{scenario.name}: {model} plan (P {uncertainty}, headroom {headroom}) failed:\n"
                         f"{result.summary()}")
    save_plan(path, result.plan)
    print(f"  planned {model} P = {uncertainty:g}, headroom = {headroom:g} N: T = {result.T:.4f} s", flush=True)
    return path, result.plan


def _gains(scenario, folder: Path) -> PIGains:
    path = folder / "gains.json"
    if not path.exists():
        _, nfm = _plan(scenario, folder, "NFM")
        path.write_text(json.dumps(tune_gains(scenario, nfm).gains.to_dict(), indent=2))
    return PIGains.from_dict(json.loads(path.read_text()))


def _run(task) -> dict:
    name, plan_path, gains, run, variation = task
    m = simulate_plan(load_scenario(name), load_plan(plan_path), PIGains.from_dict(gains),
                      friction_variation=variation, seed=run).metrics
    return {"run": run, "variation": variation, "collision": bool(m["collisions"]["any"]),
            "at_rest": m["stop_time"]["crane"] is not None, "max_tracking_error": m["tracking"]["max"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path)
    parser.add_argument("--scenarios", nargs="+", default=["three_obstacles", "hoist_over"])
    parser.add_argument("--uncertainty", default="0,0.1,0.2,0.3,0.4")
    parser.add_argument("--headroom", default="0.25,0.5,0.75")
    parser.add_argument("--runs", type=int, default=75)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--plot-only", action="store_true", help="redraw the figure from OUT_DIR/tradeoff.csv")
    args = parser.parse_args()
    if args.plot_only:
        with open(args.out / "tradeoff.csv") as f:
            plot([{k: (v if k in ("scenario", "kind") else float(v or "nan")) for k, v in r.items()}
                  for r in csv.DictReader(f)], args.out)
        return
    bands = [float(v) for v in args.uncertainty.split(",")]
    headrooms = [float(v) for v in args.headroom.split(",") if v]
    rows, runs = [], []
    levels = variation_levels(args.runs)
    with ProcessPoolExecutor(args.jobs) as pool:
        for name in args.scenarios:
            scenario = load_scenario(name)
            folder = args.out / name
            folder.mkdir(parents=True, exist_ok=True)
            print(f"[{name}]", flush=True)
            gains = _gains(scenario, folder).to_dict()
            cases = [("uncertainty", P, *_plan(scenario, folder, "CM", uncertainty=P)) for P in bands]
            cases += [("headroom", h, *_plan(scenario, folder, "CM", headroom=h)) for h in headrooms]
            for kind, value, path, plan in cases:
                tasks = [(name, str(path), gains, i, float(v)) for i, v in enumerate(levels)]
                done = list(pool.map(_run, tasks))
                band = value if kind == "uncertainty" else 0.3
                inside = [r for r in done if r["variation"] <= band + 1e-12]
                row = {"scenario": name, "kind": kind, "value": value, "T": plan.duration,
                       "band": band, "runs_in_band": len(inside),
                       "collisions_in_band": sum(r["collision"] for r in inside),
                       "not_at_rest_in_band": sum(not r["at_rest"] for r in inside),
                       "collisions_le_30": sum(r["collision"] for r in done if r["variation"] <= 0.3 + 1e-12),
                       "runs_le_30": sum(r["variation"] <= 0.3 + 1e-12 for r in done),
                       "collisions_all": sum(r["collision"] for r in done), "runs_all": len(done),
                       "first_collision": min((r["variation"] for r in done if r["collision"]), default=None),
                       "median_max_error_mm": 1000 * float(np.median([r["max_tracking_error"] for r in done]))}
                rows.append(row)
                runs += [{"scenario": name, "kind": kind, "value": value, **r} for r in done]
                print(f"  {kind} {value:g}: T {plan.duration:.3f} s, collisions in band (v <= {band:g}) "
                      f"{row['collisions_in_band']}/{row['runs_in_band']}, v <= 0.3 {row['collisions_le_30']}/"
                      f"{row['runs_le_30']}, all {row['collisions_all']}/{row['runs_all']}, first at "
                      f"{row['first_collision']}, not at rest in band {row['not_at_rest_in_band']}", flush=True)
    for file, data in (("tradeoff.csv", rows), ("runs.csv", runs)):
        with open(args.out / file, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(data[0]))
            w.writeheader()
            w.writerows(data)
    plot(rows, args.out)


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        for kind, colour, label in (("uncertainty", "tab:blue", "robust, P"), ("headroom", "tab:orange", "headroom, N")):
            sel = sorted((r for r in rows if r["scenario"] == name and r["kind"] == kind), key=lambda r: r["T"])
            if not sel:
                continue
            T = [r["T"] for r in sel]
            marker = "o" if kind == "uncertainty" else "s"
            le30 = [100 * r["collisions_le_30"] / r["runs_le_30"] for r in sel]
            every = [100 * r["collisions_all"] / r["runs_all"] for r in sel]
            if kind == "uncertainty":  # P = 0 has no run inside its band: not drawn
                band = [100 * r["collisions_in_band"] / r["runs_in_band"] if r["runs_in_band"] else np.nan
                        for r in sel]
                ax.plot(T, band, marker + "-", color=colour, lw=2, label=f"{label}: runs with variation <= P")
            ax.plot(T, le30, marker + ":", color=colour, label=f"{label}: runs with variation <= 30 %")
            ax.plot(T, every, marker + "--", color=colour, alpha=0.6, label=f"{label}: all runs (2..150 %)")
            offset = (-14, 6) if kind == "uncertainty" else (5, -12)
            for r, y in zip(sel, every):
                ax.annotate(f"{r['value']:g}", (r["T"], y), textcoords="offset points", xytext=offset,
                            fontsize=8, color=colour)
        ax.set_title(name)
        ax.set_xlabel("T of the CM plan [s]")
        ax.set_ylabel("collision rate [%]")
        ax.set_ylim(-3, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("The price of robustness: robust plans (--friction-uncertainty P) vs force headroom")
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(out / f"tradeoff.{ext}", dpi=130)
    print(f"wrote {out / 'tradeoff.csv'}, {out / 'runs.csv'}, {out / 'tradeoff.png'}")


if __name__ == "__main__":
    sys.exit(main())
