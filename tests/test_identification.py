"""Friction identification: ``drake-crane excite`` and ``drake-crane identify``.

Round trip: the excitation written by ``excite`` (2 speeds, a 130 s motion) is simulated
once per module with the real closed loop (Drake Diagram, stick-slip plant, PI) on a crane
whose friction differs from the shared crane's (``identification_data.true_scenario``),
logged with seeded measurement noise (positions 0.1 mm, angles 1 mrad, forces 0.02 N) and
identified from the shared crane's scenario (the prior). The truth's covered travel per
direction comes from the simulator's own stick/slip modes, not from the identification.
Default-run cost: ~10-20 s (one simulation, a few identify runs of ~1 s each).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.dynamics import accelerations
from drake_crane.identification.log import log_text, write_log
from drake_crane.identification.motion import friction_forces
from drake_crane.files import load_plan
from drake_crane.scenario import load_scenario, polynomial
from drake_crane.simulation import simulate_plan

from identification_data import noisy, true_scenario

AXES = ("x", "y")


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def excited(tmp_path_factory):
    """The excitation (via the installed script), its simulation on the true crane and logs."""
    folder = tmp_path_factory.mktemp("identification")
    exe = shutil.which("drake-crane") or str(Path(sys.executable).parent / "drake-crane")
    r = subprocess.run([exe, "excite", "hoist_over", "-o", str(folder / "excitation.csv"), "--plan",
                        str(folder / "excitation.npz"), "--speeds", "2"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    prior = load_scenario("hoist_over")
    true = true_scenario(prior)
    (folder / "true.yaml").write_text(true.source_text)
    plan = load_plan(folder / "excitation.npz")
    sim = simulate_plan(true, plan)  # feedforward from the plan's (prior) model, true friction
    states, forces = noisy(sim.states, sim.forces, seed=7)
    write_log(folder / "log.csv", sim.t, states, forces)
    write_log(folder / "log_no_angles.csv", sim.t, states, forces, angles=False)
    labels = plan.extras["excitation_labels"]
    return {"folder": folder, "prior": prior, "true": true, "plan": plan, "sim": sim, "states": states,
            "forces": forces, "labels": labels, "excite_out": r.stdout + r.stderr}


def time_of(excited, label: str) -> float:
    """Start time of the first knot interval with ``label`` in the excitation plan [s]."""
    k = int(np.flatnonzero(excited["labels"] == label)[0])
    return float(excited["plan"].t[k])


def covered_by_truth(excited, k: int, sign: int) -> tuple[float, float]:
    """Range of axis k's position where the simulator's mode says slipping in direction sign."""
    sim = excited["sim"]
    p = sim.states[sim.extras["modes"][:, k] == sign, 2 * k]
    return float(p.min()), float(p.max())


def check_against_truth(excited, identified_path: Path) -> dict:
    """Relative RMS dry errors over the truly covered travel and relative viscous errors."""
    ident = load_scenario(identified_path)
    true = excited["true"].crane.friction
    errors = {}
    for k, name in enumerate(AXES):
        for sign, key in ((1, "pos"), (-1, "neg")):
            lo, hi = covered_by_truth(excited, k, sign)
            grid = np.linspace(lo, hi, 400)
            truth = polynomial(np.asarray(getattr(getattr(true, name), f"dry_{key}")), grid)
            fit = polynomial(np.asarray(getattr(getattr(ident.crane.friction, name), f"dry_{key}")), grid)
            errors[f"{name} dry_{key}"] = float(np.sqrt(np.mean((fit - truth) ** 2) / np.mean(truth ** 2)))
            errors[f"{name} viscous_{key}"] = abs(getattr(getattr(ident.crane.friction, name), f"viscous_{key}")
                                                  / getattr(getattr(true, name), f"viscous_{key}") - 1.0)
    errors["hoist viscous"] = abs(ident.crane.friction.hoist.viscous / true.hoist.viscous - 1.0)
    errors["hoist dry"] = abs(ident.crane.friction.hoist.dry / true.hoist.dry - 1.0)
    return errors


# Measured on these logs: dry functions within 0.15 % RMS, viscous within 0.7 % (the exact
# figures move a little with the closed loop's gains and integrator). The tolerances
# (5 % RMS dry, 10 % viscous) are far above that; the guards below also catch a method that
# got worse: with M_x off by half the x dry error is 1.3 % and x viscous 3.7 %, with the rope
# reaction left out of eq. (1) x dry 0.41 % (borderline) -- both pass the issue's
# tolerances, not the guards. (The exact inverse of eqs. 1-3 is checked to 1e-9 N below.)
TOLERANCE = {"dry": 0.05, "viscous": 0.10}
GUARD = {"dry": 0.004, "viscous": 0.015}


def assert_within_tolerances(errors: dict) -> None:
    for key, value in errors.items():
        kind = "dry" if "dry" in key and "hoist" not in key else "viscous"
        limit = min(TOLERANCE[kind], GUARD[kind])
        assert value < limit, f"{key}: relative error {value:.4f} >= {limit} (all: {errors})"


# ---------------------------------------------------------------------------- round trip

def test_round_trip_identifies_the_true_friction(excited, capsys):
    folder = excited["folder"]
    out = folder / "identified.yaml"
    rc, stdout, err = run_cli(["identify", "hoist_over", folder / "log.csv", "-o", out], capsys)
    assert rc == 0, err
    assert "warning" not in err  # a log of a crane whose friction differs from the prior
    errors = check_against_truth(excited, out)
    print(errors, file=sys.__stdout__)
    assert_within_tolerances(errors)
    # The truth differs from the prior by more than the tolerance (the fit is not the prior).
    prior = excited["prior"].crane.friction
    assert abs(prior.x.viscous_neg / excited["true"].crane.friction.x.viscous_neg - 1) > 0.2
    # Report: residuals per axis and the travel covered per direction; figure written.
    for row in ("x     +", "x     -", "y     +", "y     -", "hoist +", "hoist -"):
        assert row in stdout
    assert "residual rms [N]" in stdout and "covered [m]" in stdout
    assert (folder / "identified.png").stat().st_size > 10_000
    # OUT.yaml is SCENARIO with the friction replaced: everything else unchanged.
    ident = load_scenario(out)
    assert ident.limits == excited["prior"].limits and ident.obstacles == excited["prior"].obstacles
    assert ident.crane.mass_x == excited["prior"].crane.mass_x
    assert "versions" in out.read_text().splitlines()[1]


def test_fitting_the_excite_table_itself_warns(excited, capsys):
    """The excite CSV holds the commanded feedforward of the prior friction: its fit restates
    the prior and used to be reported as a perfect identification without a word."""
    folder = excited["folder"]
    rc, _, err = run_cli(["identify", "hoist_over", folder / "excitation.csv", "-o", folder / "echo.yaml"],
                         capsys)
    assert rc == 0
    assert "warning: the fit restates hoist_over's own friction" in err and "'excite' table" in err


def test_round_trip_without_angles_reconstructs_the_swing(excited, capsys):
    folder = excited["folder"]
    out = folder / "identified_no_angles.yaml"
    rc, stdout, err = run_cli(["identify", "hoist_over", folder / "log_no_angles.csv", "-o", out], capsys)
    assert rc == 0, err
    assert "angles not logged: swing reconstructed" in stdout
    assert_within_tolerances(check_against_truth(excited, out))


def test_two_logs_are_pooled(excited, capsys):
    """The log cut in two at the dwell before the y section: the same model as from one log."""
    folder = excited["folder"]
    sim = excited["sim"]
    k = int(np.flatnonzero(excited["labels"] == "x-")[-1])
    cut = float(excited["plan"].t[k + 1]) + 0.2  # in the dwell after the last x pass
    first = sim.t < cut
    write_log(folder / "a.csv", sim.t[first], excited["states"][first], excited["forces"][first])
    write_log(folder / "b.csv", sim.t[~first], excited["states"][~first], excited["forces"][~first])
    out = folder / "pooled.yaml"
    rc, stdout, err = run_cli(["identify", "hoist_over", folder / "a.csv", folder / "b.csv", "-o", out], capsys)
    assert rc == 0, err
    assert f"log {folder / 'a.csv'}" in stdout and f"log {folder / 'b.csv'}" in stdout
    assert_within_tolerances(check_against_truth(excited, out))


# ------------------------------------------------------------------------ the excitation

def test_excitation_moves_each_axis_both_ways_over_the_travel_at_several_speeds(excited):
    table = np.loadtxt(excited["folder"] / "excitation.csv", delimiter=",", skiprows=1)
    header = (excited["folder"] / "excitation.csv").read_text().splitlines()[0]
    assert header == "t,x_t,y_t,L,F_x,F_y,F_l"
    scenario = excited["prior"]
    lim = scenario.limits
    lower, upper = lim.force_bounds()
    t = table[:, 0]
    assert np.allclose(np.diff(t), 0.01)
    for k, (lo, hi) in enumerate((lim.trolley_x, lim.trolley_y, lim.rope_length)):
        q = table[:, 1 + k]
        assert q.min() >= lo and q.max() <= hi
        assert q.min() <= lo + 0.021 and q.max() >= hi - 0.021  # the whole travel but the 2 cm margins
        v = np.gradient(q, t)
        for sign in (1, -1):
            moving = sign * v > 1e-3
            assert moving.sum() > 100
            # Several cruise speeds: distinct plateaus of |v| held for 1 s or more.
            plateaus = {round(float(s), 3) for s in np.abs(v[moving]) if
                        np.count_nonzero(np.abs(np.abs(v[moving]) - s) < 1e-4) > 100}
            assert len(plateaus) >= 2, (k, sign, sorted(plateaus))
    forces = table[:, 4:]
    assert np.all(forces <= upper - 0.75 + 1e-6) and np.all(forces >= lower + 0.75 - 1e-6)
    assert "ignores obstacles" in excited["excite_out"]  # hoist_over's wall is in the way


def test_excitation_reference_and_forces_are_the_plans_flat_map(excited):
    """The CSV is the plan the simulator ran: reference = the logged run's reference."""
    table = np.loadtxt(excited["folder"] / "excitation.csv", delimiter=",", skiprows=1)
    sim = excited["sim"]
    n = min(len(table), len(sim.t))
    assert np.allclose(table[:n, 0], sim.t[:n])
    assert np.max(np.abs(table[:n, 1:4] - sim.extras["reference"][:n])) < 1e-6
    assert np.max(np.abs(table[:n, 4:] - sim.extras["u_ff"][:n])) < 1e-6


