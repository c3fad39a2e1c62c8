"""One meaning of "default gains": the pole-placement rule (``default_gains.py``) for the payload
mass the controller knows, used by ``simulate_plan``, ``drake-crane simulate``, the study
without tuning and its viewer (``study/worst_runs.py``).

Independent evidence: the hoist's gains computed here from the rule's formulas for the mass
each mode knows (``lift``: the load; ``plan``: the plan's nominal mass, made different from
the simulated scenario's own), read back from the controller the simulation ran; the study's
sweep rows against ``simulate_plan`` runs and against the viewer's re-simulation.
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from drake_crane.cli import main
from drake_crane.files import npz_bytes, save_plan
from drake_crane.flatness import crane_with_payload
from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.closed_loop import plan_scenario
from drake_crane.simulation.default_gains import BANDWIDTH_FACTOR, default_gains, default_gains_for_run
from drake_crane.study import tasks
from drake_crane.study.files import StudyFiles
from drake_crane.study.worst_runs import resimulate_worst
from crane_test_data import make_plan

SCENARIO = load_scenario("hoist_over")  # mass_payload 0.5 kg
PLAN_MASS = 0.45  # the plan below is made for a crane carrying this (its nominal mass)
LOAD = 0.6  # outside the plan's (single-mass) range: simulated with a warning
pytestmark = pytest.mark.filterwarnings("ignore:the payload mass .* is outside the plan's range")


def carrying(mass: float):
    return dataclasses.replace(SCENARIO, crane=crane_with_payload(SCENARIO.crane, mass))


def hoist_rule(mass: float) -> tuple[float, float]:
    """(kp, ki) of the hoist by the rule's formulas: M = m_p + J_l, D = its viscous coefficient,
    poles -D/(3M), -D/(3M) +- j omega_d, omega_d = 3 sqrt(g / L_min)."""
    c = SCENARIO.crane
    M, D = mass + c.inertia_hoist, c.friction.hoist.viscous
    omega = BANDWIDTH_FACTOR * math.sqrt(c.gravity / SCENARIO.limits.rope_length[0])
    sigma = D / (3.0 * M)
    return M * (3.0 * sigma ** 2 + omega ** 2), M * sigma * (sigma ** 2 + omega ** 2)


@pytest.fixture(scope="module")
def plan():
    """A short rest-to-rest plan made for the crane carrying PLAN_MASS (embedded in its scenario)."""
    made = make_plan(carrying(PLAN_MASS), duration=2.0, dt=0.02, lift=0.2)
    assert plan_scenario(made, SCENARIO).crane.mass_payload == PLAN_MASS
    return made


@pytest.mark.parametrize("mode, mass", [(None, None), ("lift", LOAD), ("plan", LOAD)])
def test_the_rule_for_the_mass_the_controller_knows(mode, mass):
    known = {None: SCENARIO.crane.mass_payload, "lift": LOAD, "plan": PLAN_MASS}[mode]
    gains, source = default_gains_for_run(SCENARIO, PLAN_MASS, mass, mode)
    kp, ki = hoist_rule(known)
    assert gains.hoist.kp == pytest.approx(kp, rel=1e-12) and gains.hoist.ki == pytest.approx(ki, rel=1e-12)
    assert gains.x == default_gains(SCENARIO).x and gains.y == default_gains(SCENARIO).y  # no m_p in them
    assert f"{known:g} kg" in source


def test_simulate_plan_runs_with_the_gains_of_the_mass_each_mode_knows(plan):
    """Read back from the controller that ran: the load's rule with lift, the plan's nominal with
    plan (not the load's, not the simulated scenario's 0.5 kg), the scenario's without a load."""
    for mode, mass, known in [(None, None, 0.5), ("lift", LOAD, LOAD), ("plan", LOAD, PLAN_MASS)]:
        sim = simulate_plan(SCENARIO, plan, payload_mass=mass, feedforward=mode, settle=0.2)
        used = sim.metrics["controller"]["gains"]["hoist"]
        assert (used["kp"], used["ki"]) == pytest.approx(hoist_rule(known), rel=1e-12), mode
        assert json.loads(str(sim.extras["gains"])) == default_gains(carrying(known)).to_dict()
        assert f"{known:g} kg" in str(sim.extras["gains_source"])


def test_simulate_command_prints_and_runs_the_same_defaults(plan, tmp_path, capsys):
    plan_file = tmp_path / "plan.npz"
    save_plan(plan_file, plan)
    for mode, known in (("plan", PLAN_MASS), ("lift", LOAD)):
        out = tmp_path / f"{mode}.json"
        assert main(["simulate", "hoist_over", str(plan_file), "-o", str(tmp_path / f"sim_{mode}.npz"),
                     "--payload-mass", str(LOAD), "--feedforward", mode, "--json", str(out)]) == 0
        assert json.loads(out.read_text())["controller"]["gains"] == default_gains(carrying(known)).to_dict()
        assert f"carrying {known:g} kg" in capsys.readouterr().out


def test_the_study_and_its_viewer_use_the_same_defaults_as_simulate(plan):
    """Untuned study: its nominal run and its sweep rows (both modes, a load) are those of
    ``simulate_plan`` with ``gains=None``; the viewer's re-simulation of the rows matches them."""
    text, planned = SCENARIO.source_text, {"model": "CM", "file": npz_bytes(plan.to_arrays())}
    nominal = tasks.simulation_from(tasks.nominal_task(text, planned, None))
    assert json.loads(str(nominal.extras["gains"])) == default_gains(SCENARIO).to_dict()
    rows = []
    for run, mode in enumerate(("lift", "plan")):
        row = tasks.sweep_task(text, planned, None, {"scenario": "hoist_over"}, run, 0.3, 7, LOAD, mode)
        alone = simulate_plan(SCENARIO, plan, friction_variation=0.3, seed=7, payload_mass=LOAD, feedforward=mode)
        expected = tasks.record({"scenario": "hoist_over"}, "CM", run, 0.3, 7, alone)
        assert {k: row[k] for k in expected if k != "real_time_factor"} == \
            {k: v for k, v in expected.items() if k != "real_time_factor"}, mode
        rows.append(row)
    study = StudyFiles(folder=None, runs_file=None, scenario=SCENARIO, plans={"CM": plan},
                       nominal={"CM": nominal}, gains=None, gains_file=None, runs=rows)
    for worst in resimulate_worst(study, len(rows)):
        assert worst.differences == []
        known = PLAN_MASS if worst.row["feedforward"] == "plan" else LOAD
        assert json.loads(str(worst.simulation.extras["gains"])) == default_gains(carrying(known)).to_dict()
