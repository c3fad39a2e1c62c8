"""The ``drake-crane`` command line: argument parsing and the single error path.

Each sub-command is a module of :mod:`drake_crane.commands` (a ``run_*`` function taking the
parsed arguments and returning an exit status); this module only declares the arguments and
maps errors to exit codes: user mistakes -> 2, planning failures -> 1, Ctrl-C -> 130 (also when
a binding turned the KeyboardInterrupt into another error, see :func:`_sigint_watch`).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from importlib import import_module

from .errors import DrakeCraneError
from .models import MODELS


def _integer_at_least(minimum: int, kind: str):
    """An argparse type: an integer >= ``minimum``, else "must be a <kind> integer"."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {kind} integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a {kind} integer, got {value}")
        return value
    return parse


_seed = _integer_at_least(0, "non-negative")  # a random seed (numpy refuses negative seeds)
_positive_int = _integer_at_least(1, "positive")  # a count, e.g. of parallel workers


def _planning_options(parser: argparse.ArgumentParser) -> None:
    """Options of every command that plans (``plan``, ``run``, ``study``)."""
    parser.add_argument("--force-headroom", type=float, default=0.0, metavar="N",
                        help="tighten every actuator-force limit by N newtons when planning, leaving control "
                             "authority to the PI controllers (default 0: time-optimal at the limits)")
    parser.add_argument("--friction-uncertainty", type=float, default=0.0, metavar="P",
                        help="plan robustly for a real dry friction anywhere within +-P of the model's "
                             "(0 <= P < 1.5, e.g. 0.3; default 0: the nominal model)")
    parser.add_argument("--payload-mass", default=None, metavar="LO:HI",
                        help="plan for every payload mass in [LO, HI] kg (it must contain the scenario's "
                             "mass_payload, the mass of the stored feedforward; default: mass_payload only)")


def _study_options(parser: argparse.ArgumentParser) -> None:
    """Options ``run`` and ``study`` share (same planning and tuning procedure)."""
    _planning_options(parser)
    parser.add_argument("--tuning-evaluations", type=int, default=120, metavar="N",
                        help="closed-loop runs of the PI tuning after the start (default 120)")