def test_excite_refuses_force_limits_without_room(tmp_path, capsys):
    text = load_scenario("hoist_over").source_text.replace("force_x: [-8.0, 8.0]", "force_x: [-5.6, 5.6]")
    scenario = tmp_path / "weak.yaml"
    scenario.write_text(text)
    rc, _, err = run_cli(["excite", scenario, "-o", tmp_path / "e.csv", "--plan", tmp_path / "e.npz"], capsys)
    assert rc == 2 and "no room to move the x axis" in err
    rc, _, err = run_cli(["excite", "hoist_over", "-o", tmp_path / "e.csv", "--speeds", "0"], capsys)
    assert rc == 2 and "--speeds" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["weak.yaml"]


# ------------------------------------------------------------- equations and the swing

def test_friction_from_the_equations_of_motion_inverts_dynamics(three_obstacles):
    """Forward eqs. (1)-(5) with known friction, then friction_forces: the same friction."""
    rng = np.random.default_rng(3)
    crane = three_obstacles.crane
    n = 200
    state = np.column_stack([rng.uniform(0, 0.5, n), rng.normal(0, 0.2, n), rng.uniform(0, 0.6, n),
                             rng.normal(0, 0.2, n), rng.uniform(0.2, 0.7, n), rng.normal(0, 0.2, n),
                             np.pi / 2 + rng.normal(0, 0.2, n), rng.normal(0, 0.5, n),
                             rng.normal(0, 0.2, n), rng.normal(0, 0.5, n)])
    F = np.column_stack([rng.normal(0, 5, n), rng.normal(0, 4, n), rng.uniform(-7, -3, n)])
    f = np.column_stack([rng.normal(0, 4, n), rng.normal(0, 3, n), rng.normal(0, 1, n)])
    for exact in (False, True):
        xdd, ydd, Ldd, _, _ = accelerations(crane, state.T, F.T, f.T, exact_rope_reaction=exact)
        got = friction_forces(crane, state[:, 0:5:2], state[:, 1:6:2], np.column_stack([xdd, ydd, Ldd]),
                              state[:, [6, 8]], state[:, [7, 9]], F, exact_rope_reaction=exact)
        assert np.max(np.abs(got - f)) < 1e-9


