"""A retimed run's set-up in one place (``SimulationOptions.resolved``, the optional attributes
of the ``Replan`` protocol): a replanner that may lengthen the move (``longest_extension``)
gets that much more settling time and one that ``wants_sway_damping`` the damper, unless
the caller set ``settle`` or ``sway_damping`` (0: off); a run without a replanner keeps the
defaults. The Python call ``simulate_plan(..., replan=Retimer(...), replan_hz=10)`` is the
run ``simulate --retime 10`` makes, and explicit options win there too."""

from __future__ import annotations

import numpy as np
import pytest

from crane_test_data import make_plan
from drake_crane.errors import OptionError
from drake_crane.planning.retimer import Retimer
from drake_crane.scenario import load_scenario
from drake_crane.simulation.closed_loop import build_closed_loop
from drake_crane.simulation.options import SETTLE, SimulationOptions
from drake_crane.simulation.sway_damping import RETIME_GAIN

SCENARIO = load_scenario("hoist_over")


def _keep_plan(state, t):
    """A replan callable with none of the optional attributes: keeps the plan in effect."""
    return None


@pytest.fixture(scope="module")
def retimer():
    return Retimer(SCENARIO, make_plan(SCENARIO, duration=2.5, dt=0.02, lift=0.3))


def test_unset_options_take_the_replanners_set_up(retimer):
    assert retimer.longest_extension > 0.0 and retimer.wants_sway_damping
    plain = SimulationOptions()
    assert plain.settle is None and plain.sway_damping is None
    for replan in (None, _keep_plan):  # no replanner, or one that sets nothing up: the defaults
        resolved = plain.resolved(replan)
        assert resolved.settle == SETTLE and resolved.sway_damping is None
    resolved = plain.resolved(retimer)
    assert resolved.settle == SETTLE + retimer.longest_extension and resolved.sway_damping == RETIME_GAIN
    assert resolved.resolved(retimer) == resolved  # resolving twice changes nothing


def test_options_the_caller_set_win(retimer):
    mine = SimulationOptions(settle=0.5, sway_damping=0.05).resolved(retimer)
    assert (mine.settle, mine.sway_damping) == (0.5, 0.05)
    off = SimulationOptions(sway_damping=0.0).resolved(retimer)
    assert off.sway_damping == 0.0 and off.settle == SETTLE + retimer.longest_extension
    with pytest.raises(OptionError, match="settle"):
        SimulationOptions(settle=-1.0)


def test_the_diagram_of_a_retimed_run_has_the_damper_unless_turned_off(retimer):
    plan = retimer.base
    loop = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=10.0), replan=retimer)
    assert loop.sway_damping is not None and loop.sway_damping.gain == RETIME_GAIN
    off = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=10.0, sway_damping=0.0),
                            replan=retimer)
    assert off.sway_damping is None
    other = build_closed_loop(SCENARIO, plan, options=SimulationOptions(replan_hz=10.0), replan=_keep_plan)
    assert other.sway_damping is None


def test_the_python_call_makes_the_commands_retimed_run(planned, tmp_path):
    """hoist_over, the CM plan, the dry friction off by up to 50 % (seed 30): the retimer slows
    the move down. ``simulate_plan(..., replan=Retimer(...), replan_hz=10)`` gives the run of
    ``simulate --retime 10``: the same settling time and damper, the same collisions,
    clearance and states; an explicit ``settle`` and ``sway_damping=0`` are honoured."""
    from drake_crane.cli import main
    from drake_crane.files import load_simulation, save_plan
    from drake_crane.simulation import simulate_plan

    plan = planned("hoist_over", "CM")
    path, out = tmp_path / "plan.npz", tmp_path / "sim.npz"
    save_plan(path, plan)
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--retime", "10",
                 "--friction-variation", "0.5", "--seed", "30"]) == 0
    command = load_simulation(out)
    retimer = Retimer(SCENARIO, plan)
    sim = simulate_plan(SCENARIO, plan, replan=retimer, replan_hz=10.0, friction_variation=0.5, seed=30)
    assert sim.metrics["replan"]["switches"] >= 1  # retimed plans took effect
    assert float(sim.extras["settle"]) == float(command.extras["settle"]) == SETTLE + retimer.longest_extension
    assert float(sim.extras["sway_damping"]) == float(command.extras["sway_damping"]) == RETIME_GAIN
    assert sim.metrics["collisions"] == command.metrics["collisions"]
    assert sim.metrics["plan_duration"] == command.metrics["plan_duration"]
    assert sim.t.shape == command.t.shape
    np.testing.assert_allclose(sim.t, command.t, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(sim.states, command.states, rtol=0.0, atol=1e-12)

    short = simulate_plan(SCENARIO, plan, replan=Retimer(SCENARIO, plan), replan_hz=10.0, friction_variation=0.5,
                          seed=30, settle=0.5, sway_damping=0.0)
    assert float(short.extras["settle"]) == 0.5 and "sway_damping" not in short.extras
    assert "sway_damping" not in short.metrics["controller"]
    assert short.t[-1] == pytest.approx(short.metrics["plan_duration"] + 0.5, abs=1e-9)