def _version() -> str:
    from . import __version__
    return __version__


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-crane",
        description="Friction-aware, collision-free time-optimal trajectories for 3D overhead cranes.")
    parser.add_argument("--version", action="version", version=f"drake-crane {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_scenarios(sub)
    _add_run(sub)
    _add_plan(sub)
    _add_simulate(sub)
    _add_export(sub)
    _add_view(sub)
    _add_study(sub)
    _add_identify(sub)
    _add_excite(sub)
    return parser


def _add_scenarios(sub) -> None:
    """``scenarios``: list the built-in scenarios."""
    scenarios = sub.add_parser("scenarios", help="list the built-in scenarios, one line each")
    scenarios.set_defaults(handler="drake_crane.commands.scenarios:run_scenarios")


def _add_run(sub) -> None:
    """``run``: the main job."""
    run = sub.add_parser("run", help="plan CM/SM/NFM on a scenario, simulate, report (the main job)")
    run.add_argument("scenario", nargs="?", default="three_obstacles",
                     help="YAML path or built-in scenario name (default: three_obstacles)")
    run.add_argument("-o", "--output", default="results", help="results folder (default: results)")
    run.add_argument("--seed", type=_seed, default=0, help="seed of the RRT* initial guess")
    run.add_argument("--jobs", type=_positive_int, default=None, help="local Dask workers (default: all cores)")
    _study_options(run)
    run.set_defaults(handler="drake_crane.commands.run:run_main")


def _add_plan(sub) -> None:
    """``plan``: a plan file."""
    plan = sub.add_parser("plan", help="optimize a trajectory and write a plan file")
    plan.add_argument("scenario", help="YAML path or built-in scenario name")
    plan.add_argument("--model", default="CM", type=str.upper, choices=MODELS,
                      help="friction model the planner uses (default: CM)")
    plan.add_argument("-o", "--output", required=True, help="plan file to write (.npz)")
    plan.add_argument("--seed", type=_seed, default=0, help="seed of the RRT* initial guess")
    plan.add_argument("--solver", default="ipopt-mumps", choices=("ipopt-mumps", "ipopt", "snopt"),
                      help="NLP solver: ipopt-mumps (the default: IPOPT's C interface with MUMPS, dual "
                           "warm starts and exact or convexified Hessians in the fine stages; about 3-5x less "
                           "CPU than ipopt on the built-in scenarios, docs/BENCHMARKS.md), ipopt (Drake's "
                           "IpoptSolver with SPRAL and L-BFGS) or snopt")
    plan.add_argument("--quiet", action="store_true", help="print only the summary")
    plan.add_argument("--max-iterations", type=int, default=None, metavar="N",
                      help="give up after N IPOPT iterations per solve (default: the planner's 3000)")
    plan.add_argument("--from-state", default=None, metavar="STATE.json",
                      help="plan from this crane state instead of rest at the scenario's start: a JSON object "
                           "with the 10 state values under the reference table's names (x_t, x_t_dot, y_t, "
                           "y_t_dot, L, L_dot, alpha, alpha_dot, beta, beta_dot; m, m/s, rad, rad/s), e.g. a "
                           "row of a simulation; the goal stays at rest (docs/FORMAT.md)")
    _planning_options(plan)
    plan.set_defaults(handler="drake_crane.commands.plan:run_plan")


def _add_simulate(sub) -> None:
    """``simulate``: a plan in the closed loop."""
    sim = sub.add_parser("simulate", help="simulate a plan in the closed loop with stick-slip friction")
    sim.add_argument("scenario", help="YAML path or built-in scenario name (the simulated crane)")
    sim.add_argument("plan", help="plan file (.npz) from 'drake-crane plan'")
    sim.add_argument("-o", "--output", required=True, help="simulation file to write (.npz)")
    sim.add_argument("--friction-variation", type=float, default=0.0,
                     help="run on a crane whose dry friction differs from the scenario's by up to this "
                          "fraction at every position (seeded smooth random profiles, 0..1.5; default 0; "
                          "docs/SIMULATION.md, 'Friction uncertainty')")
    sim.add_argument("--seed", type=_seed, default=0, help="seed of the friction perturbation")
    sim.add_argument("--gains", help="PI gains file (JSON) from 'drake-crane study' tuning; default: gains "
                                     "derived from the scenario's crane (pole placement, printed) for the "
                                     "payload mass the controller knows (see --feedforward)")
    sim.add_argument("--rest-hold", type=float, default=None, metavar="TOL",
                     help="option (not the paper's PI): after the plan's end, hold each axis's integrator "
                          "while its error is within TOL metres, so that the crane stays at rest instead of "
                          "creeping its last millimetre against stiction (default: off)")
    sim.add_argument("--settle-tol", type=float, default=0.002, metavar="TOL",
                     help="settling in crane terms: the run settles once the payload stays within TOL metres "
                          "of the goal, and its swing within TOL, to the end of the run; --check passes a "
                          "collision-free run that settles (default 0.002: 2 mm, a fifth of the shared "
                          "scenarios' safety margin; docs/SIMULATION.md, 'Settling')")
    sim.add_argument("--payload-mass", type=float, default=None, metavar="M",
                     help="simulate the crane carrying a payload of M kg (default: the scenario's mass_payload); "
                          "a mass outside the plan's payload-mass range is simulated with a warning")
    sim.add_argument("--feedforward", choices=("lift", "plan"), default=None,
                     help="with --payload-mass: 'lift' recomputes the feedforward for M from the plan's flat "
                          "trajectory (the default), 'plan' feeds the plan's stored feedforward (the operator "
                          "does not know the load); the default gains follow: the rule for M with 'lift', for "
                          "the plan's nominal mass with 'plan'")
    sim.add_argument("--push", action="append", default=None, metavar="T:VX:VY[:VZ]",
                     help="push the payload: change its velocity by (VX, VY, VZ) m/s (VZ default 0) at T s; "
                          "repeatable. The swing rates take the change, and the rope speed its part along "
                          "the rope (the trolley does not jump); docs/SIMULATION.md, 'Disturbances'")
    sim.add_argument("--replan", type=float, default=None, metavar="HZ",
                     help="replan the rest of the move HZ times a second from the crane's state (the planner's "
                          "replanner, warm-started from the plan in effect); each new plan takes effect one "
                          "period after the state it starts from was measured, in simulated time, so the run "
                          "is the same on any machine; docs/SIMULATION.md, 'Replanning in the loop'")
    sim.add_argument("--replan-budget", type=float, default=None, metavar="S",
                     help="with --replan: CPU seconds per replan beyond which it counts as a miss (default: one "
                          "period); counted and reported, not enforced")
    sim.add_argument("--replan-enforce-budget", action="store_true",
                     help="with --replan: a replan over its budget keeps the plan in effect (the run then "
                          "depends on this machine's speed)")
    sim.add_argument("--replan-learn-friction", action="store_true",
                     help="with --replan: estimate each axis's dry friction from the run (a scale of the "
                          "model's, least squares over the measured slip phases) and plan, re-check and "
                          "compute the feedforward of each replan with it; docs/SIMULATION.md, 'Replanning in "
                          "the loop'")
    sim.add_argument("--replan-force-bias", action="store_true",
                     help="with --replan: hand each replan the PI's integrator force and plan with each axis's "
                          "force limits shifted by it, so that the planned force plus the PI's stays within the "
                          "limits; docs/SIMULATION.md, 'Replanning in the loop'")
    sim.add_argument("--retime", type=float, default=None, metavar="HZ",
                     help="path-velocity control: HZ times a second, run the plan's own path slower (down to "
                          "0.1 times its speed) just as much as its rest plus the PI's integrator force needs to "
                          "fit the force limits, and as much as the crane is behind: the payload trailing the "
                          "path clock by over 0.05 s, or an axis over 10 mm from its reference; an axis over "
                          "30 mm off stops the clock until it catches up, and one stuck for 10 s in all stops "
                          "the move on its path. Changes of speed are ramped in smoothly where that fits the "
                          "limits, and every retimed plan is dense re-checked. For a crane whose friction is "
                          "off the model's; costs the time spent below full speed (the run lasts until the "
                          "settling time after the slowest retimed move would end). The payload's sway is "
                          "damped (--sway-damping, 0.1 s unless given). Not with --replan; "
                          "docs/SIMULATION.md, 'Path-velocity retiming in the loop'")
    sim.add_argument("--sway-damping", type=float, default=None, metavar="C",
                     help="damp the payload's sway: shift each trolley's reference by -C s times the payload's "
                          "horizontal velocity error against the plan (damping ratio C sqrt(g/L)/2), with only "
                          "the force the feedforward and the PI's integrator leave within 80 %% of the axis's "
                          "limits. Default 0.1 with --retime (the slowed crane has that force), else off; 0: "
                          "off; docs/SIMULATION.md, 'Sway damping'")
    sim.add_argument("--new-goal", default=None, metavar="T:X:Y:Z",
                     help="with --replan: the operator moves the goal to (X, Y, Z) m at T s; the replans from "
                          "the next period on plan to rest there, and the run's goal metrics use it (checked as "
                          "the scenario's goal: inside the limits, clear of every obstacle by the safety margin; "
                          "docs/SIMULATION.md, 'Disturbances')")
    sim.add_argument("--force", action="store_true",
                     help="simulate a plan even if it is marked failed or was made for another task")
    sim.add_argument("--check", action="store_true",
                     help="exit 3 when the run collides or does not settle within --settle-tol of the goal "
                          "(the verdict line says why)")
    sim.add_argument("--json", metavar="FILE", help="also write the run's full metrics to FILE (.json)")
    sim.add_argument("--meshcat", action="store_true",
                     help="watch the run live in Meshcat: waits for a browser, runs at --realtime-rate, "
                          "then keeps serving the recorded replay until Ctrl-C")
    sim.add_argument("--port", type=int, default=None, help="Meshcat port (default: first free from 7000)")
    sim.add_argument("--realtime-rate", type=float, default=1.0, metavar="R",
                     help="with --meshcat: simulated seconds per wall-clock second (default 1)")
    sim.set_defaults(handler="drake_crane.commands.simulate:run_simulate")


def _add_export(sub) -> None:
    """``export``: a plan as a reference table."""
    export = sub.add_parser("export", help="a plan as a reference table for a controller (.csv, .json, .mat)")
    export.add_argument("plan", help="plan file (.npz) from 'drake-crane plan'")
    export.add_argument("-o", "--output", required=True,
                        help="table to write; the suffix picks the format: .csv (one header line), .json, "
                             ".mat (MATLAB)")
    export.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                        help="samples per second, from t = 0 through the plan's end T (default 1000)")
    export.add_argument("--payload-mass", type=float, default=None, metavar="M",
                        help="feedforward forces for a payload of M kg (default: the plan's)")
    export.add_argument("--hold", type=float, default=None, metavar="S",
                        help="continue the table on the same 1/HZ grid for S seconds after the plan's end T "
                             "at its final values (the goal at rest, the holding forces), so every row is on "
                             "the grid (default: no hold; the last row is at T, off the grid unless T is a "
                             "multiple of 1/HZ)")
    export.set_defaults(handler="drake_crane.commands.export:run_export")


