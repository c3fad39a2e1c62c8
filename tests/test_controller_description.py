"""The controller in machine-readable outputs: ``simulate --json`` and the export's JSON/MAT
metadata carry the PI gains exactly (float equality), the anti-windup scheme and the
saturation limits the controller works against, so a user who copies them gets the same
controller.

Independent evidence: the gains read back from the controller's own Drake blocks (the
``pi_law`` and ``integrator_rate`` matrices the simulation integrates), a gains file with
more digits than any printout, and the default rule evaluated here.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.io import loadmat

from drake_crane.cli import main
from drake_crane.files import load_simulation, save_plan
from drake_crane.flatness import crane_with_payload
from drake_crane.scenario import load_scenario
from drake_crane.simulation.closed_loop import build_closed_loop
from drake_crane.simulation.controller import ANTI_WINDUP, GAIN_AXES, PIGains
from drake_crane.simulation.default_gains import default_gains
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")
FILE_GAINS = {"x": {"kp": 123.45678901234567, "ki": 98.76543210987654, "kb": 1.2345678901234567},
              "hoist": {"kp": 87.65432109876543, "ki": 43.21098765432109}}


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plans") / "plan.npz"
    save_plan(path, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3))
    return path


def test_the_description_is_what_the_drake_blocks_integrate():
    gains = PIGains.from_dict(FILE_GAINS, base=default_gains(SCENARIO))
    loop = build_closed_loop(SCENARIO, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3), gains)
    described = loop.controller.describe()
    law = loop.controller.GetSubsystemByName("pi_law").D()  # [command; feedback; error] rows
    rate = loop.controller.GetSubsystemByName("integrator_rate").D()  # [diag ki, -diag kb, diag kb]
    for i, axis in enumerate(GAIN_AXES):
        g = described["gains"][axis]
        assert g["kp"] == law[3 + i, i] and g["ki"] == rate[i, i] and g["kb"] == rate[i, 6 + i]
    lower, upper = SCENARIO.limits.force_bounds()
    assert [described["anti_windup"]["saturation"][a] for a in GAIN_AXES] == np.column_stack(
        [lower, upper]).tolist()
    assert described["anti_windup"]["scheme"] == ANTI_WINDUP == "back-calculation"


def test_simulate_json_carries_the_exact_gains_it_ran_with(plan_file, tmp_path):
    gains_file = tmp_path / "gains.json"
    gains_file.write_text(json.dumps(FILE_GAINS))
    out, metrics = tmp_path / "sim.npz", tmp_path / "metrics.json"
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(out), "--gains", str(gains_file),
                 "--json", str(metrics)]) == 0
    doc = json.loads(metrics.read_text())
    c = doc["controller"]
    default = default_gains(SCENARIO).to_dict()
    assert c["gains"]["x"] == FILE_GAINS["x"]  # float equality, every digit
    assert c["gains"]["hoist"]["kp"] == FILE_GAINS["hoist"]["kp"]
    assert c["gains"]["hoist"]["ki"] == FILE_GAINS["hoist"]["ki"]
    assert c["gains"]["hoist"]["kb"] == 2.0 * FILE_GAINS["hoist"]["ki"] / FILE_GAINS["hoist"]["kp"]
    assert c["gains"]["y"] == default["y"]  # the file lacks y: the crane's default
    assert c["gains"] == json.loads(str(load_simulation(out).extras["gains"]))
    assert c["anti_windup"]["scheme"] == "back-calculation" and c["rest_hold"] is None
    assert c["anti_windup"]["saturation"]["hoist"] == SCENARIO.limits.force_hoist
    assert PIGains.from_dict(c["gains"]).to_dict() == c["gains"]  # copied back: the same gains


def test_the_export_metadata_carries_the_controller_simulate_uses(plan_file, tmp_path):
    sim_json = tmp_path / "m.json"
    assert main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / "s.npz"),
                 "--json", str(sim_json)]) == 0
    simulated = json.loads(sim_json.read_text())["controller"]
    js, mat = tmp_path / "r.json", tmp_path / "r.mat"
    assert main(["export", str(plan_file), "-o", str(js), "--rate", "100"]) == 0
    meta = json.loads(js.read_text())["metadata"]
    assert meta["controller"] == simulated  # the same gains, limits and law, exactly
    assert meta["controller"]["gains"] == default_gains(SCENARIO).to_dict()
    heavy = dataclasses.replace(SCENARIO, crane=crane_with_payload(SCENARIO.crane, 0.6))
    assert main(["export", str(plan_file), "-o", str(mat), "--rate", "100", "--payload-mass", "0.6"]) == 0
    m = loadmat(mat, simplify_cells=True)["metadata"]["controller"]
    for axis, g in default_gains(heavy).to_dict().items():
        for key, value in g.items():
            assert float(m["gains"][axis][key]) == value, (axis, key)
    assert m["anti_windup"]["scheme"] == "back-calculation"
