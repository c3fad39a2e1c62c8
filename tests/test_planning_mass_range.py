"""Plans for a payload-mass range (``--payload-mass LO:HI``): one plan for every load in it.

Independent evidence: along a fixed flat path the trolley and rope motion do not depend on
the payload mass and every force is affine in it (checked here on the flat map itself at
several masses), so a range plan's forces recomputed through the flat map at both ends, and
at masses inside, on a dense grid with the exact friction sign, stay within the limits; the
nominal plan fails that check. The pre-check's hoist certificate is the analytic
m g -+ C_l inside the hoist limits. Fast real solves on a small open floor (dt 20 ms); the
shared scenarios' range plans and their closed-loop runs are in ``-m slow``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.flatness import crane_with_payload, flat_map
from drake_crane.friction import friction_laws
from drake_crane.files import load_plan
from drake_crane.planning import PlannerOptions, StageTuning, plan_trajectory
from drake_crane.planning import planner
from drake_crane.planning.planner import DEFAULT_SCALES
from drake_crane.planning.evaluator import PathEvaluator, PathSpec
from drake_crane.planning.precheck import boundary_violations
from drake_crane.planning.recheck import dense_samples
from drake_crane.scenario import load_scenario, scenario_from_text
from test_reliability_cli import OPEN_FLOOR

SCENARIO = scenario_from_text(OPEN_FLOOR)
RANGE = (0.35, 0.65)
LIMITS = ("force_x", "force_y", "force_hoist")


def force_excess(scenario, plan, mass: float, sub: int = 20) -> float:
    """Largest force-limit excess [N] of ``plan`` recomputed through the flat map for a payload
    of ``mass`` (dense grid, exact friction sign) and at rest at start and goal (break-away
    both ways against the dry friction)."""
    laws = friction_laws(scenario, plan.model)
    crane = crane_with_payload(scenario.crane, mass)
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap, sub)
    forces = flat_map(crane, laws, d, smooth=False).forces
    lim = scenario.limits
    worst = -np.inf
    for a, name in enumerate(LIMITS):
        lo, hi = getattr(lim, name)
        worst = max(worst, float(np.max(forces[..., a] - hi)), float(np.max(lo - forces[..., a])))
    for point in (scenario.start, scenario.goal):
        L = -point[2]
        c_pos, c_neg = laws.axes[2].dry_bounds(np.array(L))
        hold = -mass * scenario.crane.gravity
        lo, hi = lim.force_hoist
        worst = max(worst, hold + float(c_pos) - hi, lo - (hold - float(c_neg)))
    return worst


def test_forces_are_affine_in_the_payload_mass_along_a_fixed_flat_path():
    """The physics the range plans rest on, on the flat map itself: at 5 masses the state is
    identical, each force is affine in m_p (zero second differences, and the values at 0.4 and
    0.6 are the interpolation of 0.3 and 0.7), and the rope tension is m_p times a factor."""
    rng = np.random.default_rng(5)
    s = load_scenario("hoist_over")
    laws = friction_laws(s, "CM")
    d = np.zeros((200, 3, 5))
    d[:, :, 0] = np.asarray(s.start) + 0.05 * rng.standard_normal((200, 3))
    d[:, :, 1:] = rng.standard_normal((200, 3, 4)) * np.array([0.3, 1.0, 5.0, 30.0])
    masses = [0.3, 0.4, 0.5, 0.6, 0.7]
    maps = [flat_map(crane_with_payload(s.crane, m), laws, d, smooth=False) for m in masses]
    for fm in maps[1:]:
        assert np.array_equal(fm.state, maps[0].state)
    F = np.stack([fm.forces for fm in maps])
    assert np.max(np.abs(F[2:] - 2 * F[1:-1] + F[:-2])) < 1e-9 * np.max(np.abs(F))
    for i in (1, 3):
        lam = (masses[i] - 0.3) / 0.4
        assert np.allclose(F[i], (1 - lam) * F[0] + lam * F[-1], rtol=0, atol=1e-10)
    tension = np.stack([np.asarray(fm.tension) / m for fm, m in zip(maps, masses)])
    assert np.allclose(tension, tension[0], rtol=1e-12, atol=1e-12)
    assert not np.allclose(F[0], F[-1])  # the mass does matter


def test_hoist_bounds_the_range_as_m_g_plus_minus_its_dry_friction():
    """At rest the hoist holds -m g and breaks away against +-C_l = 1 N inside [-7.5, -2] N
    (less the 2 mN back-off): 0.3060 <= m <= 0.6624 kg on the shared crane, exactly."""
    s = load_scenario("hoist_over")
    laws = friction_laws(s, "CM")
    g = s.crane.gravity
    lo_m, hi_m = (2.0 + 1.0 + 0.002) / g, (7.5 - 1.0 - 0.002) / g
    assert abs(lo_m - 0.30602) < 1e-4 and abs(hi_m - 0.66239) < 1e-4

    def violations(lo, hi):
        return boundary_violations(PathEvaluator(s, laws, 2e-3, PathSpec(payload_mass=(lo, hi))))

    assert violations(lo_m + 1e-4, hi_m - 1e-4) == []
    assert any("force_hoist (upper limit) at the lower end" in v for v in violations(lo_m - 1e-3, 0.6))
    assert any("force_hoist (lower limit) at the upper end" in v for v in violations(0.4, hi_m + 1e-3))


@pytest.mark.parametrize("name", ["three_obstacles", "hoist_over"])
@pytest.mark.parametrize("value, words", [
    ("0.3:0.8", ["lower end of the payload-mass range, 0.3 kg", "needs -1.943 N", "upper end of the payload-mass "
                 "range, 0.8 kg", "needs -8.848 N", "-7.498 N"]),
    ("0.35:0.7", ["upper end of the payload-mass range, 0.7 kg", "needs -7.867 N", "-7.498 N"]),
])
def test_infeasible_range_exits_1_at_once_naming_hoist_end_and_forces(tmp_path, capsys, monkeypatch, name,
                                                                      value, words):
    import drake_crane.planning.planner as planner

    def never(*_, **__):
        raise AssertionError("the initial guess must not be computed for an infeasible range")

    monkeypatch.setattr(planner, "find_guess", never)  # the whole guess stage, its check included
    out = tmp_path / "p.npz"
    assert main(["plan", name, "-o", str(out), "--payload-mass", value]) == 1
    err = capsys.readouterr().err
    assert "force_hoist" in err and "limits.force_hoist = [-7.5, -2.0]" in err, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()
    lo, hi = (float(x) for x in value.split(":"))
    scenario = load_scenario(name)
    t0 = time.process_time()  # CPU time: the wall clock of a loaded machine says little (1.3 s at load 18)
    with pytest.raises(Exception, match="payload-mass range"):
        plan_trajectory(scenario, "CM", progress=None, payload_mass=(lo, hi))
    assert time.process_time() - t0 < 1.0


@pytest.mark.parametrize("value, problem", [
    ("0.7:0.3", "0 < LO <= HI"), ("abc", "LO:HI"), ("-0.1:0.5", "0 < LO <= HI"), ("0.4", "LO:HI"),
    ("nan:0.6", "0 < LO <= HI"), ("0.55:0.65", "does not contain the scenario's nominal crane.mass_payload = 0.5"),
])
def test_bad_payload_mass_exits_2_naming_the_option_and_writes_nothing(tmp_path, capsys, value, problem):
    out = tmp_path / "p.npz"
    assert main(["plan", "hoist_over", "-o", str(out), f"--payload-mass={value}"]) == 2
    err = capsys.readouterr().err
    assert "'--payload-mass'" in err and problem in err, err
    assert not out.exists()


@pytest.fixture(scope="module")
def open_floor_plans():
    out = {}
    for rng in (None, RANGE):
        result = plan_trajectory(SCENARIO, "CM", seed=0, progress=None, payload_mass=rng)
        assert result.success, result.summary()
        out[rng] = result
    return out


def test_range_plan_holds_at_both_ends_and_inside_and_costs_time(open_floor_plans):
    """Recomputed through the flat map at both ends and at masses inside (the ends suffice),
    the range plan's forces stay in the limits (to the re-check's 1e-3 relative tolerance);
    the nominal plan's do not at the ends; the range costs time."""
    nominal, ranged = open_floor_plans[None], open_floor_plans[RANGE]
    for m in (0.35, 0.4, 0.5, 0.58, 0.65):
        assert force_excess(SCENARIO, ranged.plan, m) <= 7.5e-3, m
    assert max(force_excess(SCENARIO, nominal.plan, m) for m in RANGE) > 0.02  # 0.037 N measured
    assert ranged.T > nominal.T
    rows = {c.name: c for c in ranged.recheck.checks}
    assert all(rows[f"range_{n}"].ok for n in LIMITS)
    assert "worst force slack over the payload mass 0.35-0.65 kg" in ranged.recheck.summary()


