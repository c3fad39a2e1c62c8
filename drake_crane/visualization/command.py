"""``drake-crane view``: replay plan and simulation files, offline (HTML) or served."""

from __future__ import annotations

import time
from pathlib import Path

from ..io import load_plan, load_simulation
from ..scenario import scenario_from_text
from .animation import _unique, replay, simulation_name
from .html_export import write_html_replay
from .serve import serve_until_interrupted, start_meshcat


def run_view(args) -> int:
    """``drake-crane view PLAN.npz [SIM.npz ...] [--html OUT.html] [--port N]``.

    Honours ``args.side_by_side`` if the parser declares it (``--side-by-side``).
    """
    plan = load_plan(args.plan)
    scenario = scenario_from_text(plan.scenario, source=f"{args.plan} (key 'scenario')")
    loaded = [(file, load_simulation(file)) for file in args.simulations]
    sims = _unique((simulation_name(sim, Path(file).stem), sim) for file, sim in loaded)
    side_by_side = bool(getattr(args, "side_by_side", False))
    if args.html:
        start = time.perf_counter()
        out = write_html_replay(scenario, plan, sims, args.html, side_by_side=side_by_side)
        size = out.stat().st_size / 1e6
        print(f"wrote {out} ({size:.1f} MB, {time.perf_counter() - start:.1f} s); open it in a browser")
        return 0
    meshcat = start_meshcat(args.port)
    info = replay(meshcat, scenario, plan, sims, side_by_side=side_by_side)
    print(f"Meshcat: {meshcat.web_url()}  (replay {info.duration:.2f} s"
          f"{', simulations: ' + ', '.join(info.simulations) if info.simulations else ''}; "
          f"Ctrl-C to quit)", flush=True)
    serve_until_interrupted()
    return 0
