"""``drake-crane export``: a plan as a reference table (docs/FORMAT.md "Reference").

Round trip against the plan's own pieces (``Plan.derivatives_at``), the reverse flat map
(payload from the exported trolley, rope and swing columns) and the plan's knots; the three
file formats; the payload-mass feedforward; bad input before any work.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy.io import loadmat

from drake_crane.cli import main
from drake_crane.flatness import Jet, payload_jets
from drake_crane.identification.log import COLUMNS as LOG_COLUMNS
from drake_crane.files import save_plan
from drake_crane.scenario import scenario_from_text
from drake_crane.simulation.export import COLUMNS, IDENTIFICATION_COLUMNS, reference_table, sample_times

G = 9.81


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory, planned):
    path = tmp_path_factory.mktemp("export") / "hoist_over_cm.npz"
    save_plan(path, planned("hoist_over", "CM"))
    return path


@pytest.fixture(scope="module")
def csv_1khz(plan_file):
    out = plan_file.with_name("reference.csv")
    assert main(["export", str(plan_file), "-o", str(out), "--rate", "1000"]) == 0
    return out


def test_sample_times_are_exact_multiples_of_the_period_and_end_at_T():
    t = sample_times(1.2345, 1000.0)
    assert t[0] == 0.0 and t[-1] == 1.2345 and len(t) == 1236
    np.testing.assert_array_equal(t[:-1], np.arange(1235) / 1000.0)
    t = sample_times(0.5, 100.0)  # T a multiple of the period: no duplicate last sample
    assert len(t) == 51 and t[-1] == 0.5 and np.all(np.diff(t) > 0)


def test_the_1khz_csv_reads_with_csv_and_numpy_uniform_steps_knot_values(csv_1khz, planned):
    plan = planned("hoist_over", "CM")
    with open(csv_1khz, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert tuple(header[:9]) == LOG_COLUMNS == IDENTIFICATION_COLUMNS and header == list(COLUMNS)
    assert all(len(r) == len(header) for r in body)
    table = np.genfromtxt(csv_1khz, delimiter=",", names=True)
    assert table.dtype.names == tuple(header)
    np.testing.assert_allclose(np.array([float(r[0]) for r in body]), table["t"], rtol=0, atol=0)
    t = table["t"]
    steps = np.diff(t)
    # The CSV carries 12 significant digits (%.12g): T comes back to 5e-12 relative, which
    # depends on T's own digits; the k / 1000 s samples come back exactly.
    assert t[0] == 0.0 and t[-1] == pytest.approx(plan.duration, rel=1e-11, abs=0)
    np.testing.assert_allclose(steps[:-1], 1e-3, rtol=0, atol=1e-12)  # uniform 1 ms
    assert 0.0 < steps[-1] <= 1e-3 + 1e-12  # the last step ends exactly at T
    # At every interior knot t_k: the three samples after it lie on the knot's own quartic
    # piece (knots are ~10 ms apart); the parabola through them, extrapolated back to t_k
    # (less than 1 ms), gives the plan's knot values: positions and angles within 1e-8 (m,
    # rad), their rates within 1e-7 (m/s, rad/s),
    # forces within 1e-6 N where the axis moves faster than 20 mm/s and within 0.1 N
    # (under 2 % of a force range) near a velocity reversal, where the smooth friction
    # tanh(v / v_eps) turns within a millisecond and a parabola through three 1 ms samples
    # cannot follow it (measured: 2e-9 m, 1.6e-8 m/s, 6e-8 N, 0.078 N at the hoist's reversal).
    k = np.arange(1, len(plan.t) - 1)
    j = np.searchsorted(t, plan.t[k], side="left")
    assert np.all(t[j + 2] < plan.t[k + 1])
    x = (plan.t[k] - t[j]) / 1e-3
    weights = ((x - 1) * (x - 2) / 2, -x * (x - 2), x * (x - 1) / 2)

    def at_knots(col):
        return sum(w * table[col][j + i] for i, w in enumerate(weights))

    for i, col in enumerate(("x_t", "x_t_dot", "y_t", "y_t_dot", "L", "L_dot", "alpha", "alpha_dot", "beta",
                             "beta_dot")):
        assert np.max(np.abs(at_knots(col) - plan.states[k, i])) < (1e-7 if i % 2 else 1e-8), col
    for i, col in enumerate(("F_x", "F_y", "F_l")):
        error = np.abs(at_knots(col) - plan.forces[k, i])
        moving = np.abs(plan.states[k, 2 * i + 1]) > 0.02
        assert np.max(error) < 0.1 and np.all(error[moving] < 1e-6), col


def test_round_trip_against_the_plan_pieces_and_the_reverse_flat_map(planned):
    plan = planned("hoist_over", "CM")
    ref = reference_table(plan, 250.0)
    c = ref.columns
    inside = c["t"] < plan.duration
    d = plan.derivatives_at(c["t"][inside])
    for order, suffix in enumerate(("", "_dot", "_ddot")):  # payload columns = the plan's pieces
        for axis, name in enumerate(("x_p", "y_p", "z_p")):
            np.testing.assert_allclose(c[name + suffix][inside], d[:, axis, order], rtol=0, atol=1e-12)
    # the reverse map of the exported trolley/rope/swing jets gives the payload jets back
    jets = tuple(Jet(c[n], c[n + "_dot"], c[n + "_ddot"]) for n in ("x_t", "y_t", "L", "alpha", "beta"))
    for jet, name in zip(payload_jets(jets), ("x_p", "y_p", "z_p")):
        np.testing.assert_allclose(jet.v, c[name], rtol=0, atol=1e-9)
        np.testing.assert_allclose(jet.d, c[name + "_dot"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(jet.dd, c[name + "_ddot"], rtol=0, atol=1e-6)
    assert abs(c["alpha"][0] - np.pi / 2) < 1e-9 and abs(c["beta"][0]) < 1e-9  # the angle convention
    assert ref.metadata["model"] == "CM" and ref.metadata["T"] == plan.duration


def test_payload_mass_moves_the_holding_force_by_the_extra_weight(csv_1khz, plan_file):
    heavy = csv_1khz.with_name("heavy.csv")
    assert main(["export", str(plan_file), "-o", str(heavy), "--rate", "1000", "--payload-mass", "0.6"]) == 0
    a = np.genfromtxt(csv_1khz, delimiter=",", names=True)
    b = np.genfromtxt(heavy, delimiter=",", names=True)
    for row in (0, -1):  # at rest at the start and at T
        assert b["F_l"][row] - a["F_l"][row] == pytest.approx(-0.1 * G, abs=1e-9)
        assert a["F_l"][row] == pytest.approx(-0.5 * G, abs=1e-9)
    for col in ("x_t", "y_t", "L", "alpha", "beta", "x_p", "z_p"):  # the motion does not change
        np.testing.assert_array_equal(a[col], b[col])
    assert np.max(np.abs(b["F_x"] - a["F_x"])) > 1e-3  # the swing reaction scales with the mass


def test_json_and_mat_carry_the_columns_and_the_metadata(plan_file, tmp_path):
    js, mat = tmp_path / "r.json", tmp_path / "r.mat"
    assert main(["export", str(plan_file), "-o", str(js), "--rate", "100"]) == 0
    assert main(["export", str(plan_file), "-o", str(mat), "--rate", "100", "--payload-mass", "0.7"]) == 0
    doc = json.loads(js.read_text())
    meta = doc["metadata"]
    assert doc["columns"] == list(COLUMNS) and meta["units"]["F_l"] == "N"
    assert meta["scenario"] == "hoist_over" and meta["model"] == "CM" and meta["payload_mass"] == 0.5
    assert meta["friction_uncertainty"] == 0.0 and meta["version"] and "alpha = pi/2" in meta["conventions"]
    assert len(doc["data"]["t"]) == meta["samples"] and doc["data"]["t"][-1] == meta["T"]
    m = loadmat(mat, simplify_cells=True)
    assert m["metadata"]["payload_mass"] == 0.7 and m["metadata"]["payload_mass_plan"] == 0.5
    np.testing.assert_allclose(m["t"], doc["data"]["t"], rtol=0, atol=0)
    np.testing.assert_allclose(m["x_t"], doc["data"]["x_t"], rtol=0, atol=0)
    assert set(IDENTIFICATION_COLUMNS) <= set(m)


def test_sample_times_with_a_hold_stay_on_the_grid_through_T_plus_S():
    t = sample_times(1.2345, 1000.0, hold=0.5)
    np.testing.assert_array_equal(t, np.arange(1735 + 1) / 1000.0)  # k / HZ only; 1.735 = T + S
    assert t[-1] >= 1.2345 + 0.5 and t[-2] < 1.2345 + 0.5
    t = sample_times(1.2345, 1000.0, hold=0.0)  # the first grid time at or after T
    np.testing.assert_array_equal(t, np.arange(1235 + 1) / 1000.0)
    t = sample_times(0.5, 100.0, hold=0.2)
    np.testing.assert_array_equal(t, np.arange(71) / 100.0)


def test_the_hold_rows_are_the_goal_at_rest_with_the_holding_forces(plan_file, planned, tmp_path):
    plan = planned("hoist_over", "CM")
    scenario = scenario_from_text(plan.scenario)
    rate, hold = 500.0, 2.0
    for mass, name in ((None, "held.csv"), (0.6, "held_heavy.csv")):
        out = tmp_path / name
        extra = [] if mass is None else ["--payload-mass", str(mass)]
        assert main(["export", str(plan_file), "-o", str(out), "--rate", "500", "--hold", "2"] + extra) == 0
        table = np.genfromtxt(out, delimiter=",", names=True)
        t = table["t"]
        k = np.rint(t * rate)
        np.testing.assert_array_equal(k, np.arange(len(t)))  # every row on the k / HZ grid
        np.testing.assert_allclose(t, k / rate, rtol=1e-12, atol=0)  # to the CSV's 12 digits
        assert t[-1] >= plan.duration + hold > t[-2]
        after = t > plan.duration
        assert after.sum() == len(t) - int(np.floor(plan.duration * rate)) - 1
        held = {n: table[n][after] for n in table.dtype.names}
        x, y, z = scenario.goal
        m = scenario.crane.mass_payload if mass is None else mass
        expected = {"x_t": x, "y_t": y, "L": -z, "alpha": np.pi / 2, "beta": 0.0, "x_p": x, "y_p": y, "z_p": z,
                    "F_x": 0.0, "F_y": 0.0, "F_l": -m * G}
        for n, value in expected.items():
            np.testing.assert_allclose(held[n], value, rtol=0, atol=1e-9 if n.startswith("F") else 1e-6,
                                       err_msg=n)
            assert np.all(held[n] == held[n][0]), n  # the same row throughout
        for n in table.dtype.names:
            if n.endswith("_dot") or n.endswith("_ddot"):
                np.testing.assert_array_equal(held[n], 0.0, err_msg=n)


def test_without_a_hold_the_last_row_is_at_T_off_the_grid(csv_1khz, planned):
    plan = planned("hoist_over", "CM")
    t = np.genfromtxt(csv_1khz, delimiter=",", names=True)["t"]
    assert t[-1] == pytest.approx(plan.duration, rel=1e-11, abs=0)
    assert abs(plan.duration * 1000 - round(plan.duration * 1000)) > 1e-6  # T is off the 1 ms grid here
    assert 0.0 < t[-1] - t[-2] < 1e-3 - 1e-9


@pytest.mark.parametrize("hold", ["-1", "nan", "inf", "1e9"])
def test_a_bad_hold_exits_2_before_anything_is_written(plan_file, tmp_path, capsys, hold):
    assert main(["export", str(plan_file), "-o", str(tmp_path / "r.csv"), "--hold", hold]) == 2
    err = capsys.readouterr().err
    assert "--hold" in err and err.count("\n") == 1, err  # 1e9 s: too many samples at the rate
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, field", [
    (["-o", "{tmp}/r.txt"], "--output"),  # unknown suffix
    (["-o", "/proc/r.csv"], "--output"),  # os.access says yes to root here; nothing can be made
    (["-o", "{tmp}/r.csv", "--rate", "0"], "--rate"),
    (["-o", "{tmp}/r.csv", "--payload-mass", "-1"], "--payload-mass"),
])
def test_bad_export_arguments_exit_2_and_write_nothing(plan_file, tmp_path, capsys, argv, field):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(["export", str(plan_file)] + argv) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_the_output_is_checked_before_the_plan_is_read(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "r.xlsx")]) == 2
    assert "unknown file type '.xlsx'" in capsys.readouterr().err
