"""``drake-crane study``: the comparative study of every scenario x every variant of the
``--vary`` axes (docs/STUDY.md), on Dask; the work is in :mod:`drake_crane.study`."""

from __future__ import annotations

import os
import time
from pathlib import Path

from ..errors import PlanningFailed, UserInputError
from ..files import versions
from ..models import MODELS
from ..planning.options import PlannerOptions
from ..scenario import Scenario, load_scenario
from ..study import tasks
from ..study.axes import Variant, make_variants, parse_vary
from ..study.outputs import write_study_outputs
from ..study.runner import Settings, check_manifest, check_variant_folders, run_variants, say, sweep_loop
from .options import flag_errors, planner_options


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


def settings_from_args(args, runs: int, options: PlannerOptions, scenarios=(),
                       replan_hz: float | None = None, retime_hz: float | None = None) -> Settings:
    """The study settings of ``run`` and ``study`` from their arguments (``--tuning-evaluations``
    checked), planner options (checked against every scenario) and ``--replan`` or ``--retime``
    (``study``)."""
    evaluations = args.tuning_evaluations
    if evaluations is None or evaluations < 1:
        raise UserInputError(f"must be a positive integer, got {evaluations}", field="--tuning-evaluations")
    for scenario in scenarios:
        with flag_errors():
            options.check_for(scenario)
    if replan_hz is not None and retime_hz is not None:
        raise UserInputError("give either --replan HZ (replan the rest of the move) or --retime HZ (slow the "
                             "plan down along its path), not both", field="--retime")
    with flag_errors({"retime_hz": "--retime"}):
        hz, loop = sweep_loop(replan_hz, retime_hz)  # checks the rate
    return Settings(runs=runs, seed=args.seed, planner=options, tuning_evaluations=int(evaluations),
                    replan_hz=hz, loop=loop)


def _engine_label(args, jobs: int | None) -> str:
    scheduler = args.scheduler
    if scheduler:
        return f"Dask scheduler {scheduler}"
    return f"Dask LocalCluster of {jobs or os.cpu_count()} workers"


def run_study(args) -> int:
    """``drake-crane study``: every scenario x every variant of the ``--vary`` axes."""
    if args.runs < 0:
        raise UserInputError(f"--runs must be >= 0, got {args.runs}")
    if args.jobs is not None and args.jobs < 1:
        raise UserInputError(f"must be a positive integer, got {args.jobs}", field="--jobs")
    scenarios = [load_scenario(s) for s in args.scenarios]
    axes = parse_vary(args.vary)
    options = planner_options(args)
    p = options.friction_uncertainty
    if p > 0 and "friction_uncertainty" in (n for n, _ in axes):
        raise UserInputError("give --friction-uncertainty or --vary friction_uncertainty=..., not both",
                             field="--friction-uncertainty")
    variants: list[Variant] = []
    for scenario, key in zip(scenarios, _folder_names(scenarios, args.scenarios)):
        for v in make_variants(scenario, key, axes, p):
            variants.append(v)
    settings = settings_from_args(args, args.runs, options, [v.scenario for v in variants], args.replan,
                                  args.retime)
    failed: dict[str, str] = {}
    feasible = []
    for v in variants:
        try:
            for model in MODELS:
                tasks.precheck(v.scenario, model, settings.plan_options(v.friction_uncertainty))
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
    studies, later = run_variants(feasible, out, settings, jobs=args.jobs, scheduler=args.scheduler)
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
