"""The study folder: its file names (one place), :func:`read_runs` and :func:`read_study`
(the sweep runs of one set of plans, with what re-simulating them needs).

``drake-crane study`` writes ``study.json`` (the settings) in the top folder and, per
scenario (and per variant of it, with ``--vary``), one *run folder* holding
``plan_<MODEL>.npz`` (each carries the scenario text), ``sim_<MODEL>.npz`` (the nominal
runs), ``gains.json`` (the tuned PI gains; absent when the study did not tune: then each
run used the simulator's default gains for the payload mass its controller knows,
``default_gains.default_gains_for_run``), ``tuning.json`` and, when written, the variant's
``scenario.yaml`` (the simulated crane) and ``variant.json``. ``runs.jsonl`` holds one JSON
object per finished sweep run (``model``, ``run``, ``variation``, ``seed``, ``collision``,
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
from ..files import Plan, Simulation, load_plan, load_simulation
from ..models import MODELS
from ..scenario import Scenario, load_scenario, scenario_from_text
from ..simulation.controller import PIGains

RUNS_LOG = "runs.jsonl"  # one JSON object per finished sweep run
# The closed loops a sweep run may be simulated with besides the PI alone (``study --replan``,
# ``study --retime``), and what the report calls each.
LOOPS = {"replan": "replanning", "retime": "retiming"}
MANIFEST = "study.json"  # the settings every variant shares
GAINS_FILE = "gains.json"  # the tuned PI gains
TUNING_FILE = "tuning.json"  # the tuning's record (gains, IAE, evaluations)
SCENARIO_FILE = "scenario.yaml"  # a variant's simulated scenario
VARIANT_FILE = "variant.json"  # a variant's axes and values


def plan_file(model: str) -> str:
    """The file name of a run folder's plan of ``model``."""
    return f"plan_{model}.npz"


def sim_file(model: str) -> str:
    """The file name of a run folder's nominal simulation of ``model``."""
    return f"sim_{model}.npz"


@dataclass
class StudyFiles:
    """The sweep runs of one run folder, with what re-simulating them needs."""

    folder: Path  # the run folder
    runs_file: Path  # the runs.jsonl they were read from
    scenario: Scenario  # the simulated scenario
    plans: dict[str, Plan]  # by model
    nominal: dict[str, Simulation]  # by model
    gains: PIGains | None  # None: each run's default gains (default_gains_for_run)
    gains_file: Path | None  # None: the default gains
    runs: list[dict]  # its rows of runs.jsonl without replanning, in file order


def _require(row: dict, key: str, kind, where: str, finite: bool = True):
    value = row.get(key)
    ok = (isinstance(value, bool) if kind is bool else
          isinstance(value, int) and not isinstance(value, bool) if kind is int else
          isinstance(value, (int, float)) and not isinstance(value, bool) and (math.isfinite(value) or not finite)
          if kind is float else isinstance(value, kind))
    if not ok:
        raise UserInputError(f"must be a {kind.__name__}, got {value!r}", field=key, source=where)
    return value


def loop_of(row: dict) -> str | None:
    """Which loop a sweep row ran: ``"retime"``, ``"replan"`` or None (the PI alone). Retimed
    rows say so in ``loop``; replanning rows carry only their ``replan_hz``."""
    loop = row.get("loop")
    if loop is not None:
        return str(loop)
    return None if row.get("replan_hz") is None else "replan"


def read_runs(path: str | Path, strict: bool = False) -> list[dict]:
    """The rows of a ``runs.jsonl``.

    ``strict=False`` (resuming and reporting a study): a missing file is no runs and a line
    that is not JSON (a torn last line after a crash) is dropped. ``strict=True`` (reading
    another's study, e.g. for ``view``): the file must exist, every line must be a JSON
    object with the fields the viewer needs (``model``, ``run``, ``seed``, ``variation``,
    ``collision``, ``max_tracking_error``, optional ``plan``), else a :class:`UserInputError`
    naming ``file:line`` and the field; each row gets ``_where`` (``file:line``).
    """
    path = Path(path)
    if not strict and not path.exists():
        return []
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            if not strict:
                continue
            raise UserInputError(f"not a JSON object ({e.msg})", source=where) from None
        if strict:
            _check_row(row, where)
        rows.append(row)
    return rows


def _check_row(row, where: str) -> None:
    """A strict row: a JSON object with the fields the viewer needs; ``_where`` added."""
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


def _runs_files(path: Path) -> list[Path]:
    """The runs.jsonl files that may hold runs of ``path``: its own, its parents' (a study's
    top folder) and its sub-folders' (one per scenario)."""
    near = [path / RUNS_LOG, path.parent / RUNS_LOG, path.parent.parent / RUNS_LOG]
    found = [p for p in near if p.is_file()] + sorted(path.glob(f"*/{RUNS_LOG}"))
    return list(dict.fromkeys(p.resolve() for p in found))


def run_folders(path: str | Path) -> dict[Path, tuple[Path, list[dict]]]:
    """The run folders at or under ``path`` that have sweep runs: folder -> (runs file, rows)."""
    path = Path(path).resolve()
    groups: dict[Path, tuple[Path, list[dict]]] = {}
    for runs_file in _runs_files(path):
        for row in read_runs(runs_file, strict=True):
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
        raise UserInputError(f"not a study folder: no sweep runs ({RUNS_LOG}) for it, in it or in a "
                             "sub-folder (made by 'drake-crane study' with --runs > 0)", source=str(given))
    if len(groups) > 1:
        names = ", ".join(str(f.relative_to(given.resolve())) for f in sorted(groups))
        raise UserInputError(f"holds the runs of several scenarios or variants ({names}): give one of "
                             "those folders", source=str(given))
    (folder, (runs_file, runs)), = groups.items()
    # The runs of the PI alone (no replanning or retiming): the viewer re-simulates a row as the sweep ran it.
    runs = [r for r in runs if r.get("replan_hz") is None]
    order = {m: k for k, m in enumerate(MODELS)}  # the paper's order; other plan names follow by name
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
        path = folder / sim_file(model)
        if not path.is_file():
            raise UserInputError(f"the nominal run of the {model} plan is missing", source=str(path))
        nominal[model] = load_simulation(path)
    gains_file = folder / GAINS_FILE
    gains = PIGains.load(gains_file) if gains_file.is_file() else None
    return StudyFiles(folder, runs_file, scenario, plans, nominal, gains,
                      gains_file if gains_file.is_file() else None, runs)
