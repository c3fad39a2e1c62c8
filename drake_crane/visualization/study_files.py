"""Reading a study folder for the viewer: the sweep runs of one set of plans.

``drake-crane study`` writes, per scenario (and per variant of it, with ``--vary``), one
*run folder* holding ``plan_<MODEL>.npz`` (each carries the scenario text),
``sim_<MODEL>.npz`` (the nominal runs), ``gains.json`` (the tuned PI gains; absent when
the study did not tune: then the default gains were used) and, when written, the
variant's ``scenario.yaml`` (the simulated crane). ``runs.jsonl`` holds one JSON object per
finished sweep run (``model``, ``run``, ``variation``, ``seed``, ``collision``,
``max_tracking_error`` [m] and the other metrics); it sits in the run folder itself, or in
the study's top folder with each row naming its plan file (``plan``, relative to that
folder). Either way each row belongs to the run folder of its plans.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserInputError
from ..io import Plan, Simulation, load_plan, load_simulation
from ..scenario import Scenario, load_scenario, scenario_from_text
from ..simulation.controller import PIGains

RUNS_FILE = "runs.jsonl"
GAINS_FILE = "gains.json"
SCENARIO_FILE = "scenario.yaml"
MODEL_ORDER = ("CM", "SM", "NFM")  # the paper's order; other plan names follow by name


@dataclass
class StudyFiles:
    """The sweep runs of one run folder, with what re-simulating them needs."""

    folder: Path  # the run folder
    runs_file: Path  # the runs.jsonl they were read from
    scenario: Scenario  # the simulated scenario
    plans: dict[str, Plan]  # by model
    nominal: dict[str, Simulation]  # by model
    gains: PIGains
    gains_file: Path | None  # None: the default gains
    runs: list[dict]  # its rows of runs.jsonl, in file order


def _require(row: dict, key: str, kind, where: str, finite: bool = True):
    value = row.get(key)
    ok = (isinstance(value, bool) if kind is bool else
          isinstance(value, int) and not isinstance(value, bool) if kind is int else
          isinstance(value, (int, float)) and not isinstance(value, bool) and (math.isfinite(value) or not finite)
          if kind is float else isinstance(value, kind))
    if not ok:
        raise UserInputError(f"must be a {kind.__name__}, got {value!r}", field=key, source=where)
    return value


def read_runs(path: str | Path) -> list[dict]:
    """The sweep runs of a ``runs.jsonl``, each checked for the fields the viewer needs."""
    path = Path(path)
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            raise UserInputError(f"not a JSON object ({e.msg})", source=where) from None
        if not isinstance(row, dict):
            raise UserInputError("not a JSON object", source=where)
        _require(row, "model", str, where)
        _require(row, "run", int, where)
        _require(row, "seed", int, where)
        _require(row, "variation", float, where)
        _require(row, "collision", bool, where)
        _require(row, "max_tracking_error", float, where, finite=False)  # NaN: a diverged run
        if "plan" in row:
            _require(row, "plan", str, where)
        row["_where"] = where
        rows.append(row)
    return rows


def _runs_files(path: Path) -> list[Path]:
    """The runs.jsonl files that may hold runs of ``path``: its own, its parents' (a study's
    top folder) and its sub-folders' (one per scenario)."""
    near = [path / RUNS_FILE, path.parent / RUNS_FILE, path.parent.parent / RUNS_FILE]
    found = [p for p in near if p.is_file()] + sorted(path.glob(f"*/{RUNS_FILE}"))
    return list(dict.fromkeys(p.resolve() for p in found))


def run_folders(path: str | Path) -> dict[Path, tuple[Path, list[dict]]]:
    """The run folders at or under ``path`` that have sweep runs: folder -> (runs file, rows)."""
    path = Path(path).resolve()
    groups: dict[Path, tuple[Path, list[dict]]] = {}
    for runs_file in _runs_files(path):
        for row in read_runs(runs_file):
            folder = (runs_file.parent / row["plan"]).parent.resolve() if "plan" in row else runs_file.parent
            if folder == path or path in folder.parents:
                groups.setdefault(folder, (runs_file, []))[1].append(row)
    return groups


def read_study(path: str | Path) -> StudyFiles:
    """The sweep runs of the one run folder at or under ``path``, with its plans, nominal
    runs, gains and scenario; a folder holding several (scenarios or variants) is an error
    that names them."""
    given = Path(path)
    if not given.is_dir():
        raise UserInputError("no such study folder", source=str(given))
    groups = run_folders(given)
    if not groups:
        raise UserInputError(f"not a study folder: no sweep runs ({RUNS_FILE}) for it, in it or in a "
                             "sub-folder (made by 'drake-crane study' with --runs > 0)", source=str(given))
    if len(groups) > 1:
        names = ", ".join(str(f.relative_to(given.resolve())) for f in sorted(groups))
        raise UserInputError(f"holds the runs of several scenarios or variants ({names}): give one of "
                             "those folders", source=str(given))
    (folder, (runs_file, runs)), = groups.items()
    order = {m: k for k, m in enumerate(MODEL_ORDER)}
    plan_files = sorted(folder.glob("plan_*.npz"),
                        key=lambda f: (order.get(f.stem.removeprefix("plan_"), len(order)), f.name))
    if not plan_files:
        raise UserInputError("no plan files (plan_<MODEL>.npz) in the study folder", source=str(folder))
    plans = {f.stem.removeprefix("plan_"): load_plan(f) for f in plan_files}
    for row in runs:
        if row["model"] not in plans:
            raise UserInputError(f"is {row['model']!r}, but {folder} has plans of {', '.join(plans)} only",
                                 field="model", source=row["_where"])
    if (folder / SCENARIO_FILE).is_file():
        scenario = load_scenario(str(folder / SCENARIO_FILE))
    else:
        scenario = scenario_from_text(plans[next(iter(plans))].scenario, source=f"{plan_files[0]} (key 'scenario')")
    nominal = {}
    for model in plans:
        sim_file = folder / f"sim_{model}.npz"
        if not sim_file.is_file():
            raise UserInputError(f"the nominal run of the {model} plan is missing", source=str(sim_file))
        nominal[model] = load_simulation(sim_file)
    gains_file = folder / GAINS_FILE
    gains = PIGains.load(gains_file) if gains_file.is_file() else PIGains()
    return StudyFiles(folder, runs_file, scenario, plans, nominal, gains,
                      gains_file if gains_file.is_file() else None, runs)