def _add_view(sub) -> None:
    """``view``: the Meshcat viewer."""
    view = sub.add_parser("view", help="Meshcat view/replay of a plan and simulations, or of a study's "
                                       "worst runs")
    view.add_argument("plan", metavar="PLAN_OR_STUDY_DIR",
                      help="plan file (.npz), or a study folder: its worst sweep runs, re-simulated, beside "
                           "its nominal runs")
    view.add_argument("simulations", nargs="*", metavar="FILE",
                      help="more plan files (e.g. the CM, SM and NFM plans of 'run') and simulation files "
                           "(.npz) of the same scenario, to replay together")
    view.add_argument("--html", help="write a self-contained HTML replay here instead of serving")
    view.add_argument("--port", type=int, default=None, help="Meshcat port (default: first free from 7000)")
    view.add_argument("--side-by-side", action="store_true",
                      help="show the simulations next to each other instead of overlaid")
    view.add_argument("--worst", type=int, default=None, metavar="N",
                      help="with a study folder: how many of the worst sweep runs to show (collisions first, "
                           "then the largest tracking error; default 3)")
    view.set_defaults(handler="drake_crane.commands.view:run_view")


def _add_study(sub) -> None:
    """``study``: the comparative study."""
    study = sub.add_parser("study", help="the full comparative study: CM vs SM vs NFM, sweep, figures")
    study.add_argument("scenarios", nargs="*", default=["three_obstacles", "hoist_over"],
                       help="scenario paths or names (default: both built-ins)")
    study.add_argument("-o", "--output", default="study", help="output folder (default: study)")
    study.add_argument("--runs", type=int, default=75, help="sweep runs per model (default: 75)")
    study.add_argument("--jobs", type=_positive_int, default=None,
                       help="local Dask worker processes (default: all cores)")
    study.add_argument("--seed", type=_seed, default=0, help="base seed")
    _study_options(study)
    study.add_argument("--vary", action="append", metavar="AXIS=V1,V2,...",
                       help="study every value of AXIS (repeat for a cartesian product); axes: "
                            "force_scale, safety_margin, mass_payload, snap_weight, friction_uncertainty "
                            "(see docs/STUDY.md)")
    study.add_argument("--replan", type=float, default=None, metavar="HZ",
                       help="also simulate every sweep run replanning HZ times a second (as 'simulate --replan', "
                            "the same friction draw and seed); the report sets the runs with and without "
                            "replanning side by side (docs/STUDY.md)")
    study.add_argument("--retime", type=float, default=None, metavar="HZ",
                       help="also simulate every sweep run with path-velocity retiming HZ times a second (as "
                            "'simulate --retime': the plan's own path run slower where the PI needs the force or "
                            "the crane is behind; the same friction draw and seed, each run lasting until the "
                            "settling time after the slowest retimed move would end); the report sets the runs "
                            "with and without retiming side by side (docs/STUDY.md). Not with --replan")
    study.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the tasks on an existing Dask cluster (e.g. tcp://10.0.0.5:8786) "
                            "instead of a local cluster of --jobs workers")
    study.set_defaults(handler="drake_crane.commands.study:run_study")


