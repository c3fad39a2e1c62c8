"""``study --retime HZ`` (``study_scenario(..., retime_hz=...)``): every sweep run is simulated
again with path-velocity retiming, from the same plan, friction draw and seed; the runs
without it are those of a study without ``--retime``; the report sets both side by side under
"retiming", with the retimer's own counts."""

from __future__ import annotations

import json

import pytest

from drake_crane.cli import main
from drake_crane.errors import OptionError
from drake_crane.models import MODELS
from drake_crane.scenario import load_scenario
from drake_crane.study.files import loop_of
from drake_crane.study.replanning import replan_section, replan_summary
from drake_crane.study.runner import run_key, sweep_loop


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_a_bad_retime_rate_exits_2_before_anything(tmp_path, capsys, value, no_planning):
    rc = main(["study", "hoist_over", "--runs", "1", "-o", str(tmp_path / "out"), "--retime", value])
    err = capsys.readouterr().err
    assert rc == 2 and "--retime" in err and "positive rate" in err, err
    assert not (tmp_path / "out").exists()


def test_retime_with_replan_exits_2_before_anything(tmp_path, capsys, no_planning):
    rc = main(["study", "hoist_over", "--runs", "1", "-o", str(tmp_path / "out"), "--retime", "10",
               "--replan", "10"])
    err = capsys.readouterr().err
    assert rc == 2 and "--retime" in err and "--replan" in err and "not both" in err, err
    assert not (tmp_path / "out").exists()


def test_the_python_api_checks_the_retime_rate_and_refuses_both_loops():
    assert sweep_loop(None, None) == (None, "replan")
    assert sweep_loop(4, None) == (4.0, "replan")
    assert sweep_loop(None, 4) == (4.0, "retime")
    with pytest.raises(OptionError, match="positive rate") as bad:
        sweep_loop(None, 0.0)
    assert bad.value.field == "retime_hz"
    with pytest.raises(OptionError, match="not both"):
        sweep_loop(10.0, 10.0)


def test_the_command_records_retime_hz_in_the_settings():
    from argparse import Namespace

    from drake_crane.commands.study import settings_from_args
    from drake_crane.planning.options import PlannerOptions

    args = Namespace(tuning_evaluations=5, seed=0)
    retimed = settings_from_args(args, 2, PlannerOptions(), retime_hz=10)
    assert (retimed.replan_hz, retimed.loop) == (10.0, "retime")
    assert retimed.to_dict()["retime_hz"] == 10.0 and "replan_hz" not in retimed.to_dict()
    assert "retime_hz" not in settings_from_args(args, 2, PlannerOptions(), replan_hz=10).to_dict()
    assert "retime_hz" not in settings_from_args(args, 2, PlannerOptions()).to_dict()


def test_a_plain_a_replanned_and_a_retimed_run_are_three_keys():
    """The same run of the PI alone, replanning and retimed at the same rate are three rows of
    ``runs.jsonl``; a replanning row as ``study --replan`` writes it (no ``loop``) keeps its key."""
    base = {"scenario": "s", "variant": "base", "model": "CM", "run": 0}
    plain, replanned, retimed = base, {**base, "replan_hz": 4.0}, {**base, "loop": "retime", "replan_hz": 4.0}
    assert [loop_of(r) for r in (plain, replanned, retimed)] == [None, "replan", "retime"]
    assert len({run_key(r) for r in (plain, replanned, retimed)}) == 3
    assert run_key(replanned) == run_key({**replanned, "loop": "replan"})


def _row(model, run, variation, collision, stop, **more):
    return {"model": model, "run": run, "variation": variation, "collision": collision, "stop_time": stop,
            "rest_state": "at rest" if stop is not None else "creeping", **more}


