"""``drake-crane simulate SCENARIO PLAN.npz -o sim.npz [--friction-variation P --seed S]
[--gains FILE] [--rest-hold TOL] [--settle-tol TOL] [--push T:VX:VY[:VZ] ...] [--replan HZ [--replan-budget S]
[--replan-enforce-budget] [--replan-learn-friction] [--replan-force-bias] [--new-goal T:X:Y:Z]] [--retime HZ] [--sway-damping C] [--force] [--check] [--json FILE] [--meshcat [--port N] [--realtime-rate R]]``:
closed-loop simulation of a plan, written as a FORMAT.md file (the metrics inside it, and with
``--json`` in a JSON file), a summary and one verdict line
(``verdict.py``); ``--check`` exits 3 when the run collides or does not settle within
``--settle-tol`` of the goal by the end of the run.

Without ``--gains`` the default gains of the scenario's crane are used (pole placement per axis,
``simulation/default_gains.py``) for the payload mass the controller knows: the load's with
``--feedforward lift``, the plan's nominal mass with ``--feedforward plan``; a gains file may
give some axes or gains only, the rest keep those defaults. The command prints the gains it used and where they came from. With
``--meshcat`` the run is shown live: the command prints the Meshcat URL, waits for a
browser to open it, simulates at ``R`` x real time with the crane drawn from the plant's
state, writes the file, publishes the recording as a replay and serves it until Ctrl-C.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import warnings

from ..errors import PlanFileError, UserInputError
from ..files import check_output_path, load_plan, save_simulation, write_text_atomic
from ..scenario import load_scenario, scenario_from_text
from ..simulation.closed_loop import plan_scenario
from ..simulation.controller import PIGains
from ..simulation.default_gains import axis_models, closed_loop_poles, default_gains_for_run, describe
from ..simulation.disturbances import check_push_times
from ..simulation.feedforward import carry_payload
from ..simulation.results import simulate_plan
from ..simulation.verdict import CHECK_FAILED, passes, settling_text, verdict_line
from .options import simulation_options


def _summary(metrics: dict) -> str:
    c = metrics["collisions"]
    stop = metrics["stop_time"]

    def fmt(v, unit="", digits=4):
        return "never" if v is None else f"{v:.{digits}g}{unit}"

    lines = [
        f"collisions      payload {c['payload']['samples']} samples (max depth "
        f"{c['payload']['max_depth'] * 1000:.2f} mm, first {fmt(c['payload']['first_time'], ' s')}), "
        f"rope {c['rope']['samples']} samples (max depth {c['rope']['max_depth'] * 1000:.2f} mm, "
        f"first {fmt(c['rope']['first_time'], ' s')})",
        f"stop time       trolley {fmt(stop['trolley'], ' s')}, rope {fmt(stop['rope'], ' s')} "
        f"(plan ends at {metrics['plan_duration']:.3f} s)",
        _rest_line(metrics["rest"]),
        f"residual swing  {metrics['residual_oscillation'] * 1000:.3f} mm (since "
        f"{metrics['residual_oscillation_since']:.3f} s)",
        f"tracking error  max {metrics['tracking']['max'] * 1000:.3f} mm, rms "
        f"{metrics['tracking']['rms'] * 1000:.3f} mm",
        "saturation      " + ", ".join(f"{k} {v:.2f} s" for k, v in metrics["saturation_time"].items()),
        "IAE             " + ", ".join(f"{k} {v:.4g} m s" for k, v in metrics["iae"].items()),
        f"final rest      {metrics['final']['goal_error'] * 1000:.3f} mm from the goal",
        f"settling        {settling_text(metrics) or 'not computed'}",
        f"solver          {metrics['solver']['integrator']}, accuracy {metrics['solver']['accuracy']:g}, "
        f"{metrics['solver']['steps']} steps, {metrics['solver']['mode_switches']} mode switches, "
        f"{metrics['solver']['real_time_factor']:.0f}x real time",
    ]
    return "\n".join(lines)


def _rest_line(rest: dict) -> str:
    """``at rest`` / ``creeping`` / ``hunting`` / ``moving`` with the axes still moving."""
    moving = [f"{name} {a['final_speed'] * 1000:.3g} mm/s, {abs(a['final_error']) * 1000:.3g} mm off, "
              f"{a['error_sign_changes']} error sign changes"
              for name, a in rest["axes"].items() if a["final_speed"] > 0.0]
    first = "never" if rest["first_stop"] is None else f"{rest['first_stop']:.3f} s"
    moved = max((a["moved_after_first_stop"] or 0.0) for a in rest["axes"].values())
    return (f"at the end      {rest['state']}" + (f" ({'; '.join(moving)})" if moving else "")
            + f"; all axes first stuck {first}" + (f", moved {moved * 1000:.3g} mm since" if moved else ""))


def _differences(a, b, prefix: str = "") -> list[str]:
    """Dotted paths of the leaves where two scenario dicts differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in a.keys() | b.keys():
            out += _differences(a.get(key), b.get(key), f"{prefix}{key}.")
        return sorted(out)
    return [] if a == b else [prefix.rstrip(".")]


