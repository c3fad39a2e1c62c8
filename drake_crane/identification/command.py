"""``drake-crane identify SCENARIO LOG.csv [LOG.csv ...] -o OUT.yaml`` and
``drake-crane excite SCENARIO -o EXCITATION.csv [--plan EXCITATION.npz]``.

``identify`` fits the complete friction model to the logs (docs/IDENTIFICATION.md), writes
OUT.yaml = SCENARIO with ``crane.friction`` replaced (validated by the scenario loader), a
figure of the identified curves against the binned data (``--figure``, default OUT.png)
and prints the fit report. Every check of the logs runs before anything is written.

``excite`` writes the excitation motion as a CSV table (reference positions, feedforward
forces, 100 Hz) and, with ``--plan``, as a plan file that ``drake-crane simulate`` runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from ..errors import ScenarioError, UserInputError
from ..io import check_output_path, save_plan, versions, write_text_atomic
from ..scenario import load_scenario, scenario_from_text, scenario_to_text
from .excitation import COLUMNS, ExcitationSettings, build_excitation, excitation_samples, obstacle_hits
from .fitting import MIN_COVERAGE, V_SLIP, identify
from .log import read_log
from .motion import DEFAULT_WINDOW, friction_samples
from .report import figure_png, report_text, write_png


def _positive(args, name: str, flag: str, upper: float = math.inf) -> float:
    value = float(getattr(args, name))
    if not (math.isfinite(value) and 0.0 < value <= upper):
        bound = f" and at most {upper:g}" if math.isfinite(upper) else ""
        raise UserInputError(f"must be a positive number{bound}, got {value:g}", field=flag)
    return value


def identified_scenario_text(scenario, identification, logs: list[str]) -> str:
    """YAML of ``scenario`` with the identified friction, headed by its provenance."""
    crane = dataclasses.replace(scenario.crane, friction=identification.friction())
    text = scenario_to_text(dataclasses.replace(scenario, crane=crane))
    header = [f"# crane.friction identified by 'drake-crane identify' (docs/IDENTIFICATION.md) from "
              f"{', '.join(logs)}", f"# on the scenario {scenario.name or '(unnamed)'}; versions: "
              f"{json.dumps(versions(), sort_keys=True)}"]
    return "\n".join(header) + "\n" + text


def run_identify(args: argparse.Namespace) -> int:
    """The ``identify`` sub-command; returns the exit status."""
    scenario = load_scenario(args.scenario)
    output = check_output_path(args.output)
    figure_path = Path(args.figure) if args.figure else output.with_suffix(".png")
    check_output_path(figure_path)
    window = _positive(args, "window", "--window")
    v_slip = _positive(args, "v_slip", "--v-slip")
    coverage = _positive(args, "min_coverage", "--min-coverage", 1.0)
    logs = [read_log(path) for path in args.logs]
    samples = [friction_samples(scenario.crane, log, window, bool(args.exact_rope_reaction)) for log in logs]
    identification = identify(scenario, samples, v_slip=v_slip, min_coverage=coverage)
    text = identified_scenario_text(scenario, identification, [str(p) for p in args.logs])
    try:
        scenario_from_text(text, source=str(output))
    except ScenarioError as e:  # e.g. a dry polynomial negative where the fit extrapolates
        raise UserInputError(f"the identified model is not a valid scenario: {e.problem}",
                             field=e.field, source=str(output)) from None
    png = figure_png(identification, scenario)  # everything that can fail before any file is written
    print(report_text(identification, samples))
    write_text_atomic(output, text)
    write_png(figure_path, png)
    print(f"identified friction -> {output}; figure -> {figure_path}")
    return 0


def run_excite(args: argparse.Namespace) -> int:
    """The ``excite`` sub-command; returns the exit status."""
    scenario = load_scenario(args.scenario)
    output = check_output_path(args.output)
    if args.plan:
        check_output_path(args.plan)
    if args.speeds < 1:
        raise UserInputError(f"must be at least 1, got {args.speeds}", field="--speeds")
    headroom = float(args.force_headroom)
    if not (math.isfinite(headroom) and headroom >= 0.0):
        raise UserInputError(f"must be a number >= 0 N, got {headroom:g}", field="--force-headroom")
    settings = ExcitationSettings(speeds=int(args.speeds), force_headroom=headroom,
                                  max_acceleration=_positive(args, "max_acceleration", "--max-acceleration"),
                                  margin=_positive(args, "margin", "--margin"))
    plan = build_excitation(scenario, settings)
    table = excitation_samples(plan, scenario)
    header = ",".join(COLUMNS) + "\n"
    body = "\n".join(",".join(f"{v:.9g}" for v in row) for row in table)
    write_text_atomic(output, header + body + "\n")
    if args.plan:
        save_plan(args.plan, plan)
    top = plan.extras["excitation_top_speeds"]
    lower, upper = scenario.limits.force_bounds()
    forces = table[:, 4:]
    print(f"excitation for {scenario.name or args.scenario}: {plan.duration:.1f} s, {settings.speeds} speeds "
          f"per direction, top speeds x {top[0]:.3f}, y {top[1]:.3f}, hoist {top[2]:.3f} m/s -> {output}"
          + (f" (plan: {args.plan})" if args.plan else ""))
    for i, name in enumerate(("F_x", "F_y", "F_l")):
        print(f"  feedforward {name} {forces[:, i].min():.2f}..{forces[:, i].max():.2f} N within the limits "
              f"{lower[i]:g}..{upper[i]:g} N ({headroom:g} N headroom)")
    hits = obstacle_hits(plan, scenario)
    if hits:
        print(f"drake-crane excite: warning: the excitation ignores obstacles and passes through "
              f"{', '.join(hits)}: run it with a clear workspace", file=sys.stderr)
    return 0


__all__ = ["identified_scenario_text", "run_excite", "run_identify"]
