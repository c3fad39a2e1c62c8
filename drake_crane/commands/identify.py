"""``drake-crane identify SCENARIO LOG.csv [LOG.csv ...] -o OUT.yaml``.

``identify`` fits the complete friction model to the logs (docs/IDENTIFICATION.md), writes
OUT.yaml = SCENARIO with ``crane.friction`` replaced (validated by the scenario loader), a
figure of the identified curves against the binned data (``--figure``, default OUT.png)
and prints the fit report. Every check of the logs runs before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ScenarioError, UserInputError
from ..identification.fitting import PRIOR_ECHO, change_from, identify
from ..identification.log import read_log
from ..identification.motion import friction_samples
from ..identification.report import figure_png, identified_scenario_text, report_text, write_png
from ..files import check_output_path, write_text_atomic
from ..scenario import load_scenario, scenario_from_text
from .options import positive


def run_identify(args: argparse.Namespace) -> int:
    """The ``identify`` sub-command; returns the exit status."""
    scenario = load_scenario(args.scenario)
    output = check_output_path(args.output)
    figure_path = Path(args.figure) if args.figure else output.with_suffix(".png")
    check_output_path(figure_path)
    window = positive(args, "window", "--window")
    v_slip = positive(args, "v_slip", "--v-slip")
    coverage = positive(args, "min_coverage", "--min-coverage", 1.0)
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
    change = change_from(scenario.crane.friction, identification)
    if change < PRIOR_ECHO:
        print(f"drake-crane identify: warning: the fit restates {args.scenario}'s own friction (within "
              f"{change:.1%} on every coefficient and over the travel): is the log the 'excite' table (the "
              "commanded feedforward, computed from that friction) rather than a log of the crane running "
              "it? A fit to it proves nothing", file=sys.stderr)
    write_text_atomic(output, text)
    write_png(figure_path, png)
    print(f"identified friction -> {output}; figure -> {figure_path}")
    return 0