def test_the_side_by_side_of_retimed_runs_counts_the_retimers_calls():
    plain = [_row("SM", 0, 0.2, False, 3.0), _row("SM", 1, 1.4, True, None)]
    twins = [_row("SM", i, v, c, s, loop="retime", replan_hz=10.0, replan_count=n, replan_solve_time_median=m,
                  replan_solve_time_p99=p, replan_switches=k, retime_holds=h, retime_stopped=st)
             for i, v, c, s, n, m, p, k, h, st in ((0, 0.2, False, 3.2, 32, 0.002, 0.004, 1, 0, False),
                                                   (1, 1.4, False, 9.5, 95, 0.004, 0.011, 7, 3, True))]
    summary = replan_summary(plain, twins)
    s = summary["SM"]
    assert "replan" not in s and (s["without"]["collisions"], s["with"]["collisions"]) == (1, 0)
    r = s["retime"]
    assert (r["hz"], r["count"], r["switches"], r["holds"], r["stopped"]) == (10.0, 127, 8, 3, 1)
    assert r["calls_per_run"] == pytest.approx(63.5)
    assert r["solve_time_median"] == pytest.approx(0.003) and r["solve_time_p99"] == 0.011
    lines = "\n".join(replan_section(summary, "fig_retiming.png"))
    assert "### With and without retiming (10 Hz)" in lines and "replanning" not in lines
    assert "| SM | 2 | 50% -> 0% /" in lines and "| 64 | 8 | 3 | 1 | 3.0 / 11.0 |" in lines
    assert "![with and without retiming](fig_retiming.png)" in lines


@pytest.mark.slow
def test_a_study_with_retiming_adds_twins_and_keeps_the_runs_without(tmp_path, planned):
    """A real two-run study of hoist_over at 10 Hz on Dask: each model's runs come twice, with
    the same variation and seed, the twins carry the retimer's fields; the runs without
    retiming are those of the same study without it (but for the wall time); report,
    summary.json, study.json and the figure say retiming."""
    from crane_test_data import paired_studies, without_wall_time

    plans = {m: planned("hoist_over", m) for m in MODELS}
    plain, both = paired_studies(tmp_path, load_scenario("hoist_over"), plans, retime_hz=10.0)
    assert plain.replan_records == [] and len(both.replan_records) == len(both.records) == 2 * len(MODELS)
    assert without_wall_time(both.records) == without_wall_time(plain.records)
    for twin in both.replan_records:
        mine = next(r for r in both.records if (r["model"], r["run"]) == (twin["model"], twin["run"]))
        assert (twin["variation"], twin["seed"]) == (mine["variation"], mine["seed"])
        assert twin["loop"] == "retime" and twin["replan_hz"] == 10.0 and twin["replan_count"] > 0
        assert 0 <= twin["replan_switches"] <= twin["replan_count"] and twin["retime_holds"] >= 0
        assert isinstance(twin["retime_stopped"], bool)
        assert twin["replan_solve_time_median"] <= twin["replan_solve_time_p99"]
        # The retimer is called over the whole base plan at 10 Hz: at least one call per period of it.
        assert twin["replan_count"] >= int(plans[twin["model"]].duration * 10.0)
    report = (tmp_path / "both" / "report.md").read_text()
    assert "### With and without retiming (10 Hz)" in report and "fig_retiming.png" in report
    assert "replanning" not in report.split("### With and without retiming")[1].split("###")[0]
    assert (tmp_path / "both" / "fig_retiming.png").is_file()
    assert not (tmp_path / "both" / "fig_replanning.png").exists()
    assert "With and without" not in (tmp_path / "plain" / "report.md").read_text()
    summary = json.loads((tmp_path / "both" / "summary.json").read_text())
    entry = next(iter(summary["scenarios"].values()))
    assert "replanning" not in entry and set(entry["retiming"]) == set(MODELS)
    assert entry["retiming"]["CM"]["with"]["runs"] == 2
    assert entry["retiming"]["CM"]["retime"]["count"] == sum(
        r["replan_count"] for r in both.replan_records if r["model"] == "CM")
    rows = [json.loads(line) for line in (tmp_path / "both" / "runs.jsonl").read_text().splitlines()]
    assert sum(r.get("loop") == "retime" for r in rows) == len(both.replan_records) == len(rows) // 2
    settings = json.loads((tmp_path / "both" / "study.json").read_text())["settings"]
    assert settings["retime_hz"] == 10.0 and "replan_hz" not in settings