def test_range_plan_scales_only_its_cold_stage_by_the_guess(open_floor_plans):
    """The range plan's cold stage is scaled by its start, the slow guess (velocity and up
    below the nominal DEFAULT_SCALES, position as they are); every later stage, and every stage
    of the nominal plan, uses DEFAULT_SCALES (the plan file's ``solves`` record them)."""
    nominal, ranged = open_floor_plans[None], open_floor_plans[RANGE]
    cold, *warm = ranged.solves
    assert cold["stage"].startswith("coarse solve 1")
    assert cold["scales"][0] == DEFAULT_SCALES[0]
    assert all(0 < s < d for s, d in zip(cold["scales"][1:], DEFAULT_SCALES[1:])), cold["scales"]
    assert warm and all(s["scales"] == list(DEFAULT_SCALES) for s in warm)
    assert all(s["scales"] == list(DEFAULT_SCALES) for s in nominal.solves)


def test_a_scaled_cold_stage_that_does_not_converge_gives_way_to_the_default_one():
    """With 3 iterations for the scaled attempt (tuning.range_cold_max_iter) it cannot converge:
    the planner says so, solves the cold stage again with the default scales and still delivers
    a verified range plan."""
    options = PlannerOptions(payload_mass=RANGE, tuning=StageTuning(range_cold_max_iter=3))
    lines: list[str] = []
    result = plan_trajectory(SCENARIO, "CM", options, seed=0, progress=lines.append)
    assert result.success, result.summary()
    first, second = result.solves[:2]
    assert first["stage"] == second["stage"] and first["stage"].startswith("coarse solve 1")
    assert first["iterations"] == 3 and not first["converged"] and first["scales"] != list(DEFAULT_SCALES)
    assert second["scales"] == list(DEFAULT_SCALES) and second["iterations"] > 3
    assert any("scaled by the guess; again with the default scales" in line for line in lines), lines


