"""``drake-crane view STUDY_DIR --worst N``: a study's worst sweep runs, re-simulated from the
study's files, beside its nominal runs.

A tiny real study (hoist_over, 2 sweep runs per model, 4 tuning runs; the session's plans)
is read back through the viewer's reader; the re-simulated runs must reproduce the metrics
the study recorded in ``runs.jsonl``, and the page must show them (commands in the page;
pixels in headless Chromium).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import meshcat_html as mh
from drake_crane import cli
from drake_crane.errors import UserInputError
from drake_crane.scenario import load_scenario
from drake_crane.simulation.options import SETTLE
from drake_crane.study import MODELS, study_scenario
from drake_crane.study import files as study_files, worst_runs
from test_visualization_browser import CHROMIUM, blobs, colour_masks, screenshot


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory, planned):
    """A real study folder: tuned gains, nominal runs, 2 x 3 sweep runs (variation 2 % and 150 %)."""
    scenario = load_scenario("hoist_over")
    out = tmp_path_factory.mktemp("study") / "hoist_over"
    study_scenario(scenario, out, runs=2, seed=3, jobs=1, tuning_evaluations=4,
                   plans={m: planned("hoist_over", m) for m in MODELS}, progress=lambda m: None)
    return out


def _rows(folder):
    return [json.loads(line) for line in (folder / "runs.jsonl").read_text().splitlines()]


def test_worst_runs_reproduce_their_recorded_metrics(tiny_study):
    rows = _rows(tiny_study)
    study = study_files.read_study(tiny_study.parent)  # the top folder of a one-scenario study
    assert study.folder == tiny_study.resolve() and len(study.runs) == len(rows) == 6
    assert study.gains_file == tiny_study.resolve() / "gains.json"
    worst = worst_runs.resimulate_worst(study, 3)
    # Collisions first, then the largest tracking error; no run left out is worse.
    key = [(not w.row["collision"], -w.row["max_tracking_error"]) for w in worst]
    assert key == sorted(key)
    chosen = {(w.row["model"], w.row["run"]) for w in worst}
    for r in rows:
        if (r["model"], r["run"]) not in chosen:
            assert (not r["collision"], -r["max_tracking_error"]) >= key[-1]
    for w in worst:
        recorded = next(r for r in rows if (r["model"], r["run"]) == (w.row["model"], w.row["run"]))
        m = w.simulation.metrics
        # The re-run's own metrics are the recorded ones (independent of the comparison code).
        assert m["tracking"]["max"] == pytest.approx(recorded["max_tracking_error"], rel=1e-9, abs=1e-12)
        assert m["tracking"]["rms"] == pytest.approx(recorded["rms_tracking_error"], rel=1e-9, abs=1e-12)
        assert bool(m["collisions"]["any"]) == recorded["collision"]
        assert m["collisions"]["payload"]["samples"] == recorded["payload_collision_samples"]
        assert (m["stop_time"]["crane"] is None) == (recorded["stop_time"] is None)
        assert w.differences == []


def test_a_changed_record_is_reported(tiny_study, tmp_path, capsys):
    """The comparison can fail: a runs.jsonl edited by hand is flagged field by field."""
    copy = tmp_path / "study"
    shutil.copytree(tiny_study, copy)
    rows = _rows(copy)
    worst = worst_runs.rank_worst(rows, 1)[0]
    worst["rms_tracking_error"] *= 1.01
    (copy / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert cli.main(["view", str(copy), "--worst", "1", "--html", str(tmp_path / "w.html")]) == 0
    captured = capsys.readouterr()
    assert "DIFFERS from runs.jsonl" in captured.out
    assert "warning" in captured.err and "rms_tracking_error" in captured.err
    assert "max_tracking_error" not in captured.err


def test_view_study_writes_the_page(tiny_study, tmp_path, capsys):
    out = tmp_path / "worst.html"
    assert cli.main(["view", str(tiny_study), "--worst", "2", "--html", str(out)]) == 0
    printed = capsys.readouterr()
    assert printed.out.count("re-simulated: as in runs.jsonl") == 2
    assert "http" not in printed.out + printed.err
    worst = worst_runs.rank_worst(_rows(tiny_study), 2)
    msgs = mh.messages(out)
    sent = mh.object_paths(msgs)
    folders = {p.split("/")[2] for p in sent if p.startswith("/sim/")}
    expected = {f"nominal_{m}" for m in MODELS} | {f"worst{k + 1}_{r['model']}_run{r['run']}"
                                                   for k, r in enumerate(worst)}
    assert folders == expected
    for k, r in enumerate(worst):  # each worst run: its title, its conditions, its model's plan
        root = f"/sim/worst{k + 1}_{r['model']}_run{r['run']}"
        assert {f"{root}/title", f"{root}/subtitle", f"{root}/subtitle_2", f"{root}/plan/path"} <= sent
        line = f"#{k + 1} {r['model']}, variation {100 * r['variation']:.0f} %, seed {r['seed']}"
        assert line in printed.out
        if r["collision"]:
            assert any(p.startswith(f"{root}/collisions/") for p in sent)
    # The animation replays the re-simulated runs to the end of the longest (its plan's T and
    # the settling window after it; a run that never comes to rest has no stop time).
    study = study_files.read_study(tiny_study.parent)
    ends = [study.plans[r["model"]].duration + SETTLE for r in worst]
    assert mh.animation_duration(msgs) >= max(ends) - 0.05


@pytest.mark.parametrize("case, message", [
    ("no_runs", "runs.jsonl"),
    ("bad_json", "runs.jsonl:2"),
    ("bad_field", "field 'max_tracking_error'"),
    ("worst_0", "--worst"),
    ("two_scenarios", "several scenarios"),
])
def test_bad_study_folders_exit_2(tiny_study, tmp_path, capsys, case, message):
    folder = tmp_path / "study" / "hoist_over"
    shutil.copytree(tiny_study, folder)
    runs = folder / "runs.jsonl"
    lines = runs.read_text().splitlines()
    extra = []
    if case == "no_runs":
        runs.unlink()
        target = folder
    elif case == "bad_json":
        runs.write_text("\n".join([lines[0], lines[1][:40]] + lines[2:]) + "\n")
        target = folder
    elif case == "bad_field":
        row = json.loads(lines[3])
        row["max_tracking_error"] = "large"
        runs.write_text("\n".join(lines[:3] + [json.dumps(row)] + lines[4:]) + "\n")
        target = folder
    elif case == "worst_0":
        target, extra = folder, ["--worst", "0"]
    else:
        shutil.copytree(folder, folder.parent / "three_obstacles")
        target = folder.parent
    out = tmp_path / "page.html"
    assert cli.main(["view", str(target), *extra, "--html", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_runs_listed_in_the_study_top_folder(tiny_study, tmp_path):
    """The other layout: one runs.jsonl in the study's top folder, each row naming its plan
    file; a scenario's or a variant's folder is found from below and from above."""
    top = tmp_path / "study"
    shutil.copytree(tiny_study, top / "hoist_over" / "base")
    shutil.copytree(tiny_study, top / "hoist_over" / "force_scale_2")
    rows = []
    for variant in ("base", "force_scale_2"):
        folder = top / "hoist_over" / variant
        (folder / "runs.jsonl").unlink()
        rows += [dict(r, variant=variant, plan=f"hoist_over/{variant}/plan_{r['model']}.npz") for r in _rows(tiny_study)]
    (top / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    for given in (top / "hoist_over" / "force_scale_2", top / "hoist_over" / "force_scale_2" / "."):
        study = study_files.read_study(given)
        assert study.folder == (top / "hoist_over" / "force_scale_2").resolve()
        assert [r["variant"] for r in study.runs] == ["force_scale_2"] * 6
        assert study.runs_file == (top / "runs.jsonl").resolve()
    with pytest.raises(UserInputError, match="several scenarios or variants .*base, .*force_scale_2"):
        study_files.read_study(top / "hoist_over")


def test_worst_needs_a_study_folder(tiny_study, tmp_path, capsys):
    out = tmp_path / "page.html"
    assert cli.main(["view", str(tiny_study / "plan_CM.npz"), "--worst", "2", "--html", str(out)]) == 2
    assert "--worst" in capsys.readouterr().err and not out.exists()


def test_view_study_serves(tiny_study, monkeypatch, capsys):
    """Without --html: the same page, served; the URL is printed."""
    from drake_crane import visualization as viz

    def stop():
        raise KeyboardInterrupt

    monkeypatch.setattr(viz.serve, "_wait_forever", stop)
    assert cli.main(["view", str(tiny_study), "--worst", "1"]) == 0
    out = capsys.readouterr().out
    assert "http://localhost:" in out and "nominal_CM" in out and "worst1_" in out


def test_ranking_puts_collisions_first_then_the_largest_error():
    rows = [dict(model="CM", run=0, collision=False, max_tracking_error=0.3),
            dict(model="SM", run=0, collision=False, max_tracking_error=float("nan")),  # diverged
            dict(model="NFM", run=0, collision=True, max_tracking_error=0.01),
            dict(model="CM", run=1, collision=True, max_tracking_error=0.02),
            dict(model="SM", run=1, collision=False, max_tracking_error=0.1)]
    ranked = [(r["model"], r["run"]) for r in worst_runs.rank_worst(rows, 4)]
    assert ranked == [("CM", 1), ("NFM", 0), ("SM", 0), ("CM", 0)]


@pytest.mark.browser
def test_worst_runs_page_renders(tiny_study, tmp_path):
    """Headless Chromium shows the grid: the nominal CM, SM and NFM runs on top, the worst
    runs below, each payload in its model's colour (at t = 0: nothing collides yet), and a
    colliding worst run's box red at a moment of its collision."""
    if CHROMIUM is None:
        pytest.skip("headless Chromium not found: install the Debian package with "
                    "'apt-get install -y chromium' (or set DRAKE_CRANE_CHROMIUM)")
    from drake_crane.visualization import replay_panels, sampled_collision_intervals, write_html

    study = study_files.read_study(tiny_study)
    worst = worst_runs.resimulate_worst(study, 3)
    panels = worst_runs.study_panels(study, worst)
    hit = next((w for w in worst if w.row["collision"]), None)
    assert hit is not None, "the tiny study has no colliding run to show"
    (t0, t1), *_ = [iv for box in study.scenario.obstacles
                    for iv in sampled_collision_intervals(hit.simulation, box)]
    pictures = {}
    for name, t in (("start", 0.0), ("collision", 0.5 * (t0 + t1))):
        # No text: the titles are in the models' colours and would pass the colour checks alone.
        html = write_html(tmp_path / f"worst_{name}.html", lambda m: replay_panels(
            m, study.scenario, panels, columns=3, autoplay=False, show_time=t, labels=False))
        pictures[name] = screenshot(html, tmp_path / f"worst_{name}.png")
    rgb = pictures["start"]
    assert rgb.std() > 0.05, "the page is blank"
    masks = colour_masks(rgb)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    masks["payload_nfm"] = (r > 0.45) & (g > 0.75 * r) & (g < 1.15 * r) & (b < 0.35 * r)
    half = rgb.shape[0] // 2  # the nominal row above, the worst runs below
    shown = {w.row["model"] for w in worst}
    for model in MODELS:
        mask = masks[f"payload_{model.lower()}"]
        assert blobs(mask[:half], 4) > 10, f"no {model} payload in the nominal row"
        found = blobs(mask[half:], 4) > 10
        assert found == (model in shown), f"{model} payload {'in' if found else 'missing from'} the worst row"
    assert blobs(masks["obstacle"][:half], 20) > 1000 and blobs(masks["obstacle"][half:], 20) > 1000
    assert np.count_nonzero(masks["plan"]) > 100, "no green plan ghosts in the picture"
    assert blobs(masks["collision"], 10) == 0, "a box is red before anything moved"
    red = colour_masks(pictures["collision"])["collision"]
    assert blobs(red[half:], 10) > 1000, "the colliding worst run's box is not red during its collision"
