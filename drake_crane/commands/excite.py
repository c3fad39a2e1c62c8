"""``drake-crane excite SCENARIO -o EXCITATION.csv [--plan EXCITATION.npz]``: writes the
excitation motion (docs/IDENTIFICATION.md) as a CSV table (reference positions, feedforward
forces, 100 Hz) and, with ``--plan``, as a plan file that ``drake-crane simulate`` runs.
"""

from __future__ import annotations

import argparse
import math
import sys

from ..errors import UserInputError
from ..identification.excitation import COLUMNS, ExcitationSettings, build_excitation, excitation_samples, obstacle_hits
from ..files import check_output_path, save_plan, write_text_atomic
from ..scenario import load_scenario
from .options import positive


def run_excite(args: argparse.Namespace) -> int:
    """The ``excite`` sub-command; returns the exit status."""
    scenario = load_scenario(args.scenario)
    output = check_output_path(args.output)
    if args.plan:
        check_output_path(args.plan, field="--plan", suffixes=(".npz",))
    if args.speeds < 1:
        raise UserInputError(f"must be at least 1, got {args.speeds}", field="--speeds")
    headroom = float(args.force_headroom)
    if not (math.isfinite(headroom) and headroom >= 0.0):
        raise UserInputError(f"must be a number >= 0 N, got {headroom:g}", field="--force-headroom")
    settings = ExcitationSettings(speeds=int(args.speeds), force_headroom=headroom,
                                  max_acceleration=positive(args, "max_acceleration", "--max-acceleration"),
                                  margin=positive(args, "margin", "--margin"))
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