def _add_identify(sub) -> None:
    """``identify``: friction from motion logs."""
    ident = sub.add_parser("identify", help="fit the crane's complete friction model to motion logs (CSV)")
    ident.add_argument("scenario", help="YAML path or built-in scenario name (masses, inertias, limits)")
    ident.add_argument("logs", nargs="+", metavar="LOG.csv",
                       help="motion logs: t,x_t,y_t,L,alpha,beta,F_x,F_y,F_l (alpha, beta optional)")
    ident.add_argument("-o", "--output", required=True, help="scenario YAML to write, with the identified friction")
    ident.add_argument("--figure", help="figure of the identified curves against the binned data "
                                        "(default: OUTPUT with .png)")
    ident.add_argument("--window", type=float, default=0.25, metavar="S",
                       help="Savitzky-Golay smoothing window for the derivatives [s] (default 0.25)")
    ident.add_argument("--v-slip", type=float, default=0.005, metavar="V",
                       help="an axis slips where its speed exceeds V [m/s] (default 0.005)")
    ident.add_argument("--min-coverage", type=float, default=0.8, metavar="F",
                       help="fraction of the x and y travel each direction must cover (default 0.8)")
    ident.add_argument("--exact-rope-reaction", action="store_true",
                       help="use the exact rope reaction P - J_l L'' in eqs. (1)-(2) (docs/PAPER_NOTES.md; default: the paper's form, "
                            "as the planner and the simulator)")
    ident.set_defaults(handler="drake_crane.commands.identify:run_identify")


