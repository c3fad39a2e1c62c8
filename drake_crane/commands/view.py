"""``drake-crane view``: replay plan and simulation files, or a study's worst runs beside
its nominal runs; offline (HTML) or served."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import PlanFileError, UserInputError
from ..files import Plan, Simulation, check_output_path, load_plan, load_simulation
from ..scenario import Scenario, scenario_from_text
from ..visualization.animation import _unique, replay, replay_panels, simulation_name
from ..visualization.html_export import write_html, write_html_replay
from ..visualization.serve import serve_until_interrupted, start_meshcat

DEFAULT_WORST = 3  # worst sweep runs shown when --worst is not given


def run_view(args) -> int:
    """``drake-crane view PLAN.npz [PLAN.npz ...] [SIM.npz ...] [--html OUT.html] [--port N]``, or
    ``drake-crane view STUDY_DIR [--worst N] [--html OUT.html] [--port N]``.
    """
    worst = args.worst
    if Path(args.plan).is_dir():
        return _view_study(args, DEFAULT_WORST if worst is None else worst)
    if worst is not None:
        raise UserInputError("--worst needs a study folder (made by 'drake-crane study'), not a file",
                             field="--worst", source=str(args.plan))
    if args.html:
        check_output_path(args.html, field="--html")
    plans, loaded = _load_files([args.plan, *args.simulations])
    first_file, first = plans[0]
    scenario = scenario_from_text(first.scenario, source=f"{first_file} (key 'scenario')")
    for file, item in plans[1:] + loaded:
        _check_same_task(scenario, first_file, item, file)
    named = _unique((p.model, p) for _, p in plans)
    plan = first if len(plans) == 1 else named
    sims = _unique((simulation_name(sim, Path(file).stem), sim) for file, sim in loaded)
    side_by_side = args.side_by_side
    if args.html:
        start = time.perf_counter()
        out = write_html_replay(scenario, plan, sims, args.html, side_by_side=side_by_side)
        _wrote(out, start)
        return 0
    meshcat = start_meshcat(args.port)
    info = replay(meshcat, scenario, plan, sims, side_by_side=side_by_side)
    _serve(meshcat, info)
    return 0


def _load_files(files: list[str]) -> tuple[list[tuple[str, Plan]], list[tuple[str, Simulation]]]:
    """The plan files and the simulation files among ``files`` (told apart by their keys);
    at least one plan, the first file."""
    plans, sims = [], []
    for file in files:
        try:
            plans.append((file, load_plan(file)))
        except PlanFileError as not_a_plan:
            if not plans:  # the first file must be a plan ("it is a simulation file; pass a plan ...")
                raise
            try:
                sims.append((file, load_simulation(file)))
            except PlanFileError:
                raise not_a_plan from None
    return plans, sims


def _check_same_task(scenario: Scenario, plan_file: str, item: Plan | Simulation, file: str) -> None:
    """A plan or simulation made for another task (start, goal, obstacles) than the first plan's
    cannot be drawn in its scene: exit 2 naming both."""
    text = item.scenario if isinstance(item, Plan) else str(item.extras.get("scenario", ""))
    if not text.strip():
        return
    other = scenario_from_text(text, source=f"{file} (scenario)")
    for name in ("start", "goal", "obstacles"):
        if getattr(other, name) != getattr(scenario, name):
            raise UserInputError(f"made for scenario '{other.name}', another task than the plan {plan_file} "
                                 f"('{scenario.name}': its {name} differs); replay files of one scenario "
                                 "together", source=file)


def _wrote(out: Path, start: float) -> None:
    size = out.stat().st_size / 1e6
    print(f"wrote {out} ({size:.1f} MB, {time.perf_counter() - start:.1f} s); open it in a browser")


def _serve(meshcat, info) -> None:
    print(f"Meshcat: {meshcat.web_url()}  (replay {info.duration:.2f} s"
          f"{', simulations: ' + ', '.join(info.simulations) if info.simulations else ''}; "
          f"Ctrl-C to quit)", flush=True)
    serve_until_interrupted()


def _view_study(args, n: int) -> int:
    """The ``n`` worst sweep runs of the study in ``args.plan``, re-simulated, beside its nominal runs."""
    from ..study.files import read_study
    from ..study.worst_runs import describe, resimulate_worst, run_title, study_panels

    if n < 1:
        raise UserInputError(f"must be at least 1, got {n}", field="--worst")
    if args.simulations:
        raise UserInputError("a study folder is viewed alone (its plans and runs are read from it); "
                             f"drop {' '.join(args.simulations)}", source=str(args.plan))
    if args.html:
        check_output_path(args.html, field="--html")
    start = time.perf_counter()
    study = read_study(args.plan)
    if not study.runs:
        raise UserInputError("runs.jsonl holds no sweep runs (a study with --runs 0?)",
                             source=str(study.folder / "runs.jsonl"))
    shown = min(n, len(study.runs))
    gains = study.gains_file or "the default gains (no gains.json)"
    print(f"{study.scenario.name or study.folder.name}: the {shown} worst of {len(study.runs)} sweep runs "
          f"(collisions first, then the largest tracking error), re-simulated with {gains}:", flush=True)
    worst = resimulate_worst(study, shown)
    for w in worst:
        check = "as in runs.jsonl" if not w.differences else "DIFFERS from runs.jsonl"
        print(f"  {run_title(w)} (run {w.row['run']}): {describe(w.row)}; re-simulated: {check}", flush=True)
        if w.differences:
            print(f"drake-crane view: warning: run {w.row['run']} of {w.row['model']} re-simulated with other "
                  f"metrics than {study.folder / 'runs.jsonl'} (made by other code or gains?): "
                  + "; ".join(w.differences), file=sys.stderr)
    panels = study_panels(study, worst)
    columns = len(study.nominal)
    if args.html:
        out = write_html(args.html, lambda meshcat: replay_panels(meshcat, study.scenario, panels,
                                                                  columns=columns))
        _wrote(out, start)
        return 0
    meshcat = start_meshcat(args.port)
    _serve(meshcat, replay_panels(meshcat, study.scenario, panels, columns=columns))
    return 0
