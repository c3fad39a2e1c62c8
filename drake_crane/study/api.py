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
from ..scenario import Scenario
from ..simulation.controller import PIGains
from .tuning import TUNING_EVALUATIONS
from . import tasks
from .axes import BASE_VARIANT, Variant
from .engine import dask_client, drain, progress_bar
from .runner import ScenarioStudy, Settings, run_variants, say, variation_levels


def study_scenario(scenario: Scenario, out: Path, *, runs: int, seed: int = 0, jobs: int | None = None,
                   tune: bool = True, tuning_evaluations: int = TUNING_EVALUATIONS,
                   plans: dict[str, Plan] | None = None, force_headroom: float = 0.0,
                   friction_uncertainty: float = 0.0, scheduler: str | None = None,
                   progress: Callable[[str], None] = say,
                   payload_mass: tuple[float, float] | None = None) -> ScenarioStudy:
    """Plans, tuning, nominal comparison, sweep and figures of one scenario into ``out``
    (computed afresh). ``plans`` (successful CM, SM and NFM plans) skips the planning.
    ``payload_mass`` (lo, hi) [kg]: plans for that range, and each sweep run carries a mass
    drawn uniformly in it (``runner.payload_draws``), simulated with both feedforward modes."""
    if plans is not None and (set(plans) != set(MODELS) or not all(p.success for p in plans.values())):
        raise PlanningFailed("the study needs successful CM, SM and NFM plans")
    variant = Variant(scenario.name, BASE_VARIANT, {}, scenario, float(friction_uncertainty), ".")
    if plans is None:
        for model in MODELS:
            tasks.precheck(scenario, model, float(force_headroom), float(friction_uncertainty), payload_mass)
    settings = Settings(runs=runs, seed=seed, force_headroom=float(force_headroom),
                        tuning_evaluations=tuning_evaluations, tune=tune, payload_mass=payload_mass)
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
                                  pure=False): done
                    for i, p in enumerate(variation_levels(runs)) for m in plan_paths}
        drain(client, handlers, progress_bar(len(handlers), f"[{scenario.name}] sweep", enabled=progress))
    for line in summary.lines():  # once per sweep, not once per run
        warnings.warn(line, UserWarning, stacklevel=2)
    rows.sort(key=lambda r: (r["model"], r["run"]))
    return rows
