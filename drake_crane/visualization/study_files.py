"""Reading a study folder for the viewer: what ``drake-crane study`` writes per scenario.

A scenario's folder holds ``plan_<MODEL>.npz`` (the plans; each carries the scenario
text), ``sim_<MODEL>.npz`` (the nominal runs), ``gains.json`` (the tuned PI gains; absent
when the study did not tune, then the default gains were used) and ``runs.jsonl`` (one
JSON object per finished sweep run: ``model``, ``run``, ``variation``, ``seed``,
``collision``, ``max_tracking_error`` [m] and the other metrics). The study's top folder
holds one such folder per scenario.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserInputError
from ..io import Plan, Simulation, load_plan, load_simulation
from ..scenario import Scenario, scenario_from_text
from ..simulation.controller import PIGains

RUNS_FILE = "runs.jsonl"
GAINS_FILE = "gains.json"
MODEL_ORDER = ("CM", "SM", "NFM")  # the paper's order; other plan names follow by name


@dataclass
class StudyFiles:
    """One scenario's study, read back."""

    folder: Path
    scenario: Scenario
    plans: dict[str, Plan]  # by model
    nominal: dict[str, Simulation]  # by model
    gains: PIGains
    gains_file: Path | None  # None: the default gains
    runs: list[dict]  # the rows of runs.jsonl, in file order


def scenario_folder(path: str | Path) -> Path:
    """The folder of one scenario's study: ``path`` if it holds ``runs.jsonl``, else its only
    sub-folder that does (a study of several scenarios must be narrowed to one)."""
    path = Path(path)
    if not path.is_dir():
        raise UserInputError("no such study folder", source=str(path))
    if (path / RUNS_FILE).is_file():
        return path
    found = sorted(p.parent for p in path.glob(f"*/{RUNS_FILE}"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise UserInputError(f"not a study folder: no {RUNS_FILE} in it or in a sub-folder "
                             "(made by 'drake-crane study')", source=str(path))
    names = ", ".join(p.name for p in found)
    raise UserInputError(f"holds the studies of several scenarios ({names}): give one of those "
                         "sub-folders", source=str(path))


def _require(row: dict, key: str, kind, where: str):
    value = row.get(key)
    ok = (isinstance(value, bool) if kind is bool else
          isinstance(value, int) and not isinstance(value, bool) if kind is int else
          isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
          if kind is float else isinstance(value, kind))
    if not ok:
        raise UserInputError(f"must be a {kind.__name__}, got {value!r}", field=key, source=where)
    return value


def read_runs(path: str | Path, models: set[str] | None = None) -> list[dict]:
    """The sweep runs of ``runs.jsonl``, each checked for the fields the viewer needs."""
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
        model = _require(row, "model", str, where)
        if models is not None and model not in models:
            raise UserInputError(f"is {model!r}, but the folder has plans of {', '.join(sorted(models))} "
                                 "only", field="model", source=where)
        _require(row, "run", int, where)
        _require(row, "seed", int, where)
        _require(row, "variation", float, where)
        _require(row, "collision", bool, where)
        _require(row, "max_tracking_error", float, where)
        rows.append(row)
    return rows


def read_study(path: str | Path) -> StudyFiles:
    """Read one scenario's study from ``path`` (see :func:`scenario_folder`)."""
    folder = scenario_folder(path)
    order = {m: k for k, m in enumerate(MODEL_ORDER)}
    plan_files = sorted(folder.glob("plan_*.npz"),
                        key=lambda f: (order.get(f.stem.removeprefix("plan_"), len(order)), f.name))
    if not plan_files:
        raise UserInputError("no plan files (plan_<MODEL>.npz) in the study folder", source=str(folder))
    plans = {f.stem.removeprefix("plan_"): load_plan(f) for f in plan_files}
    first = plan_files[0]
    scenario = scenario_from_text(plans[first.stem.removeprefix("plan_")].scenario,
                                  source=f"{first} (key 'scenario')")
    nominal = {}
    for model in plans:
        sim_file = folder / f"sim_{model}.npz"
        if not sim_file.is_file():
            raise UserInputError(f"the nominal run of the {model} plan is missing", source=str(sim_file))
        nominal[model] = load_simulation(sim_file)
    gains_file = folder / GAINS_FILE
    gains = PIGains.load(gains_file) if gains_file.is_file() else PIGains()
    runs = read_runs(folder / RUNS_FILE, set(plans))
    return StudyFiles(folder, scenario, plans, nominal, gains,
                      gains_file if gains_file.is_file() else None, runs)