def _check_plan_scenario(scenario, plan, args) -> None:
    """A plan made for another task (start, goal, obstacles) is an error unless ``--force``;
    one made for the same task on another crane (or other limits) is simulated with a warning
    (the feedforward uses the plan's crane, the simulated crane is SCENARIO's)."""
    force = args.force
    if not plan.scenario.strip() or plan.scenario == scenario.source_text:
        return
    try:
        made_for = scenario_from_text(plan.scenario, source=f"{args.plan} (key 'scenario')")
    except UserInputError as e:
        if not force:
            raise PlanFileError(f"its embedded scenario is not valid ({e.problem}); use --force to "
                                "simulate it anyway", source=str(args.plan)) from None
        print(f"drake-crane simulate: warning: {args.plan}: embedded scenario not valid: {e}", file=sys.stderr)
        return
    a, b = dataclasses.asdict(made_for), dataclasses.asdict(scenario)
    for d in (a, b):
        d.pop("source_text", None)
    task = [f for f in _differences(a, b) if f.split(".")[0] in ("start", "goal", "obstacles")]
    other = [f for f in _differences(a, b) if f not in task and f != "name"]
    if task:
        detail = "; ".join(f"{f}: plan {a[f]} vs scenario {b[f]}" if f in a else f for f in task[:4])
        message = (f"the plan was made for another task than {args.scenario} (differs in {detail}); "
                   "give the scenario it was planned for")
        if not force:
            raise PlanFileError(message + ", or use --force to simulate it anyway", source=str(args.plan))
        print(f"drake-crane simulate: warning: {args.plan}: {message}", file=sys.stderr)
    if other:
        shown = ", ".join(other[:8]) + (f" and {len(other) - 8} more" if len(other) > 8 else "")
        print(f"drake-crane simulate: warning: {args.plan}: the plan was made for a different crane or "
              f"limits ({shown}); its feedforward uses the plan's values, the simulated crane is "
              f"{args.scenario}'s", file=sys.stderr)


