"""The comparative study (paper Sec. IV) and the main job.

Per scenario: plan CM, SM, NFM from the same seeded initial guess; tune the PI gains by
IAE on the NFM plan (``tuning.py``); simulate each plan in the nominal CM simulator; then
a robustness sweep of ``runs`` simulations per model with the simulator's dry friction
perturbed at levels spread evenly over 2 %..150 %. Run ``i`` uses seed ``seed + i`` for the
perturbation, the same for the three models, so they face the same frictions.

Every finished sweep run is appended to ``runs.jsonl`` at once, so an interrupted study
leaves all finished runs readable.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import figures
from .errors import PlanningFailed
from .io import Plan, Simulation, load_plan, save_plan, save_simulation, versions, write_text_atomic
from .scenario import Scenario, load_scenario, scenario_from_text
from .simulation import simulate_plan
from .simulation.controller import PIGains
from .simulation.uncertainty import dry_profiles, simulator_friction
from .tuning import TuningResult, save_gains, tune_gains

MODELS = ("CM", "SM", "NFM")
VARIATION_RANGE = (0.02, 1.5)


def say(message: str) -> None:
    """Progress output (stderr, flushed)."""
    print(message, file=sys.stderr, flush=True)


def variation_levels(runs: int) -> np.ndarray:
    """``runs`` friction-variation levels spread evenly over 2 %..150 %."""
    if runs == 1:
        return np.array([VARIATION_RANGE[0]])
    return np.linspace(*VARIATION_RANGE, runs)


def plan_models(scenario: Scenario, seed: int = 0, progress: Callable[[str], None] = say,
                force_headroom: float = 0.0) -> dict[str, Plan]:
    """Plan with CM, SM and NFM from the same seeded initial guess; raise if any fails.
    ``force_headroom`` [N]: see :func:`drake_crane.planning.plan_trajectory`."""
    from .planning import plan_trajectory

    plans = {}
    for model in MODELS:
        progress(f"[{scenario.name}] planning with {model} ...")
        result = plan_trajectory(scenario, model, seed=seed, progress=lambda m: None,
                                 force_headroom=force_headroom)
        plan = result.plan
        if not plan.success:
            raise PlanningFailed(f"{scenario.name}: the {model} plan failed: {result.summary()}")
        progress(f"[{scenario.name}] {model}: T = {plan.duration:.3f} s, solve {plan.solve_time:.1f} s")
        plans[model] = plan
    return plans


def record(scenario_name: str, model: str, run: int, variation: float, seed: int, sim: Simulation) -> dict:
    """One sweep run as a flat JSON-ready row."""
    m = sim.metrics
    col = m["collisions"]
    stop = m["stop_time"]
    return {
        "scenario": scenario_name, "model": model, "run": run, "variation": float(variation),
        "seed": int(seed), "collision": bool(col["any"]),
        "payload_collision_samples": col["payload"]["samples"],
        "rope_collision_samples": col["rope"]["samples"],
        "max_penetration": max(col["payload"]["max_depth"], col["rope"]["max_depth"]),
        "stop_time": stop["crane"], "stop_time_trolley": stop["trolley"], "stop_time_rope": stop["rope"],
        "residual_oscillation": m["residual_oscillation"],
        "max_tracking_error": m["tracking"]["max"], "rms_tracking_error": m["tracking"]["rms"],
        "saturation_x": m["saturation_time"]["x"], "saturation_y": m["saturation_time"]["y"],
        "saturation_hoist": m["saturation_time"]["hoist"],
        "iae_sum": float(sum(m["iae"].values())),
        "real_time_factor": m.get("solver", {}).get("real_time_factor"),
    }


# ----------------------------------------------------------------------------- sweep workers
_WORKER: dict = {}


def _init_worker(scenario_text: str, plan_paths: dict[str, str], gains: dict) -> None:
    if mp.parent_process() is not None:  # a pool worker: Ctrl-C is the parent's to handle
        # (already ignored since birth, see run_sweep; also for a worker the pool replaces)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["scenario"] = scenario_from_text(scenario_text)
    _WORKER["plans"] = {m: load_plan(p) for m, p in plan_paths.items()}
    _WORKER["gains"] = PIGains.from_dict(gains)


def _run_task(task: tuple[str, int, float, int]) -> dict:
    model, run, variation, seed = task
    scenario = _WORKER["scenario"]
    sim = simulate_plan(scenario, _WORKER["plans"][model], _WORKER["gains"],
                        friction_variation=variation, seed=seed)
    return record(scenario.name, model, run, variation, seed, sim)


def _progress_bar(done: int, total: int, began: float, label: str) -> None:
    """A one-line progress bar on a terminal; on a pipe or log file, one line per 10 %."""
    if not sys.stderr.isatty():
        if done == total or done * 10 // total != (done - 1) * 10 // total:
            elapsed = time.perf_counter() - began
            sys.stderr.write(f"{label}: {done}/{total} runs, {elapsed:.0f} s\n")
            sys.stderr.flush()
        return
    width = 30
    filled = int(width * done / max(total, 1))
    elapsed = time.perf_counter() - began
    eta = elapsed / done * (total - done) if done else 0.0
    sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
                     f"elapsed {elapsed:5.0f} s, eta {eta:4.0f} s")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def run_sweep(scenario: Scenario, plan_paths: dict[str, Path], gains: PIGains, runs: int, *,
              seed: int = 0, jobs: int | None = None, log_path: Path | None = None,
              progress: bool = True) -> list[dict]:
    """The robustness sweep: ``runs`` perturbed simulations per model, in parallel.

    The workers are *spawned* processes (a fresh interpreter each, safe with Drake's
    threads), which re-import the calling script: call this from a script only under
    ``if __name__ == "__main__":``, or with ``jobs=1``.
    """
    levels = variation_levels(runs)
    tasks = [(model, i, float(p), seed + i) for i, p in enumerate(levels) for model in plan_paths]
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(tasks)))
    init_args = (scenario.source_text, {m: str(p) for m, p in plan_paths.items()}, gains.to_dict())
    rows: list[dict] = []
    began = time.perf_counter()
    log = open(log_path, "a") if log_path else None
    pool = None  # (Ctrl-C while the pool starts must not turn into a NameError below)
    try:
        if jobs == 1:
            _init_worker(*init_args)
            results = map(_run_task, tasks)
            pool = None
        else:
            # Workers are born ignoring Ctrl-C (an ignored signal stays ignored across the
            # spawn's exec, and Python then installs no handler): a Ctrl-C while a worker still
            # imports Drake must not print its traceback. Ctrl-C is the parent's to handle.
            handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                pool = mp.get_context("spawn").Pool(jobs, initializer=_init_worker, initargs=init_args)
            finally:
                signal.signal(signal.SIGINT, handler)
            results = pool.imap_unordered(_run_task, tasks)
        for row in results:
            rows.append(row)
            if log:
                log.write(json.dumps(row) + "\n")
                log.flush()
            if progress:
                _progress_bar(len(rows), len(tasks), began, f"[{scenario.name}] sweep")
        if pool:
            pool.close()
            pool.join()
    except BaseException:
        if jobs > 1 and pool is not None:
            pool.terminate()
        if progress and rows and sys.stderr.isatty():
            sys.stderr.write("\n")  # end the progress bar's line before the error message
        raise
    finally:
        if log:
            log.close()
    rows.sort(key=lambda r: (r["model"], r["run"]))
    return rows


# ----------------------------------------------------------------------------- per scenario
@dataclass
class ScenarioStudy:
    scenario: Scenario
    plans: dict[str, Plan]
    tuning: TuningResult | None
    gains: PIGains
    nominal: dict[str, Simulation]
    records: list[dict] = field(default_factory=list)
    figures: dict[str, list[Path]] = field(default_factory=dict)
    wall_time: dict[str, float] = field(default_factory=dict)
    folder: str = ""  # output sub-folder in a multi-scenario report ("" = the report's own)
    force_headroom: float = 0.0  # [N] the plans' force headroom (plan_trajectory)


def study_scenario(scenario: Scenario, out: Path, *, runs: int, seed: int = 0, jobs: int | None = None,
                   tune: bool = True, tuning_evaluations: int = 120,
                   plans: dict[str, Plan] | None = None, force_headroom: float = 0.0,
                   progress: Callable[[str], None] = say) -> ScenarioStudy:
    """Plans, tuning, nominal comparison, sweep and figures of one scenario into ``out``.

    ``plans`` (successful CM, SM and NFM plans) skips the planning step, e.g. to re-run
    the study on plans made earlier.
    """
    out.mkdir(parents=True, exist_ok=True)
    wall = {}
    t0 = time.perf_counter()
    if plans is None:
        plans = plan_models(scenario, seed, progress, force_headroom=force_headroom)
    elif set(plans) != set(MODELS) or not all(p.success for p in plans.values()):
        raise PlanningFailed("the study needs successful CM, SM and NFM plans")
    wall["planning"] = time.perf_counter() - t0
    plan_paths = {m: save_plan(out / f"plan_{m}.npz", p) for m, p in plans.items()}
    t0 = time.perf_counter()
    tuning = None
    gains = PIGains()
    if tune:
        progress(f"[{scenario.name}] tuning the PI gains by IAE on the NFM plan ...")
        tuning = tune_gains(scenario, plans["NFM"], max_evaluations=tuning_evaluations, progress=progress)
        gains = tuning.gains
        save_gains(out / "gains.json", tuning)
        progress(f"[{scenario.name}] gains: {json.dumps(gains.to_dict())} "
                 f"(summed IAE {tuning.initial_iae:.4f} -> {tuning.iae:.4f} m s, {tuning.evaluations} runs)")
    wall["tuning"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    nominal = {}
    for model, plan in plans.items():
        sim = simulate_plan(scenario, plan, gains)
        save_simulation(out / f"sim_{model}.npz", sim)
        nominal[model] = sim
    wall["nominal"] = time.perf_counter() - t0
    records: list[dict] = []
    t0 = time.perf_counter()
    if runs > 0:
        log_path = out / "runs.jsonl"
        log_path.unlink(missing_ok=True)
        records = run_sweep(scenario, plan_paths, gains, runs, seed=seed, jobs=jobs, log_path=log_path)
    wall["sweep"] = time.perf_counter() - t0
    study = ScenarioStudy(scenario, plans, tuning, gains, nominal, records, wall_time=wall,
                          force_headroom=float(force_headroom))
    study.figures = scenario_figures(study, out)
    return study


def scenario_figures(study: ScenarioStudy, out: Path) -> dict[str, list[Path]]:
    s = study.scenario
    figs = {
        "guess_vs_optimized": figures.guess_vs_optimized(s, study.plans["CM"], out / "fig_guess_vs_optimized"),
        "forces": figures.forces(s, study.nominal, out / "fig_forces"),
        "trajectories": figures.trajectories(s, study.plans, study.nominal, out / "fig_trajectories"),
    }
    if study.records:
        levels = sorted({(r["variation"], r["seed"]) for r in study.records})
        profiles = []
        for variation, seed in levels:
            prof = dry_profiles(simulator_friction(s, variation, seed), s)
            prof["variation"] = variation
            profiles.append(prof)
        figs["friction_profiles"] = figures.friction_profiles(s, profiles, out / "fig_friction_profiles")
        figs["sweep"] = figures.sweep(s.name, study.records, out / "fig_sweep")
        figs["collision_rate"] = figures.collision_rate(s.name, study.records, out / "fig_collision_rate")
    return figs


def write_runs_csv(path: Path, records: list[dict]) -> None:
    if not records:
        return
    keys = list(records[0])
    lines = [",".join(keys)]
    for r in records:
        lines.append(",".join("" if r[k] is None else str(r[k]) for k in keys))
    write_text_atomic(path, "\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- commands
def _folder_names(scenarios: list[Scenario], sources: list[str]) -> list[str]:
    """One output folder per scenario: its name (else its file name), made unique."""
    names: list[str] = []
    for scenario, source in zip(scenarios, sources):
        base = scenario.name or Path(source).stem or "scenario"
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


def run_study(args) -> int:
    """``drake-crane study``: the full study over one or more scenarios."""
    from .report import write_study_report

    scenarios = [load_scenario(s) for s in args.scenarios]
    if args.runs < 0:
        from .errors import UserInputError
        raise UserInputError("--runs must be >= 0")
    out = Path(args.output)
    began = time.perf_counter()
    studies = []
    from .planning.command import check_force_headroom

    headroom = [check_force_headroom(s, getattr(args, "force_headroom", 0.0)) for s in scenarios]
    for scenario, folder, h in zip(scenarios, _folder_names(scenarios, args.scenarios), headroom):
        study = study_scenario(scenario, out / folder, runs=args.runs, seed=args.seed, jobs=args.jobs,
                               force_headroom=h)
        study.folder = folder
        studies.append(study)
    all_records = [r for s in studies for r in s.records]
    write_runs_csv(out / "runs.csv", all_records)
    write_text_atomic(out / "runs.json", json.dumps(all_records, indent=1))
    total = time.perf_counter() - began
    report = write_study_report(out, studies, total_wall_time=total, versions=versions())
    say(f"study finished in {total:.0f} s; report: {report}")
    print(report)
    return 0


def run_main(args) -> int:
    """``drake-crane run``: plan CM/SM/NFM, simulate, report and HTML replay (the main job)."""
    from .report import write_study_report
    from .visualization import write_html_replay

    from .planning.command import check_force_headroom

    scenario = load_scenario(args.scenario)
    headroom = check_force_headroom(scenario, getattr(args, "force_headroom", 0.0))
    out = Path(args.output)
    began = time.perf_counter()
    study = study_scenario(scenario, out, runs=0, seed=args.seed, tune=True, tuning_evaluations=40,
                           force_headroom=headroom)
    html = write_html_replay(scenario, study.plans, study.nominal, out / "replay.html")
    total = time.perf_counter() - began
    report = write_study_report(out, [study], total_wall_time=total, versions=versions(),
                                html_replay=html, flat=True)
    say(f"done in {total:.0f} s")
    print(f"report: {report}\nreplay: {html}")
    return 0