def test_reconstructed_swing_matches_the_simulated_one(excited):
    from drake_crane.identification.log import read_log
    from drake_crane.identification.motion import friction_samples

    samples = friction_samples(excited["true"].crane, read_log(excited["folder"] / "log_no_angles.csv"))
    true_angles = excited["sim"].states[:, [6, 8]]
    error = np.abs(samples.angles - true_angles)
    swing = np.abs(true_angles - [np.pi / 2, 0.0]).max()
    assert swing > 0.01  # the excitation does swing the payload (18 mrad with the default gains)
    # Measured: within 4 mrad of an 18 mrad peak swing over 130 s, open loop. 5 mrad is
    # m_p g 5e-3 = 0.025 N of rope reaction on a trolley: under 1 % of its dry friction.
    assert error.max() < 5e-3, (error.max(), swing)


# --------------------------------------------------------------------------- bad logs

def _good_rows(excited) -> list[str]:
    return (excited["folder"] / "log.csv").read_text().splitlines()


def _truncated(excited, label: str) -> str:
    """The log up to the start of the first knot interval labelled ``label``."""
    sim = excited["sim"]
    keep = sim.t < time_of(excited, label)
    return log_text(sim.t[keep], excited["states"][keep], excited["forces"][keep])


def _bad_logs(excited) -> list[tuple[str, str, str]]:
    rows = _good_rows(excited)
    header, body = rows[0], rows[1:]
    nan_row = body[500].split(",")
    nan_row[7] = "nan"
    inf_row = body[600].split(",")
    inf_row[3] = "inf"
    swapped = list(body)
    swapped[900], swapped[901] = swapped[901], swapped[900]
    word = body[10].split(",")
    word[1] = "abc"
    no_fy = [",".join(c for i, c in enumerate(r.split(",")) if i != 7) for r in rows]
    only_alpha = [",".join(c for i, c in enumerate(r.split(",")) if i != 5) for r in rows]
    return [
        ("missing column", "\n".join(no_fy), "missing columns F_y"),
        ("one angle only", "\n".join(only_alpha), "column alpha is given without beta"),
        ("non-increasing t", "\n".join([header] + swapped), "column t is not increasing: line 903"),
        ("NaN", "\n".join([header] + body[:500] + [",".join(nan_row)] + body[501:]),
         "line 502, column F_y: nan (NaN or inf)"),
        ("inf", "\n".join([header] + body[:600] + [",".join(inf_row)] + body[601:]),
         "line 602, column L: inf (NaN or inf)"),
        ("not a number", "\n".join([header] + body[:10] + [",".join(word)] + body[11:]),
         "line 12, column x_t: not a number"),
        ("too short", "\n".join([header] + body[:40]), "too short: 40 samples"),
        ("empty", "", "empty file"),
        # The log stops after the hoist's first (upward) move: it never slips downward.
        ("never slips", _truncated(excited, "hoist+"), "hoist: never slips in the positive direction"),
        # The log stops before the first x- pass: only the 3 cm positioning move ran in -x.
        ("too little travel", _truncated(excited, "x-"),
         "x: negative direction covers 0.02..0.05 m of the travel 0..0.5 m"),
    ]


