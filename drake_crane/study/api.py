"""The Python entry points of the study: one scenario's whole study (:func:`study_scenario`)
and the robustness sweep alone (:func:`run_sweep`)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Callable

from ..errors import PlanningFailed
from ..files import Plan
from ..models import MODELS
from ..notices import WarningSummary
from ..planning.options import PlannerOptions
from ..scenario import Scenario
from ..simulation.controller import PIGains
from .tuning import TUNING_EVALUATIONS
from . import tasks
from .axes import BASE_VARIANT, Variant
from .engine import dask_client, drain, progress_bar
from .runner import ScenarioStudy, Settings, run_variants, say, sweep_loop, variation_levels


def study_scenario(scenario: Scenario, out: Path, *, runs: int, seed: int = 0, jobs: int | None = None,
                   tune: bool = True, tuning_evaluations: int = TUNING_EVALUATIONS,
                   plans: dict[str, Plan] | None = None, options: PlannerOptions | None = None,
                   scheduler: str | None = None, progress: Callable[[str], None] = say,
                   replan_hz: float | None = None, retime_hz: float | None = None) -> ScenarioStudy:
    """The paper's comparison on one scenario, computed afresh into ``out``.

    Plans CM, SM and NFM from the same seeded guess, tunes the PI gains on the NFM plan,
    simulates each plan nominally and in ``runs`` friction-perturbed runs, and writes the
    files, figures and report (docs/FORMAT.md, "Study folder").

    Args:
        scenario: The scenario.
        out: The output folder.
        runs: Sweep runs per model; run i perturbs the dry friction by a level spread evenly
            over 2 %..150 %, with seed ``seed + i``.
        seed: The RRT* seed of the plans and the first sweep seed.
        jobs: Local Dask workers (default: all cores); ignored with ``scheduler``.
        tune: Tune the gains (False: the crane's default gains).
        tuning_evaluations: Closed-loop runs of the tuning after its start.
        plans: Successful CM, SM and NFM plans to use instead of planning.
        options: The plans' :class:`~drake_crane.planning.options.PlannerOptions` (default: its
            defaults): force headroom, friction band, payload-mass range, ... With a
            ``payload_mass`` range each sweep run carries a mass drawn uniformly in it,
            simulated with both feedforward modes.
        scheduler: The address of an existing Dask scheduler (``tcp://host:8786``).
        progress: Called with each progress line.
        replan_hz: Also simulate every sweep run replanning at this rate [1/s] (the planner's
            replanner; the same friction draw, seed and mass), for the report's side-by-side
            comparison (None: no replanning).
        retime_hz: Also simulate every sweep run with path-velocity retiming at this rate
            [1/s] (the planner's retimer, as ``simulate --retime``; the same friction draw,
            seed and mass), side by side the same way (None: no retiming; not with
            ``replan_hz``).

    Returns:
        The plans, tuning, nominal simulations, sweep records (``replan_records``: the same
        runs replanning or retimed, the retimed rows with ``loop: "retime"``, docs/FORMAT.md)
        and figures.

    Raises:
        PlanningFailed: ``plans`` is not a set of successful CM, SM and NFM plans, or a plan
            failed (before any sweep when the pre-check finds it).
        OptionError: ``replan_hz`` or ``retime_hz`` is not a positive rate, or both are given.
    """
    if plans is not None and (set(plans) != set(MODELS) or not all(p.success for p in plans.values())):
        raise PlanningFailed("the study needs successful CM, SM and NFM plans")
    options = options or PlannerOptions()
    hz, loop = sweep_loop(replan_hz, retime_hz)
    variant = Variant(scenario.name, BASE_VARIANT, {}, scenario, options.friction_uncertainty, ".")
    if plans is None:
        for model in MODELS:
            tasks.precheck(scenario, model, options)
    settings = Settings(runs=runs, seed=seed, planner=options, tuning_evaluations=tuning_evaluations, tune=tune,
                        replan_hz=hz, loop=loop)
    studies, failed = run_variants([variant], Path(out), settings, jobs=jobs, scheduler=scheduler, resume=False,
                                   plans=plans, message=progress, show_bar=progress is say)
    if failed:
        raise PlanningFailed("; ".join(failed.values()))
    (study,) = studies
    study.folder = ""
    return study


def run_sweep(scenario: Scenario, plan_paths: dict[str, Path], gains: PIGains, runs: int, *,
              seed: int = 0, jobs: int | None = None, log_path: Path | None = None,
              progress: bool = True, scheduler: str | None = None, replan_hz: float | None = None,
              retime_hz: float | None = None) -> list[dict]:
    """The robustness sweep alone: ``runs`` friction-perturbed simulations per plan, on Dask.

    Args:
        scenario: The scenario the plans were made for.
        plan_paths: Model name -> plan file.
        gains: The PI gains of every run.
        runs: Runs per plan; run i perturbs the dry friction by a level spread evenly over
            2 %..150 %, with seed ``seed + i``.
        seed: The first perturbation seed.
        jobs: Local Dask workers (default: all cores); ignored with ``scheduler``.
        log_path: A JSON-lines file each finished run is appended to at once.
        progress: Show a progress bar.
        scheduler: The address of an existing Dask scheduler.
        replan_hz: Replan at this rate [1/s] in every run (None: no replanning).
        retime_hz: Retime the plan at this rate [1/s] in every run (None: no retiming; not
            with ``replan_hz``).

    Returns:
        One record (metrics, variation, seed, ...) per run, sorted by model and run.
    """
    hz, loop = sweep_loop(replan_hz, retime_hz)
    rows: list[dict] = []
    summary = WarningSummary()
    text = scenario.source_text
    labels = {"scenario": scenario.name, "variant": BASE_VARIANT}
    with dask_client(jobs, scheduler) as client:
        plan_f = {m: client.scatter([{"model": m, "file": Path(p).read_bytes()}])[0] for m, p in plan_paths.items()}
        gains_f = client.scatter([gains.to_dict()])[0]

        def done(row: dict) -> None:
            summary.add(row.pop(tasks.WARNINGS_KEY, []))
            rows.append(row)
            if log_path:
                with open(log_path, "a") as f:
                    f.write(json.dumps(row) + "\n")

        handlers = {client.submit(tasks.sweep_task, text, plan_f[m], gains_f, labels, i, float(p), seed + i,
                                  None, None, hz, loop, pure=False): done
                    for i, p in enumerate(variation_levels(runs)) for m in plan_paths}
        drain(client, handlers, progress_bar(len(handlers), f"[{scenario.name}] sweep", enabled=progress))
    for line in summary.lines():  # once per sweep, not once per run
        warnings.warn(line, UserWarning, stacklevel=2)
    rows.sort(key=lambda r: (r["model"], r["run"]))
    return rows

