"""The planner's and the simulator's options objects: YAML round trips (Drake's
``yaml_dump_typed`` / ``yaml_load_typed``), one check per value with the message the CLI
prints, the CLI's defaults equal to the Python defaults, and keyword overrides. Pure: no
solve, no simulation."""

from __future__ import annotations

import pytest
from pydrake.common.yaml import yaml_dump_typed

from drake_crane.cli import _parser
from drake_crane.commands.options import planner_options, simulation_options
from drake_crane.commands.plan import plan_options
from drake_crane.errors import OptionError
from drake_crane.planning import PlannerOptions, StageTuning, load_planner_options, plan_trajectory
from drake_crane.planning.planner import DEFAULT_SCALES
from drake_crane.scenario import load_scenario
from drake_crane.simulation import SimulationOptions, load_simulation_options, simulate_plan

HOIST = load_scenario("hoist_over")


def _planner_example() -> PlannerOptions:
    """Every kind of field away from its default."""
    return PlannerOptions(solver="ipopt", ipopt_options={"max_iter": 200, "tol": 1e-8, "mu_strategy": "adaptive"},
                          coarse_options={"acceptable_iter": 5}, v_eps=1e-3, mesh_ratio=0.6, coarse_levels=[8, 2],
                          remesh_tolerance=0.05, max_remesh=1, scales=[0.2, 0.3, 1.0, 2.0, 20.0], screen=False,
                          coarse_screen=False, max_intervals=400, force_headroom=0.5, friction_uncertainty=0.3,
                          payload_mass=[0.4, 0.6],
                          tuning=StageTuning(cold_max_iter=300, range_cold_targets=[1.0, 1.5, 4.0, 3.0],
                                             range_cold_max_iter=100, nominal_levels=[4, 2],
                                             screening={"window": 3, "force_fraction": 0.4},
                                             dual_start=False, exact_hessian=False))


def test_planner_options_round_trip_through_yaml(tmp_path):
    for options in (PlannerOptions(), _planner_example()):
        text = yaml_dump_typed(options)
        assert load_planner_options(data=text) == options, text
        path = tmp_path / "planner.yaml"
        path.write_text(text)
        assert load_planner_options(path) == options
    loaded = load_planner_options(data="friction_uncertainty: 0.2\ntuning:\n  exact_hessian: false\n")
    assert loaded == PlannerOptions(friction_uncertainty=0.2, tuning=StageTuning(exact_hessian=False))
    assert load_planner_options(data="ipopt_options: {tol: 1e-8, max_iter: 50}\n").ipopt_options == {
        "tol": 1e-8, "max_iter": 50}  # YAML reads 1e-8 as text: a number for IPOPT


def test_simulation_options_round_trip_through_yaml(tmp_path):
    example = SimulationOptions(settle=1.0, accuracy=1e-5, max_step=0.01, witness_isolation=1e-6, sample_period=0.02,
                                switch_forecast=False, realtime_rate=2.0, exact_rope_reaction=True,
                                friction_variation=0.5, seed=7, rest_hold=1e-3, payload_mass=0.62, feedforward="plan",
                                gains_source="a test")
    for options in (SimulationOptions(), example):
        text = yaml_dump_typed(options)
        assert load_simulation_options(data=text) == options, text
        path = tmp_path / "simulation.yaml"
        path.write_text(text)
        assert load_simulation_options(path) == options


@pytest.mark.parametrize("field,value,words", [
    ("friction_uncertainty", 1.5, "must be a fraction of the model's dry friction in [0, 1.5) (e.g. 0.3 for +-30 %), "
                                  "got 1.5"),
    ("friction_uncertainty", float("nan"), "in [0, 1.5)"),
    ("solver", "cplex", "must be one of ipopt-mumps, ipopt, snopt, got 'cplex'"),
    ("max_intervals", 3, "must be an integer >= 8, got 3"),
    ("max_remesh", -1, "must be an integer >= 0"),
    ("scales", [1.0, 2.0], "must be 5 positive number(s)"),
    ("coarse_levels", [4, 0], "must be positive integers"),
])
def test_a_bad_planner_option_names_its_field(field, value, words):
    with pytest.raises(OptionError) as e:
        PlannerOptions(**{field: value})
    assert e.value.field == field and words in e.value.problem, e.value
    assert isinstance(e.value, ValueError)  # what plan_trajectory raised before


