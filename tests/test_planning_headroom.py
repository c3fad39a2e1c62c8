"""Force headroom (``--force-headroom N``): plans that leave control authority to the PI.

A real solve on a small open-floor task (planner dt 20 ms, a few seconds): the dense
re-check's force slack is at least the headroom on every axis, the plan is slower than the
time-optimal one, the plan file records the headroom, and bad values are refused.
"""

from __future__ import annotations

import pytest

from drake_crane.cli import main
from drake_crane.files import load_plan
from drake_crane.planning import plan_trajectory
from drake_crane.scenario import scenario_from_text
from test_reliability_cli import OPEN_FLOOR

SCENARIO = scenario_from_text(OPEN_FLOOR)
FORCES = ("force_x", "force_y", "force_hoist")


@pytest.fixture(scope="module")
def optimal():
    result = plan_trajectory(SCENARIO, "CM", seed=0, progress=None)
    assert result.success, result.summary()
    return result


def test_headroom_is_kept_on_the_dense_grid_and_costs_time(optimal, tmp_path, capsys):
    out = tmp_path / "plan.npz"
    assert main(["plan", str(_write(tmp_path)), "--model", "CM", "-o", str(out), "--quiet",
                 "--force-headroom", "0.5"]) == 0
    plan = load_plan(out)
    assert float(plan.extras["force_headroom"]) == 0.5
    report = _recheck(plan)
    for name in FORCES:  # exact friction sign, 10 samples per interval, both knot sides
        assert -report.worst(name).violation >= 0.5 - 1e-3, report.worst(name).line()
    # The time-optimal plan uses the force range (some axis within 10 mN of a limit);
    # the headroom costs time.
    assert min(-optimal.recheck.worst(name).violation for name in FORCES) < 0.01
    assert plan.duration > optimal.T * 1.02


def test_headroom_bad_values_exit_2(tmp_path, capsys):
    path = _write(tmp_path)
    for value in ("-0.1", "nan", "2.75"):  # the hoist range is 5.5 N wide: 2.75 N leaves nothing
        code = main(["plan", str(path), "-o", str(tmp_path / "p.npz"), "--force-headroom", value])
        err = capsys.readouterr().err
        assert code == 2 and "--force-headroom" in err and "2.75 N" in err, err
    assert not (tmp_path / "p.npz").exists()
    for command in (["study", str(path), "-o", str(tmp_path / "s")], ["run", str(path), "-o", str(tmp_path / "r")]):
        assert main(command + ["--force-headroom", "-1"]) == 2  # refused before any planning
        assert "--force-headroom" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["open_floor.yaml"]
    with pytest.raises(ValueError, match="force_headroom"):
        plan_trajectory(SCENARIO, "CM", force_headroom=float("inf"))


def _write(tmp_path):
    path = tmp_path / "open_floor.yaml"
    path.write_text(OPEN_FLOOR)
    return path


def _recheck(plan):
    from drake_crane.planning.recheck import recheck
    return recheck(SCENARIO, plan.model, plan.t, plan.flat, plan.snap)