def test_every_bad_log_exits_2_naming_the_problem_and_writes_nothing(excited, tmp_path, capsys):
    cases = _bad_logs(excited)
    for name, text, message in cases:
        folder = tmp_path / name.replace(" ", "_")
        folder.mkdir()
        log = folder / "bad.csv"
        log.write_text(text)
        rc, out, err = run_cli(["identify", "hoist_over", log, "-o", folder / "out.yaml"], capsys)
        assert rc == 2, (name, out, err)
        assert message in err, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert sorted(p.name for p in folder.iterdir()) == ["bad.csv"], name


def test_bad_options_and_missing_log_exit_2(excited, tmp_path, capsys):
    log = excited["folder"] / "log.csv"
    for argv, message in (([log, "--window", "0"], "--window"), ([log, "--min-coverage", "1.5"], "--min-coverage"),
                          ([tmp_path / "none.csv"], "no such log file")):
        rc, _, err = run_cli(["identify", "hoist_over", *argv, "-o", tmp_path / "out.yaml"], capsys)
        assert rc == 2 and message in err, err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- usefulness (slow)

@pytest.mark.slow
def test_identified_model_plans_as_well_as_the_true_model(excited, capsys):
    """CM plans with the identified and with the true friction, both simulated on the true
    crane: the identified plan's max tracking error is within 20 % of the true plan's."""
    from drake_crane.planning import plan_trajectory

    out = excited["folder"] / "useful.yaml"
    rc, _, err = run_cli(["identify", "hoist_over", excited["folder"] / "log.csv", "-o", out], capsys)
    assert rc == 0, err
    identified, true = load_scenario(out), excited["true"]
    results = {}
    for name, scenario in (("identified", identified), ("true", true)):
        result = plan_trajectory(scenario, "CM", seed=0, progress=None)
        assert result.success, result.summary()
        sim = simulate_plan(true, result.plan)
        results[name] = (sim.metrics["max_tracking_error"], result.plan.duration)
    print(f"max tracking error identified {results['identified'][0] * 1000:.3f} mm (T {results['identified'][1]:.3f} s), "
          f"true {results['true'][0] * 1000:.3f} mm (T {results['true'][1]:.3f} s)", file=sys.__stdout__)
    assert results["identified"][0] <= 1.2 * results["true"][0]