def test_a_loaded_file_is_checked_too():
    with pytest.raises(OptionError) as e:
        load_planner_options(data="max_intervals: 3\n")
    assert e.value.field == "max_intervals"
    with pytest.raises(OptionError) as e:
        load_planner_options(data="tuning:\n  cold_max_iter: 0\n")
    assert e.value.field == "tuning.cold_max_iter"
    with pytest.raises(OptionError) as e:
        load_simulation_options(data="friction_variation: 3.0\n")
    assert e.value.field == "friction_variation"


def test_options_against_the_scenario_and_the_cli_message(tmp_path, capsys):
    """The headroom and the payload-mass range are checked against the scenario; the CLI
    prints the same problem under the flag's name and exits 2."""
    with pytest.raises(OptionError, match="below half of the narrowest force range") as e:
        PlannerOptions(force_headroom=1e3).check_for(HOIST)
    assert e.value.field == "force_headroom"
    with pytest.raises(OptionError, match="does not contain the scenario's nominal"):
        PlannerOptions(payload_mass=[0.1, 0.2]).check_for(HOIST)
    from drake_crane.cli import main

    out = tmp_path / "p.npz"
    assert main(["plan", "hoist_over", "-o", str(out), "--force-headroom", "1000"]) == 2
    assert f"field '--force-headroom': {e.value.problem}" in capsys.readouterr().err
    assert main(["plan", "hoist_over", "-o", str(out), "--max-iterations", "0"]) == 2
    assert "field '--max-iterations': must be a positive integer, got 0" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("field,value,words", [
    ("friction_variation", 2.0, "must be between 0 and 1.5 (a fraction of the nominal dry friction), got 2.0"),
    ("rest_hold", 0.0, "must be a positive distance in metres, got 0.0"),
    ("payload_mass", -1.0, "must be a positive payload mass in kg, got -1.0"),
    ("feedforward", "guess", "must be one of lift, plan"),
    ("accuracy", 0.0, "must be a positive number"),
    ("seed", -1, "must be a non-negative integer"),
])
def test_a_bad_simulation_option_names_its_field(field, value, words):
    with pytest.raises(OptionError) as e:
        SimulationOptions(**{field: value})
    assert e.value.field == field and words in e.value.problem, e.value


def test_the_cli_defaults_are_the_python_defaults(tmp_path):
    parser = _parser()
    plan = parser.parse_args(["plan", "hoist_over", "-o", str(tmp_path / "p.npz")])
    assert plan_options(plan, HOIST) == PlannerOptions()
    for argv in (["run", "hoist_over"], ["study", "hoist_over"]):
        assert planner_options(parser.parse_args(argv), HOIST) == PlannerOptions()
    sim = parser.parse_args(["simulate", "hoist_over", str(tmp_path / "p.npz"), "-o", str(tmp_path / "s.npz")])
    assert simulation_options(sim) == SimulationOptions()
    assert PlannerOptions().scales == list(DEFAULT_SCALES)
    given = parser.parse_args(["plan", "hoist_over", "-o", "p.npz", "--solver", "ipopt", "--max-iterations", "9",
                               "--force-headroom", "0.5", "--friction-uncertainty", "0.2",
                               "--payload-mass", "0.4:0.6"])
    assert plan_options(given, HOIST) == PlannerOptions(solver="ipopt", ipopt_options={"max_iter": 9},
                                                        force_headroom=0.5, friction_uncertainty=0.2,
                                                        payload_mass=[0.4, 0.6])


def test_keyword_overrides_and_unknown_keywords():
    base = PlannerOptions(friction_uncertainty=0.3)
    assert base.replace(max_remesh=1) == PlannerOptions(friction_uncertainty=0.3, max_remesh=1)
    with pytest.raises(TypeError, match="friction_uncertanty"):
        plan_trajectory(HOIST, "CM", friction_uncertanty=0.3)
    with pytest.raises(TypeError, match="a PlannerOptions"):
        plan_trajectory(HOIST, "CM", 3)  # the seed is a keyword now
    with pytest.raises(TypeError, match="frction_variation"):
        simulate_plan(HOIST, None, frction_variation=0.5)


def test_an_unknown_option_is_a_type_error_naming_it():
    from drake_crane.simulation.options import SimulationOptions
    with pytest.raises(TypeError, match=r"unknown planner option\(s\): bogus \(fields of PlannerOptions\)"):
        PlannerOptions().replace(bogus=1)
    with pytest.raises(TypeError, match=r"unknown simulation option\(s\): bogus \(fields of SimulationOptions\)"):
        SimulationOptions().replace(bogus=1)
    assert PlannerOptions().replace(friction_uncertainty=0.3).friction_uncertainty == 0.3