def run_simulate(args: argparse.Namespace) -> int:
    """The ``simulate`` sub-command; returns the exit status."""
    scenario = load_scenario(args.scenario)
    plan = load_plan(args.plan)
    check_output_path(args.output, suffixes=(".npz",))
    json_path = args.json
    if json_path is not None:
        json_path = check_output_path(json_path, field="--json", suffixes=(".json",))
    if not plan.success and not args.force:
        raise PlanFileError("the plan is marked failed (success = false); use --force to simulate it "
                            "anyway", source=str(args.plan))
    _check_plan_scenario(scenario, plan, args)
    options = simulation_options(args)
    base, source = default_gains_for_run(scenario, plan_scenario(plan, scenario).crane.mass_payload,
                                         options.payload_mass, options.feedforward)
    if args.gains:
        gains = PIGains.load(args.gains, base=base)
        source = f"file {args.gains} (entries it lacks: {source})"
    else:
        gains = base
    for (name, model), axis in zip(axis_models(scenario).items(), gains.axes):
        if max(closed_loop_poles(model, axis).real) >= 0.0:
            print(f"drake-crane simulate: warning: {args.gains}: the {name} loop is unstable when linearized "
                  f"(M {model.mass:g} kg, D {model.damping:g} N s/m: needs ki < kp D / M = "
                  f"{axis.kp * model.damping / model.mass:.4g})", file=sys.stderr)
    p, hold, mass, mode = options.friction_variation, options.rest_hold, options.payload_mass, options.feedforward
    end = plan.duration + options.resolved().settle  # checked before the replanner is made: without its extension
    check_push_times(options.pushes, end)
    if options.new_goal is not None:
        _check_new_goal(plan_scenario(plan, scenario), options.new_goal, end)
    if mass is not None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            carry_payload(plan, scenario, plan_scenario(plan, scenario), mass, mode)
        for w in caught:  # a mass outside the plan's range
            print(f"drake-crane simulate: warning: {args.plan}: {w.message}", file=sys.stderr)
    meshcat = _start_live_view(args, plan, options.realtime_rate) if args.meshcat else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the mass warning: printed above
        replan = _replanner(args, scenario, plan, options)
        options = options.resolved(replan)  # the settling time and the sway damping it sets up
        sim = simulate_plan(scenario, plan, gains, options.replace(gains_source=source), meshcat=meshcat,
                            replan=replan)
    sim.extras["plan_file"] = str(args.plan)
    if args.retime is not None:
        sim.metrics["retime"] = replan.summary()
    save_simulation(args.output, sim)
    band = plan.friction_uncertainty
    robust = (f"; the plan is robust to dry friction within +-{band:.0%} of its model's" if band > 0
              else "; a nominal plan (no --friction-uncertainty)")
    print(f"simulated {plan.model} plan '{args.plan}' on '{scenario.name or args.scenario}' "
          f"(friction variation {p:g}, seed {args.seed}{robust}) -> {args.output}")
    if p > band > 0 and plan.model == "CM":  # the simulator perturbs the CM friction
        print(f"drake-crane simulate: note: the friction variation {p:g} exceeds the plan's band "
              f"{band:g}: its force limits are not guaranteed", file=sys.stderr)
    print(_payload_line(plan, scenario, mass, mode))
    if options.pushes:
        print("pushes          " + "; ".join(f"at {p.time:g} s by ({', '.join(f'{v:g}' for v in p.velocity)}) m/s"
                                             for p in options.pushes) + " (payload velocity)")
    if options.new_goal is not None:
        print(f"new goal        at {options.new_goal.time:g} s: {options.new_goal.goal} m (the replans from the "
              "first tick at or after it plan to rest there; the goal metrics use it)")
    if options.sway_damping:
        print(_sway_line(options.sway_damping, scenario))
    if "replan" in sim.metrics and args.retime is not None:
        print(_retime_line(sim.metrics["replan"], replan))
    elif "replan" in sim.metrics:
        print(_replan_line(sim.metrics["replan"], args.replan_enforce_budget))
    print(f"PI gains        {describe(gains)}\n                from: {source}")
    if hold is not None:
        print(f"rest hold       integrators held within {hold * 1000:g} mm of the reference after the plan's end "
              "(option, not the paper's PI)")
    print(_summary(sim.metrics))
    if json_path is not None:
        write_text_atomic(json_path, json.dumps(sim.metrics, indent=1, sort_keys=True) + "\n")
        print(f"metrics         -> {json_path}")
    print(verdict_line(sim.metrics), flush=True)
    if meshcat is not None:
        from .. import visualization as viz
        meshcat.PublishRecording()
        print(f"Meshcat: {meshcat.web_url()}  (the run is now a replay with the animation controls; "
              "Ctrl-C to quit)", flush=True)
        viz.serve_until_interrupted()
    return CHECK_FAILED if args.check and not passes(sim.metrics) else 0


def _replanner(args, scenario, plan, options):
    """``--replan HZ``: the planner's replanner of ``plan`` as the run's replan callable (None
    without it); its own CPU budget is enforced only with ``--replan-enforce-budget``; with
    ``--replan-learn-friction`` it plans with the dry friction estimated from the run; with
    ``--replan-force-bias`` it leaves the PI the force it adds. ``--retime HZ``: the planner's
    retimer of ``plan`` instead (the path slowed where the PI needs the force)."""
    if options.replan_hz is None:
        return None
    if args.retime is not None:
        from ..planning.retimer import Retimer

        return Retimer(plan_scenario(plan, scenario), plan)
    from ..planning.loop_replanner import loop_replanner  # the planner only when asked for

    return loop_replanner(plan_scenario(plan, scenario), plan, options.replan_hz, options.replan_budget,
                          enforce_budget=args.replan_enforce_budget, learn_friction=args.replan_learn_friction,
                          force_bias=args.replan_force_bias)