def test_payload_mass_round_trips_through_the_plan_file(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["plan", OPEN_FLOOR_PATH(tmp_path), "-o", str(out), "--payload-mass", "0.4:0.6", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "payload mass = 0.4-0.6 kg (nominal 0.5 kg" in printed and "range_force_hoist" in printed, printed
    plan = load_plan(out)
    assert plan.payload_mass == (0.4, 0.6) and plan.success
    assert np.allclose(np.asarray(plan.extras["payload_mass"]), [0.4, 0.6])


def OPEN_FLOOR_PATH(tmp_path) -> str:
    path = tmp_path / "open_floor.yaml"
    path.write_text(OPEN_FLOOR)
    return str(path)


def test_lift_feedforward_is_the_flat_map_at_the_simulated_mass(open_floor_plans):
    """What the simulator feeds (the tabulated ``FeedforwardSource``) in lift mode is the flat map
    of the plan's trajectory with the simulated payload M; in plan mode (and for the nominal
    mass at the knots) it is the plan's stored feedforward; the two differ."""
    from drake_crane.simulation.feedforward import FeedforwardSource, feedforward_for_mass, scenario_with_payload

    plan = open_floor_plans[RANGE].plan
    laws = friction_laws(SCENARIO, "CM")
    rng = np.random.default_rng(2)
    times = np.sort(rng.uniform(0.0, plan.duration, 60))
    for M in (0.37, 0.62):
        lift = FeedforwardSource(plan, scenario_with_payload(SCENARIO, M))
        expected = flat_map(crane_with_payload(SCENARIO.crane, M), laws, plan.derivatives_at(times), smooth=True,
                            v_eps=float(plan.extras["v_eps"]))
        got = np.array([lift.values(t) for t in times])
        assert np.max(np.abs(got[:, 3:] - expected.forces)) < 1e-7
        assert np.max(np.abs(got[:, :3] - expected.state[:, 0:5:2])) < 1e-9
        ref, u = feedforward_for_mass(plan, SCENARIO, M, times)
        assert np.max(np.abs(u - expected.forces)) < 1e-12
        assert np.max(np.abs(u - feedforward_for_mass(plan, SCENARIO, 0.5, times)[1])) > 0.1  # M matters
    _, at_knots = feedforward_for_mass(plan, SCENARIO, SCENARIO.crane.mass_payload)
    assert np.max(np.abs(at_knots - plan.forces)) < 1e-9
    stored = FeedforwardSource(plan, SCENARIO)
    assert np.max(np.abs(np.array([stored.values(t) for t in plan.t[:-1]])[:, 3:] - plan.forces[:-1])) < 1e-7


def test_simulate_with_payload_mass_feeds_the_lift_or_the_plan_and_warns_outside(tmp_path, capsys,
                                                                                  open_floor_plans):
    """``simulate --payload-mass M``: the simulated crane carries M; its logged u_ff is the lift's
    (default) or the plan's; the plan's range is printed; a mass outside it warns (the run still
    happens); ``--feedforward`` without a mass is an error (exit 2)."""
    from drake_crane.files import save_plan, load_simulation

    plan = open_floor_plans[RANGE].plan
    plan_file = tmp_path / "range.npz"
    save_plan(plan_file, plan)
    yaml = OPEN_FLOOR_PATH(tmp_path)
    laws = friction_laws(SCENARIO, "CM")
    runs = {}
    for mode in ("lift", "plan"):
        out = tmp_path / f"{mode}.npz"
        assert main(["simulate", yaml, str(plan_file), "-o", str(out), "--payload-mass", "0.62",
                     "--feedforward", mode]) == 0
        printed = capsys.readouterr()
        assert "payload         0.62 kg (plan's payload-mass range 0.35-0.65 kg); feedforward: " + mode in printed.out
        assert "warning" not in printed.err, printed.err
        sim = load_simulation(out)
        assert float(sim.extras["payload_mass"]) == 0.62 and str(sim.extras["feedforward"]) == mode
        runs[mode] = sim
    t = runs["lift"].t
    inside = t < plan.duration - 1e-9
    for mode, mass in (("lift", 0.62), ("plan", 0.5)):
        expected = flat_map(crane_with_payload(SCENARIO.crane, mass), laws, plan.derivatives_at(t), smooth=True,
                            v_eps=float(plan.extras["v_eps"])).forces
        u = np.asarray(runs[mode].extras["u_ff"])
        off_knots = np.min(np.abs(t[:, None] - plan.t[None, :]), axis=1) > 1e-6
        assert np.max(np.abs(u - expected)[inside & off_knots]) < 1e-6, mode
    out = tmp_path / "outside.npz"
    assert main(["simulate", yaml, str(plan_file), "-o", str(out), "--payload-mass", "0.7"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "0.7 kg is outside the plan's range" in err and "0.35-0.65 kg" in err, err
    assert out.exists()
    assert main(["simulate", yaml, str(plan_file), "-o", str(tmp_path / "x.npz"), "--feedforward", "plan"]) == 2
    assert "'--feedforward'" in capsys.readouterr().err


def test_study_draws_records_and_reports_each_runs_payload_mass(tmp_path, open_floor_plans):
    """``study --payload-mass``: sweep run i carries the seeded draw i (uniform in the range, the
    same for every model), simulated with both feedforward modes; runs.jsonl records the mass
    and the mode, and the report splits the sweep by mode."""
    import json

    from drake_crane.study.report import write_study_report
    from drake_crane.planning.options import PlannerOptions
    from drake_crane.study import MODELS, study_scenario
    from drake_crane.study.runner import payload_draws

    plan = open_floor_plans[RANGE].plan  # the CM range plan stands in for all three models (no planning)
    out = tmp_path / "study"
    study = study_scenario(SCENARIO, out, runs=3, seed=4, jobs=1, tune=False, plans={m: plan for m in MODELS},
                           options=PlannerOptions(payload_mass=list(RANGE)), progress=lambda _: None)
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    draws = payload_draws(3, 4, RANGE)
    assert len(set(np.round(draws, 9))) == 3 and all(RANGE[0] <= m <= RANGE[1] for m in draws)
    assert sorted((r["model"], r["run"], r["feedforward"]) for r in rows) == sorted(
        (m, i, f) for m in MODELS for i in range(3) for f in ("lift", "plan"))
    for r in rows:
        assert r["payload_mass"] == pytest.approx(draws[r["run"]], abs=1e-12)
    report = write_study_report(tmp_path, [study], total_wall_time=1.0, versions={}).read_text()
    assert "Random loads" in report and "Feedforward `lift`" in report and "Feedforward `plan`" in report
    assert json.loads((out / "study.json").read_text())["settings"]["payload_mass"] == list(RANGE)


def test_plateau_profile_is_rest_to_rest_with_consistent_derivatives():
    """The range guess's constant-speed profile: 0 -> 1, derivatives 1..4 zero at both ends, each
    the time derivative of the one before (central differences), peak speed 1 / (1 - ramp)."""
    from drake_crane.planning.guess_timing import plateau_derivs

    s = np.linspace(0.0, 1.0, 200001)
    b = plateau_derivs(s, 0.2)
    h = s[1] - s[0]
    for k in range(4):
        fd = np.gradient(b[k], h)[5:-5]
        assert np.max(np.abs(fd - b[k + 1][5:-5])) < 1e-6 * max(1.0, np.max(np.abs(b[k + 1])))
    assert np.allclose(b[:, 0], [0, 0, 0, 0, 0]) and np.allclose(b[:, -1], [1, 0, 0, 0, 0])
    assert abs(b[1].max() - 1.25) < 1e-12 and np.all(np.diff(b[0]) >= 0)