def _add_excite(sub) -> None:
    """``excite``: an excitation motion."""
    excite = sub.add_parser("excite", help="an excitation motion to log for 'identify'")
    excite.add_argument("scenario", help="YAML path or built-in scenario name (prior friction, limits)")
    excite.add_argument("-o", "--output", required=True,
                        help="CSV to write: t,x_t,y_t,L (reference) and F_x,F_y,F_l (feedforward), 100 Hz")
    excite.add_argument("--plan", help="also write the motion as a plan file (.npz) for 'drake-crane simulate'")
    excite.add_argument("--speeds", type=int, default=3, metavar="N",
                        help="passes per axis and direction at N speeds, halving from the top speed (default 3)")
    excite.add_argument("--force-headroom", type=float, default=0.75, metavar="N",
                        help="keep the feedforward N newtons inside every force limit (default 0.75)")
    excite.add_argument("--max-acceleration", type=float, default=0.2, metavar="A",
                        help="peak payload acceleration [m/s^2] (default 0.2)")
    excite.add_argument("--margin", type=float, default=0.02, metavar="M",
                        help="distance kept from the ends of every travel [m] (default 0.02)")
    excite.set_defaults(handler="drake_crane.commands.excite:run_excite")


@contextlib.contextmanager
def _sigint_watch() -> Iterator[Callable[[], bool]]:
    """Yields ``seen()``: whether a SIGINT reached the process inside the block, whoever handled it.

    Needed because a Ctrl-C can be lost as a KeyboardInterrupt: raised while pybind11 converts
    the arguments of a Drake call (e.g. ``AddBoundingBoxConstraint`` as the planner builds the
    next stage's program), it is cleared and the call fails with a TypeError "incompatible
    function arguments" instead. Python's C-level handler also writes the signal's number to
    the wakeup fd (``signal.set_wakeup_fd``), which this reads; the handlers stay as they are
    (``planning.ipopt_c`` defers Ctrl-C inside IPOPT over Python's default handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    read_end, write_end = os.pipe()
    os.set_blocking(read_end, False)
    os.set_blocking(write_end, False)  # required by set_wakeup_fd
    previous = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    received: set[int] = set()

    def seen() -> bool:
        with contextlib.suppress(BlockingIOError):
            while chunk := os.read(read_end, 512):
                received.update(chunk)
        return signal.SIGINT in received

    try:
        yield seen
    finally:
        signal.set_wakeup_fd(previous)
        os.close(read_end)
        os.close(write_end)


def _interrupted(command: str) -> int:
    print(f"drake-crane {command}: interrupted; finished results are kept", file=sys.stderr)
    return 130


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    module_name, func_name = args.handler.split(":")
    with _sigint_watch() as interrupted:
        try:
            handler = getattr(import_module(module_name), func_name)
            return int(handler(args) or 0)
        except KeyboardInterrupt:
            return _interrupted(args.command)
        except Exception as e:
            if interrupted():  # Ctrl-C came first: whatever failed after it failed because of it
                return _interrupted(args.command)
            if isinstance(e, DrakeCraneError):
                print(f"drake-crane {args.command}: error: {e}", file=sys.stderr)
                return e.exit_code
            if isinstance(e, BrokenPipeError):  # stdout closed early (e.g. `| head`): stop quietly, like SIGPIPE
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 141
            if isinstance(e, OSError):  # a file or folder the user named cannot be read or written
                where = f"{e.filename}: " if e.filename else ""
                print(f"drake-crane {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
                return 2
            raise


if __name__ == "__main__":
    sys.exit(main())
