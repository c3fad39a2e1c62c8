"""``drake-crane study`` and ``drake-crane run``, and the Python entry points of the study."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from ..errors import PlanningFailed, UserInputError
from ..io import Plan, versions
from ..scenario import Scenario, load_scenario
from ..simulation.controller import PIGains
from ..tuning import TUNING_EVALUATIONS
from . import tasks
from .axes import BASE_VARIANT, Variant, make_variants, parse_vary
from .engine import dask_client, drain, progress_bar
from .runner import MODELS, ScenarioStudy, Settings, check_manifest, check_variant_folders, run_variants, say
from .runner import variation_levels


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


def _settings(args, runs: int) -> Settings:
    evaluations = getattr(args, "tuning_evaluations", TUNING_EVALUATIONS)
    if evaluations is None or evaluations < 1:
        raise UserInputError(f"must be a positive integer, got {evaluations}", field="--tuning-evaluations")
    return Settings(runs=runs, seed=args.seed, force_headroom=float(getattr(args, "force_headroom", 0.0) or 0.0),
                    tuning_evaluations=int(evaluations))


def _engine_label(args, jobs: int | None) -> str:
    scheduler = getattr(args, "scheduler", None)
    if scheduler:
        return f"Dask scheduler {scheduler}"
    import os
    return f"Dask LocalCluster of {jobs or os.cpu_count()} workers"


def run_study(args) -> int:
    """``drake-crane study``: every scenario x every variant of the ``--vary`` axes."""
    from ..planning.command import check_force_headroom, check_friction_uncertainty
    from .outputs import write_study_outputs

    if args.runs < 0:
        raise UserInputError(f"--runs must be >= 0, got {args.runs}")
    if args.jobs is not None and args.jobs < 1:
        raise UserInputError(f"must be a positive integer, got {args.jobs}", field="--jobs")
    scenarios = [load_scenario(s) for s in args.scenarios]
    axes = parse_vary(getattr(args, "vary", None))
    p = check_friction_uncertainty(getattr(args, "friction_uncertainty", 0.0))
    if p > 0 and "friction_uncertainty" in (n for n, _ in axes):
        raise UserInputError("give --friction-uncertainty or --vary friction_uncertainty=..., not both",
                             field="--friction-uncertainty")
    settings = _settings(args, args.runs)
    variants: list[Variant] = []
    for scenario, key in zip(scenarios, _folder_names(scenarios, args.scenarios)):
        for v in make_variants(scenario, key, axes, p):
            check_force_headroom(v.scenario, settings.force_headroom)
            variants.append(v)
    failed: dict[str, str] = {}
    feasible = []
    for v in variants:
        try:
            for model in MODELS:
                tasks.precheck(v.scenario, model, settings.force_headroom, v.friction_uncertainty)
        except PlanningFailed as e:
            failed[v.folder] = f"{v.folder}: the {model} plan: {e}"
        else:
            feasible.append(v)
    if not feasible:
        raise PlanningFailed("; ".join(failed.values()))
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserInputError("is not a folder (Not a directory); give the study's output folder",
                             field="--output", source=str(out))
    check_manifest(out, settings)
    check_variant_folders(out, variants)
    began = time.perf_counter()
    studies, later = run_variants(feasible, out, settings, jobs=args.jobs, scheduler=getattr(args, "scheduler", None))
    failed.update(later)
    if not studies:
        raise PlanningFailed("; ".join(failed.values()))
    total = time.perf_counter() - began
    report = write_study_outputs(out, studies, total_wall_time=total, versions=versions(),
                                 engine=_engine_label(args, args.jobs),
                                 failed=[(v, failed[v.folder]) for v in variants if v.folder in failed])
    say(f"study finished in {total:.0f} s; report: {report}")
    print(report)
    return 0


def study_scenario(scenario: Scenario, out: Path, *, runs: int, seed: int = 0, jobs: int | None = None,
                   tune: bool = True, tuning_evaluations: int = TUNING_EVALUATIONS,
                   plans: dict[str, Plan] | None = None, force_headroom: float = 0.0,
                   friction_uncertainty: float = 0.0, scheduler: str | None = None,
                   progress: Callable[[str], None] = say) -> ScenarioStudy:
    """Plans, tuning, nominal comparison, sweep and figures of one scenario into ``out``
    (computed afresh). ``plans`` (successful CM, SM and NFM plans) skips the planning."""
    if plans is not None and (set(plans) != set(MODELS) or not all(p.success for p in plans.values())):
        raise PlanningFailed("the study needs successful CM, SM and NFM plans")
    variant = Variant(scenario.name, BASE_VARIANT, {}, scenario, float(friction_uncertainty), ".")
    if plans is None:
        for model in MODELS:
            tasks.precheck(scenario, model, float(force_headroom), float(friction_uncertainty))
    settings = Settings(runs=runs, seed=seed, force_headroom=float(force_headroom),
                        tuning_evaluations=tuning_evaluations, tune=tune)
    studies, failed = run_variants([variant], Path(out), settings, jobs=jobs, scheduler=scheduler, resume=False,
                                   plans=plans, message=progress, show_bar=progress is say)
    if failed:
        raise PlanningFailed("; ".join(failed.values()))
    (study,) = studies
    study.folder = ""
    return study


def run_sweep(scenario: Scenario, plan_paths: dict[str, Path], gains: PIGains, runs: int, *,
              seed: int = 0, jobs: int | None = None, log_path: Path | None = None,
              progress: bool = True, scheduler: str | None = None) -> list[dict]:
    """The robustness sweep alone: ``runs`` perturbed simulations per plan, on Dask; each
    finished run is appended to ``log_path`` at once."""
    import json

    rows: list[dict] = []
    text = scenario.source_text
    labels = {"scenario": scenario.name, "variant": BASE_VARIANT}
    with dask_client(jobs, scheduler) as client:
        plan_f = {m: client.scatter([{"model": m, "file": Path(p).read_bytes()}])[0] for m, p in plan_paths.items()}
        gains_f = client.scatter([gains.to_dict()])[0]

        def done(row: dict) -> None:
            rows.append(row)
            if log_path:
                with open(log_path, "a") as f:
                    f.write(json.dumps(row) + "\n")

        handlers = {client.submit(tasks.sweep_task, text, plan_f[m], gains_f, labels, i, float(p), seed + i,
                                  pure=False): done
                    for i, p in enumerate(variation_levels(runs)) for m in plan_paths}
        drain(client, handlers, progress_bar(len(handlers), f"[{scenario.name}] sweep", enabled=progress))
    rows.sort(key=lambda r: (r["model"], r["run"]))
    return rows


def run_main(args) -> int:
    """``drake-crane run``: plan CM/SM/NFM, tune, simulate, report and HTML replay (the main job)."""
    from ..planning.command import check_force_headroom, check_friction_uncertainty
    from ..report import write_study_report
    from ..visualization import write_html_replay

    scenario = load_scenario(args.scenario)
    headroom = check_force_headroom(scenario, getattr(args, "force_headroom", 0.0))
    p = check_friction_uncertainty(getattr(args, "friction_uncertainty", 0.0))
    settings = _settings(args, 0)
    out = Path(args.output)
    began = time.perf_counter()
    study = study_scenario(scenario, out, runs=0, seed=args.seed, tuning_evaluations=settings.tuning_evaluations,
                           force_headroom=headroom, friction_uncertainty=p, jobs=getattr(args, "jobs", None))
    html = write_html_replay(scenario, study.plans, study.nominal, out / "replay.html")
    total = time.perf_counter() - began
    report = write_study_report(out, [study], total_wall_time=total, versions=versions(),
                                html_replay=html, flat=True)
    say(f"done in {total:.0f} s")
    print(f"report: {report}\nreplay: {html}")
    return 0
