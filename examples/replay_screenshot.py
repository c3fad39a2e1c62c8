"""Render a plan (and simulations) to a PNG with headless Chromium, e.g. for the README.

    python examples/replay_screenshot.py PLAN.npz [SIM.npz ...] -o replay.png --time 1.5
    python examples/replay_screenshot.py --pairs cm.npz:cm_sim.npz sm.npz:sm_sim.npz \
        nfm.npz:nfm_sim.npz -o docs/images/replay.png --time 2.5

``--pairs`` shows each plan (named by its model) with its own simulation. ``--study DIR
--worst N`` shows what ``drake-crane view DIR --worst N`` shows (the N worst sweep runs,
re-simulated, below the nominal runs). Needs the Debian
package ``chromium`` (``apt-get install -y chromium``). ``--demo`` uses the test
trajectory of ``tests/crane_test_data.py`` on ``hoist_over`` instead of files.

``docs/images/replay.png``: ``drake-crane plan three_obstacles --model M -o m.npz`` and
``drake-crane simulate three_obstacles m.npz -o m_sim.npz`` for M in CM, SM, NFM, then the
``--pairs`` line above (t = 2.5 s: the NFM plan's run is inside wall_b, which is red).

``docs/images/worst_runs.png``: ``drake-crane study hoist_over --runs 4 -o study``, then
``--study study --worst 3 -o docs/images/worst_runs.png --time 1.6``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from drake_crane.files import load_plan, load_simulation
from drake_crane.scenario import load_scenario, scenario_from_text
from drake_crane.visualization import simulation_name, write_html_replay


def screenshot(html: Path, png: Path, size=(1280, 800), budget_ms: int = 4000) -> None:
    chromium = shutil.which("chromium")
    if chromium is None:
        sys.exit("chromium not found: apt-get install -y chromium")
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu",
                        "--enable-unsafe-swiftshader", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync", "--no-first-run",
                        "--hide-scrollbars", f"--user-data-dir={profile}",
                        f"--virtual-time-budget={budget_ms}", f"--window-size={size[0]},{size[1]}",
                        f"--screenshot={png.resolve()}", html.resolve().as_uri()],
                       check=True, capture_output=True, timeout=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan", nargs="?")
    parser.add_argument("simulations", nargs="*")
    parser.add_argument("-o", "--output", default="replay.png")
    parser.add_argument("--time", type=float, default=1.1, help="scene time shown [s]")
    parser.add_argument("--demo", action="store_true", help="use the test trajectory on hoist_over")
    parser.add_argument("--pairs", nargs="+", metavar="PLAN:SIM", help="plans with their simulations")
    parser.add_argument("--study", metavar="DIR", help="a study folder: its worst runs beside the nominal runs")
    parser.add_argument("--worst", type=int, default=3, metavar="N", help="with --study: how many (default 3)")
    args = parser.parse_args()
    if args.study:
        from drake_crane.visualization import replay_panels, write_html
        from drake_crane.study.files import read_study
        from drake_crane.study.worst_runs import resimulate_worst, study_panels

        study = read_study(args.study)
        panels = study_panels(study, resimulate_worst(study, args.worst))
        with tempfile.TemporaryDirectory() as folder:
            html = write_html(Path(folder) / "worst.html", lambda m: replay_panels(
                m, study.scenario, panels, columns=len(study.nominal), autoplay=False, show_time=args.time))
            Path(args.output).parent.mkdir(parents=True, exist_ok=True)
            screenshot(html, Path(args.output))
        print(f"wrote {args.output}")
        return
    if args.demo:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from crane_test_data import make_plan, make_simulation

        scenario = load_scenario("hoist_over")
        plan = make_plan(scenario, duration=3.0, lift=0.3)
        sims = {"CM": make_simulation(scenario, plan, 0.005, lift=0.3),
                "SM": make_simulation(scenario, plan, 0.02, model="SM", lift=0.3),
                "NFM": make_simulation(scenario, plan, 0.04, model="NFM", lift=0.3)}
    elif args.pairs:
        plan, sims = {}, {}
        for pair in args.pairs:
            plan_file, sim_file = pair.split(":")
            one = load_plan(plan_file)
            plan[one.model] = one
            sims[one.model] = load_simulation(sim_file)
        scenario = scenario_from_text(next(iter(plan.values())).scenario, source=args.pairs[0])
    else:
        if not args.plan:
            parser.error("give a plan file or --demo")
        plan = load_plan(args.plan)
        scenario = scenario_from_text(plan.scenario, source=args.plan)
        sims = {}
        for file in args.simulations:
            sim = load_simulation(file)
            sims[simulation_name(sim, Path(file).stem)] = sim
    with tempfile.TemporaryDirectory() as folder:
        html = write_html_replay(scenario, plan, sims, Path(folder) / "replay.html",
                                 autoplay=False, show_time=args.time)
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        screenshot(html, Path(args.output))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
