"""``study --replan HZ`` (``study_scenario(..., replan_hz=...)``): every sweep run is simulated
again with replanning, from the same plan, friction draw and seed; the runs without it are
those of a study without ``--replan``; the report sets both side by side."""

from __future__ import annotations

import json

import pytest

from drake_crane.cli import main
from drake_crane.models import MODELS
from drake_crane.scenario import load_scenario
from drake_crane.study.replanning import replan_section, replan_summary


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_a_bad_replan_rate_exits_2_before_anything(tmp_path, capsys, value, no_planning):
    rc = main(["study", "hoist_over", "--runs", "1", "-o", str(tmp_path / "out"), "--replan", value])
    err = capsys.readouterr().err
    assert rc == 2 and "--replan" in err and "positive rate" in err, err
    assert not (tmp_path / "out").exists()


def _row(model, run, variation, collision, stop, **more):
    return {"model": model, "run": run, "variation": variation, "collision": collision, "stop_time": stop,
            "rest_state": "at rest" if stop is not None else "creeping", **more}


def test_the_side_by_side_pairs_each_run_with_its_replanned_twin():
    plain = [_row("CM", 0, 0.2, False, 3.0), _row("CM", 1, 1.2, True, None, goal_error=0.0004),
             _row("CM", 2, 1.4, True, 4.0)]
    twins = [_row("CM", i, v, c, s, replan_hz=10.0, replan_budget=0.1, replan_count=n, replan_solve_time_median=m,
                  replan_solve_time_p99=p, replan_misses=k, replan_failures=f, replan_switches=n - f)
             for i, v, c, s, n, m, p, k, f in ((0, 0.2, False, 3.1, 30, 0.05, 0.09, 0, 1),
                                               (1, 1.2, False, 3.5, 35, 0.07, 0.30, 4, 2))]  # the third run has no twin
    summary = replan_summary(plain, twins)
    assert set(summary) == {"CM"}
    s = summary["CM"]
    assert s["without"]["runs"] == s["with"]["runs"] == 2  # the runs that have both
    assert (s["without"]["collisions"], s["with"]["collisions"]) == (1, 0)
    assert s["without"]["collision_rate_high"] == 1.0 and s["with"]["collision_rate_high"] == 0.0
    assert (s["without"]["not_stopped"], s["with"]["not_stopped"]) == (1, 0)
    # The second run never stops without replanning but ends 0.4 mm from the goal: it ends at the goal.
    assert (s["without"]["at_rest"], s["without"]["at_goal"]) == (1, 2)
    assert s["split"] == 0.3
    assert s["with"]["median_stop_time"] == pytest.approx(3.3)
    r = s["replan"]
    assert (r["count"], r["misses"], r["failures"], r["switches"]) == (65, 4, 3, 62)
    assert r["solve_time_median"] == pytest.approx(0.06) and r["solve_time_p99"] == 0.30
    lines = "\n".join(replan_section(summary, "fig_replanning.png"))
    assert "| CM | 2 | 50% -> 0% /" in lines and "4 / 3 of 65" in lines and "fig_replanning.png" in lines
    assert "<=30% / >30%" in lines and "| 1 -> 2 | 2 -> 2 | 1 -> 0 |" in lines
    assert replan_section({}) == []


def test_the_side_by_side_counts_the_runs_held_at_a_force_limit():
    """Rows name the axes held at the end (empty: none); rows from before the field leave the
    count unknown ("-")."""
    plain = [_row("CM", 0, 1.2, False, 3.0, force_limited="x"), _row("CM", 1, 1.4, False, 3.0, force_limited="x+y")]
    twins = [_row("CM", i, v, False, 3.0, force_limited=held, replan_hz=10.0, replan_budget=0.1, replan_count=1,
                  replan_solve_time_median=0.1, replan_solve_time_p99=0.1, replan_misses=0, replan_failures=0,
                  replan_switches=1) for i, v, held in ((0, 1.2, ""), (1, 1.4, "x"))]
    s = replan_summary(plain, twins)["CM"]
    assert (s["without"]["force_limited"], s["with"]["force_limited"]) == (2, 1)
    assert "runs held at a force limit" in "\n".join(replan_section({"CM": s}))
    assert "| 0 -> 0 | 2 -> 1 |" in "\n".join(replan_section({"CM": s}))
    old = replan_summary([{k: v for k, v in r.items() if k != "force_limited"} for r in plain], twins)
    assert old["CM"]["without"]["force_limited"] is None and "| - -> 1 |" in "\n".join(replan_section(old))


@pytest.mark.slow
def test_a_study_with_replanning_adds_twins_and_keeps_the_runs_without(tmp_path, planned):
    """A real two-run study of hoist_over at 4 Hz on Dask: each model's runs come twice, with the
    same variation and seed, the twins carry the replan fields; the runs without replanning are
    those of the same study without it (but for the wall time); the report and summary.json hold
    the side-by-side table and the figure."""
    from crane_test_data import paired_studies, without_wall_time

    plans = {m: planned("hoist_over", m) for m in MODELS}
    plain, both = paired_studies(tmp_path, load_scenario("hoist_over"), plans, replan_hz=4.0)
    assert plain.replan_records == [] and len(both.replan_records) == len(both.records) == 2 * len(MODELS)
    assert without_wall_time(both.records) == without_wall_time(plain.records)
    for twin in both.replan_records:
        mine = next(r for r in both.records if (r["model"], r["run"]) == (twin["model"], twin["run"]))
        assert (twin["variation"], twin["seed"]) == (mine["variation"], mine["seed"])
        assert twin["replan_hz"] == 4.0 and twin["replan_count"] > 0
        assert twin["replan_failures"] <= twin["replan_count"]
        assert twin["replan_solve_time_median"] <= twin["replan_solve_time_p99"]
    report = (tmp_path / "both" / "report.md").read_text()
    assert "### With and without replanning (4 Hz)" in report and "fig_replanning.png" in report
    assert (tmp_path / "both" / "fig_replanning.png").is_file()
    assert "With and without replanning" not in (tmp_path / "plain" / "report.md").read_text()
    summary = json.loads((tmp_path / "both" / "summary.json").read_text())
    entry = next(iter(summary["scenarios"].values()))["replanning"]
    assert set(entry) == set(MODELS) and entry["CM"]["with"]["runs"] == 2
    rows = json.loads((tmp_path / "both" / "runs.json").read_text())
    assert sum("replan_hz" in r for r in rows) == len(both.replan_records)
    assert json.loads((tmp_path / "both" / "study.json").read_text())["settings"]["replan_hz"] == 4.0
