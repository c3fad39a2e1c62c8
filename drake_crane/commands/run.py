"""``drake-crane run``: plan CM/SM/NFM on one scenario, tune, simulate, report and an HTML
replay (the main job; a study without the sweep)."""

from __future__ import annotations

import time
from pathlib import Path

from ..files import versions
from ..study.report import write_study_report
from ..scenario import load_scenario
from ..study.api import study_scenario
from ..study.runner import say
from ..visualization import write_html_replay
from .options import planner_options
from .study import settings_from_args


def run_main(args) -> int:
    """``drake-crane run``: plan CM/SM/NFM, tune, simulate, report and HTML replay (the main job)."""
    scenario = load_scenario(args.scenario)
    options = planner_options(args, scenario)
    settings = settings_from_args(args, 0, options)
    out = Path(args.output)
    began = time.perf_counter()
    study = study_scenario(scenario, out, runs=0, seed=args.seed, tuning_evaluations=settings.tuning_evaluations,
                           options=options, jobs=args.jobs)
    html = write_html_replay(scenario, study.plans, study.nominal, out / "replay.html")
    total = time.perf_counter() - began
    report = write_study_report(out, [study], total_wall_time=total, versions=versions(),
                                html_replay=html, flat=True)
    say(f"done in {total:.0f} s")
    print(f"report: {report}\nreplay: {html}")
    return 0
