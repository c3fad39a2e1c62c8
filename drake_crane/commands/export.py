"""``drake-crane export PLAN.npz -o OUT.{csv,json,mat} [--rate HZ] [--payload-mass M] [--hold S]``:
a plan as a reference table for a controller (docs/FORMAT.md "Reference")."""

from __future__ import annotations

import argparse
import sys

from ..files import load_plan
from ..simulation.export import check_export_path, check_hold, reference_table, write_reference
from ..simulation.feedforward import payload_mass_warning


def run_export(args: argparse.Namespace) -> int:
    """The ``export`` sub-command; returns the exit status."""
    output = check_export_path(args.output)  # before any work
    hold = check_hold(getattr(args, "hold", None))
    plan = load_plan(args.plan)
    if not plan.success:
        print(f"drake-crane export: warning: {args.plan}: the plan is marked failed (success = false)",
              file=sys.stderr)
    reference = reference_table(plan, args.rate, args.payload_mass, hold=hold)
    meta = reference.metadata
    if args.payload_mass is not None:
        outside = payload_mass_warning(plan, meta["payload_mass_plan"], meta["payload_mass"])
        if outside:
            print(f"drake-crane export: warning: {outside}", file=sys.stderr)
    for axis, excess in meta["force_limit_excess"].items():
        if excess > 1e-9:
            print(f"drake-crane export: warning: the {axis} feedforward exceeds its force limit by "
                  f"{excess:.3g} N for a {meta['payload_mass']:g} kg payload", file=sys.stderr)
    write_reference(output, reference)
    mass = (f"payload {meta['payload_mass']:g} kg (plan's {meta['payload_mass_plan']:g} kg)"
            if args.payload_mass is not None else f"payload {meta['payload_mass']:g} kg")
    held = f" (held at the goal through t = {meta['t_end']:g} s)" if hold is not None else ""
    print(f"exported {plan.model} plan '{args.plan}' (T = {meta['T']:.4f} s): {meta['samples']} samples at "
          f"{meta['rate']:g} Hz{held}, {len(reference.columns)} columns, {mass} -> {output}")
    return 0