def _check_new_goal(scenario, move, end_time: float) -> None:
    """``--new-goal``: before the end of the run, and a goal as the scenario's must be."""
    from ..scenario_checks import check_rest_position

    if move.time > end_time:
        raise UserInputError(f"the goal moves at {move.time:g} s, after the end of the run ({end_time:g} s: the "
                             "plan's end plus the settling time)", field="--new-goal")
    try:
        check_rest_position(scenario, move.goal, "goal")
    except UserInputError as e:
        raise UserInputError(f"the new goal {move.goal}: {e.problem}", field="--new-goal") from None


def _sway_line(gain: float, scenario) -> str:
    """The sway damping of a run (``--sway-damping``, or ``--retime``'s default)."""
    from ..simulation.sway_damping import FORCE_SHARE

    lo, hi = scenario.limits.rope_length
    zeta = [gain * math.sqrt(scenario.crane.gravity / L) / 2 for L in (hi, lo)]
    return (f"sway damping    trolley references shifted by -{gain:g} s x the payload's velocity error (damping "
            f"ratio {zeta[0]:.2f}-{zeta[1]:.2f} over ropes of {hi:g}-{lo:g} m), with the force left within "
            f"{FORCE_SHARE:.0%} of the limits")


def _retime_line(block: dict, retimer) -> str:
    """The summary of a run's retiming (``--retime``)."""
    if not block["count"]:
        return f"retiming        {block['hz']:g} Hz: no call (the move ended within the first period)"
    done = retimer.summary()
    slowest = f", slowest rate {done['slowest_rate']:.2f}, last {retimer.rho:.2f}"
    held = f", {done['holds']} holds ({done['standstill']:.1f} s standing still)" if done["holds"] else ""
    stop = ("" if done["stopped_at"] is None
            else f"; the move was stopped on its path at {done['stopped_at']:.2f} s (an axis stuck)")
    return (f"retiming        {block['hz']:g} Hz: {block['count']} calls, {block['switches']} retimed plans took "
            f"effect{slowest}{held}, {done['failures']} failed the re-check; CPU per call median "
            f"{block['solve_time_median'] * 1000:.1f} ms, p99 {block['solve_time_p99'] * 1000:.1f} ms{stop}")


def _replan_line(block: dict, enforced: bool) -> str:
    """The summary of a run's replans (``metrics["replan"]``)."""
    if not block["count"]:
        return f"replanning      {block['hz']:g} Hz: no replan (the move ended within the first period)"
    return (f"replanning      {block['hz']:g} Hz: {block['count']} replans, {block['switches']} new plans took "
            f"effect, {block['failures']} kept the plan; CPU per replan median "
            f"{block['solve_time_median'] * 1000:.0f} ms, p99 {block['solve_time_p99'] * 1000:.0f} ms, "
            f"{block['misses']} over the {block['budget'] * 1000:.0f} ms budget ("
            + ("enforced: they kept the plan)" if enforced else "counted, not enforced)"))


def _payload_line(plan, scenario, mass: float | None, mode: str | None) -> str:
    """The payload simulated, the plan's payload-mass range and the feedforward used."""
    nominal = plan_scenario(plan, scenario).crane.mass_payload
    made_for = (f"plan's payload-mass range {plan.payload_mass[0]:g}-{plan.payload_mass[1]:g} kg"
                if plan.payload_mass else f"plan made for {nominal:g} kg only")
    if mass is None:
        return f"payload         {scenario.crane.mass_payload:g} kg ({made_for}); feedforward: the plan's"
    ff = (f"lift (recomputed for {mass:g} kg from the plan's flat trajectory)" if mode == "lift"
          else f"plan (the stored one, for {nominal:g} kg)")
    return f"payload         {mass:g} kg ({made_for}); feedforward: {ff}"


def _start_live_view(args, plan, rate: float):
    """Start Meshcat, wait for a browser and start recording (see the module docstring)."""
    from .. import visualization as viz  # Meshcat only when asked for
    meshcat = viz.start_meshcat(args.port)
    print(f"Meshcat: {meshcat.web_url()}  (open it in a browser: the {plan.duration:.2f} s plan and "
          f"the settling run at {rate:g}x real time once it connects; Ctrl-C to quit)", flush=True)
    viz.wait_for_browser(meshcat)
    meshcat.StartRecording(frames_per_second=viz.DEFAULT_FPS)
    return meshcat
