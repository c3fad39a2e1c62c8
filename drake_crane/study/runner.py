"""One study as a graph of Dask tasks: per variant, 3 plans -> tuning -> nominal runs and sweep.

Everything a task produces is written to the study folder as soon as it arrives (plan and
simulation files, ``gains.json``/``tuning.json``, one ``runs.jsonl`` line per sweep run), so
an interrupted study keeps what finished and a resumed one (``resume=True``) reuses it: plan,
tuning and nominal files found in a variant's folder are not computed again, and sweep runs
already in ``runs.jsonl`` (keyed by scenario, variant, model and run) are skipped.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import OptionError, PlanningFailed, UserInputError
from ..files import Plan, Simulation, load_plan, load_simulation, write_bytes_atomic, write_text_atomic
from ..models import MODELS
from ..notices import WarningSummary
from ..planning.options import PlannerOptions
from ..scenario import Scenario
from ..simulation.options import SimulationOptions
from . import tasks
from .axes import Variant
from .engine import dask_client, drain, progress_bar
from .files import GAINS_FILE, LOOPS, MANIFEST, RUNS_LOG, SCENARIO_FILE, TUNING_FILE, VARIANT_FILE
from .files import loop_of, plan_file, read_runs, sim_file
from .tuning import TUNING_EVALUATIONS, TuningResult, load_tuning, save_gains, save_tuning

VARIATION_RANGE = (0.02, 1.5)
# feedforward: None without a mass range; loop (files.loop_of) and replan_hz, the loop's rate:
# None for the runs of the PI alone
RUN_KEY = ("scenario", "variant", "model", "run", "feedforward", "loop", "replan_hz")


def say(message: str) -> None:
    """Progress output (stderr, flushed)."""
    print(message, file=sys.stderr, flush=True)


def payload_draws(runs: int, seed: int, payload_mass: tuple[float, float]) -> np.ndarray:
    """The sweep runs' payload masses [kg]: uniform in the range, one per run (the same for
    every model and both feedforward modes), from the study's seed."""
    return np.random.default_rng([int(seed), 25]).uniform(*payload_mass, size=runs)


def variation_levels(runs: int) -> np.ndarray:
    """``runs`` friction-variation levels spread evenly over 2 %..150 %."""
    if runs == 1:
        return np.array([VARIATION_RANGE[0]])
    return np.linspace(*VARIATION_RANGE, runs)


def sweep_loop(replan_hz: float | None, retime_hz: float | None) -> tuple[float | None, str]:
    """The sweep's second loop: its rate [1/s] (None: none) and ``"replan"`` or ``"retime"``;
    each rate checked (:class:`OptionError`), and not both."""
    if replan_hz is not None and retime_hz is not None:
        raise OptionError("retime_hz", "give either replan_hz (replan the rest of the move) or retime_hz "
                                       "(slow the plan down along its path), not both")
    if retime_hz is not None:
        try:
            SimulationOptions(replan_hz=retime_hz)  # checks the rate
        except OptionError as e:
            raise OptionError("retime_hz", e.problem) from None
        return float(retime_hz), "retime"
    if replan_hz is not None:
        SimulationOptions(replan_hz=replan_hz)  # checks the rate
    return (None if replan_hz is None else float(replan_hz)), "replan"


@dataclass
class Settings:
    """What every variant of a study shares (recorded in ``study.json``).

    ``planner``: the plans' options (its ``friction_uncertainty`` is the variants' unless they
    vary it; with ``payload_mass`` each sweep run carries a mass drawn in that range).
    ``replan_hz``: every sweep run is also simulated with ``loop`` calling at that rate (None:
    not): ``"replan"``, the planner's replanner, or ``"retime"``, the path-velocity retimer."""

    runs: int = 75
    seed: int = 0
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    tuning_evaluations: int = TUNING_EVALUATIONS
    tune: bool = True
    replan_hz: float | None = None  # [1/s]
    loop: str = "replan"  # a key of files.LOOPS

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {self.loop!r}")

    def loop_fields(self) -> dict:
        """The sweep's loop as ``study.json`` and ``variant.json`` record it: ``{"replan_hz": HZ}``
        or ``{"retime_hz": HZ}`` (empty without)."""
        if self.replan_hz is None:
            return {}
        return {f"{self.loop}_hz": float(self.replan_hz)}

    @property
    def force_headroom(self) -> float:
        """The plans' force headroom [N]."""
        return float(self.planner.force_headroom)

    @property
    def payload_mass(self) -> tuple[float, float] | None:
        """The payload-mass range [kg] the plans hold for, drawn per sweep run (None: none)."""
        masses = self.planner.payload_mass
        return None if masses is None else (float(masses[0]), float(masses[1]))

    def plan_options(self, friction_uncertainty: float) -> PlannerOptions:
        """The options of a variant's plans: ``planner`` with its dry-friction band."""
        return self.planner.replace(friction_uncertainty=float(friction_uncertainty))

    def to_dict(self) -> dict:
        out = {"runs": self.runs, "seed": self.seed, "force_headroom": self.force_headroom,
               "tuning_evaluations": self.tuning_evaluations if self.tune else 0}
        if self.payload_mass is not None:
            out["payload_mass"] = list(self.payload_mass)
        out.update(self.loop_fields())
        return out


@dataclass
class ScenarioStudy:
    """The results of one variant of one scenario."""

    scenario: Scenario
    plans: dict[str, Plan]
    tuning: TuningResult | None
    gains: object  # the tuned PIGains, or None: each run's default (default_gains_for_run)
    nominal: dict[str, Simulation]
    records: list[dict] = field(default_factory=list)
    # The same sweep runs simulated with the loop (``Settings.replan_hz``, ``Settings.loop``;
    # empty without); each row names its loop (files.loop_of).
    replan_records: list[dict] = field(default_factory=list)
    figures: dict[str, list[Path]] = field(default_factory=dict)
    wall_time: dict[str, float] = field(default_factory=dict)
    folder: str = ""  # output sub-folder in a multi-scenario report ("" = the report's own)
    force_headroom: float = 0.0  # [N] the plans' force headroom (plan_trajectory)
    variant: Variant | None = None


def run_key(row: dict) -> tuple:
    return tuple(loop_of(row) if k == "loop" else row.get(k) for k in RUN_KEY)


def check_manifest(out: Path, settings: Settings) -> None:
    """A folder that holds a study made with other settings is refused (resuming would mix them)."""
    path = out / MANIFEST
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text()).get("settings", {})
    except (json.JSONDecodeError, OSError, AttributeError):
        return
    new = settings.to_dict()
    diff = [f"{k} {old.get(k)} (now {v})" for k, v in new.items() if k in old and old[k] != v]
    if old.get("payload_mass") != new.get("payload_mass") and not ("payload_mass" in old and "payload_mass" in new):
        diff.append(f"payload_mass {old.get('payload_mass')} (now {new.get('payload_mass')})")
    if diff:
        raise UserInputError(f"holds a study made with other settings: {', '.join(diff)}; "
                             "use another output folder or the same settings", field="--output", source=str(out))


def check_variant_folders(out: Path, variants: list[Variant]) -> None:
    """A variant folder made for another scenario text is refused (before anything is written)."""
    for v in variants:
        path = out / v.folder / SCENARIO_FILE
        if path.exists() and path.read_text() != v.scenario.source_text:
            raise UserInputError(f"holds results of another scenario than {v.scenario_key} "
                                 f"(variant {v.name}); use another output folder", field="--output",
                                 source=str(path))


class _Session:
    """Submits one study's tasks and writes what they return as they finish."""

    def __init__(self, client, out: Path, settings: Settings, resume: bool, message: Callable[[str], None]):
        self.client, self.out, self.settings, self.resume, self.message = client, out, settings, resume, message
        self.handlers: dict = {}
        self.owner: dict = {}  # future -> its variant
        self.failed: dict[str, str] = {}  # variant folder -> why its planning failed
        self.wall: dict[str, dict[str, float]] = {}
        self.log = out / RUNS_LOG
        self.warnings = WarningSummary()  # the sweep's warnings, reported once at the end
        self.done = {run_key(r) for r in read_runs(self.log)} if resume else set()
        if not resume:
            self.log.unlink(missing_ok=True)

    def _spent(self, v: Variant, phase: str, seconds: float) -> None:
        self.wall.setdefault(v.folder, {"planning": 0.0, "tuning": 0.0, "nominal": 0.0, "sweep": 0.0})
        self.wall[v.folder][phase] += float(seconds)

    def _existing(self, path: Path, load):
        if self.resume and path.exists():
            try:
                return load(path)
            except UserInputError:
                return None  # unreadable: compute it again
        return None

    def submit_variant(self, v: Variant, plans: dict[str, Plan] | None = None) -> None:
        folder = self.out / v.folder
        text = v.scenario.source_text
        s = self.settings
        self._spent(v, "planning", 0.0)
        plan_f = {}
        for model in MODELS:
            path = folder / plan_file(model)
            given = plans[model] if plans else self._existing(path, load_plan)
            if given is not None:
                if plans:
                    from ..files import save_plan
                    save_plan(path, given)
                plan_f[model] = self.client.scatter([{"model": model, "T": given.duration,
                                                      "solve_time": given.solve_time,
                                                      "file": path.read_bytes()}])[0]
                continue
            future = self.client.submit(tasks.plan_task, text, model, s.seed,
                                        s.plan_options(v.friction_uncertainty), priority=30, pure=False)
            self._add(future, v, lambda r, v=v, path=path: self._plan_done(v, path, r))
            plan_f[model] = future
        tuning_f = None
        if s.tune:
            tuning_f = self._existing(folder / TUNING_FILE, load_tuning)
            if tuning_f is None:
                tuning_f = self.client.submit(tasks.tune_task, text, plan_f["NFM"], s.tuning_evaluations,
                                              priority=20, pure=False)
                self._add(tuning_f, v, lambda r, v=v: self._tuning_done(v, r))
            else:
                tuning_f = self.client.scatter([tuning_f])[0]
        for model in MODELS:
            path = folder / sim_file(model)
            if self._existing(path, load_simulation) is None:
                future = self.client.submit(tasks.nominal_task, text, plan_f[model], tuning_f,
                                            priority=10, pure=False)
                self._add(future, v, lambda r, v=v, path=path: self._nominal_done(v, path, r))
        labels = {"scenario": v.scenario_key, "variant": v.name, **v.values,
                  "friction_uncertainty": v.friction_uncertainty, "force_headroom": s.force_headroom}
        # With a payload-mass range each run carries its own drawn mass, simulated with both
        # feedforward modes (the lift's and the plan's), so the report can compare them pairwise.
        masses = payload_draws(s.runs, s.seed, s.payload_mass) if s.payload_mass and s.runs > 0 else None
        modes = ("lift", "plan") if masses is not None else (None,)
        # With a loop (replanning or retiming) each run is simulated again with it (the primary
        # feedforward mode only): the same plan, friction draw, seed and mass as its run without.
        replans = (None,) if s.replan_hz is None else (None, float(s.replan_hz))
        for i, p in enumerate(variation_levels(s.runs) if s.runs > 0 else []):
            for model in MODELS:
                for mode, hz in ((m, h) for m in modes for h in replans if h is None or m == modes[0]):
                    if (v.scenario_key, v.name, model, i, mode, None if hz is None else s.loop, hz) in self.done:
                        continue
                    row_labels = {**labels, "plan": f"{v.folder}/{plan_file(model)}"}
                    mass = None if masses is None else float(masses[i])
                    future = self.client.submit(tasks.sweep_task, text, plan_f[model], tuning_f, row_labels, i,
                                                float(p), s.seed + i, mass, mode, hz, s.loop, pure=False)
                    self._add(future, v, lambda r, v=v: self._sweep_done(v, r))

    def _add(self, future, v: Variant, callback) -> None:
        self.handlers[future] = callback
        self.owner[future] = v

    def _failed(self, future, error: BaseException) -> bool:
        """A variant whose planning failed is dropped (its other tasks cancelled); the rest go on."""
        if not isinstance(error, PlanningFailed):
            return False
        v = self.owner[future]
        if v.folder not in self.failed:
            self.failed[v.folder] = str(error)
            self.message(f"[{v.label}] no results: {error}")
            self.client.cancel([f for f, owner in self.owner.items() if owner is v and not f.done()])
        return True

    def _plan_done(self, v: Variant, path: Path, r: dict) -> None:
        write_bytes_atomic(path, r["file"])
        self._spent(v, "planning", r["elapsed"])
        self.message(f"[{v.label}] {r['model']}: T = {r['T']:.3f} s, solve {r['solve_time']:.1f} s")

    def _tuning_done(self, v: Variant, r: TuningResult) -> None:
        folder = self.out / v.folder
        save_gains(folder / GAINS_FILE, r)
        save_tuning(folder / TUNING_FILE, r)
        self._spent(v, "tuning", r.wall_time)
        self.message(f"[{v.label}] gains: {r.describe()}")

    def _nominal_done(self, v: Variant, path: Path, r: dict) -> None:
        write_bytes_atomic(path, r["file"])
        self._spent(v, "nominal", r["elapsed"])

    def _sweep_done(self, v: Variant, row: dict) -> None:
        self.warnings.add(row.pop(tasks.WARNINGS_KEY, []))
        with open(self.log, "a") as f:
            f.write(json.dumps(row) + "\n")
        self._spent(v, "sweep", row["wall_time"])

    def run(self, label: str, show_bar: bool) -> None:
        bar = progress_bar(len(self.handlers), label, enabled=show_bar)
        if show_bar:
            self.message = lambda m: bar.write(m, file=sys.stderr)
        drain(self.client, self.handlers, bar, on_error=self._failed)
        for line in self.warnings.lines():
            self.message(f"warning: {line}")


def run_variants(variants: list[Variant], out: Path, settings: Settings, *, jobs: int | None = None,
                 scheduler: str | None = None, resume: bool = True, plans: dict[str, Plan] | None = None,
                 message: Callable[[str], None] = say, show_bar: bool = True
                 ) -> tuple[list[ScenarioStudy], dict[str, str]]:
    """Run every variant's tasks on one Dask client; returns the results of the variants that
    could be planned (figures made) and, per variant folder that could not, the reason."""
    from .outputs import scenario_figures

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / MANIFEST, json.dumps({"settings": settings.to_dict()}, indent=1) + "\n")
    for v in variants:
        folder = out / v.folder
        write_text_atomic(folder / SCENARIO_FILE, v.scenario.source_text)
        write_text_atomic(folder / VARIANT_FILE, json.dumps(
            {"scenario": v.scenario_key, "variant": v.name, "values": v.values,
             "friction_uncertainty": v.friction_uncertainty, "force_headroom": settings.force_headroom,
             "payload_mass": None if settings.payload_mass is None else list(settings.payload_mass),
             **settings.loop_fields()},
            indent=1) + "\n")
    with dask_client(jobs, scheduler) as client:
        session = _Session(client, out, settings, resume, message)
        for v in variants:
            session.submit_variant(v, plans)
        session.run("study", show_bar)
    rows = list({run_key(r): r for r in read_runs(out / RUNS_LOG)}.values())  # one row per run
    studies = []
    for v in variants:
        if v.folder in session.failed:
            continue
        folder = out / v.folder
        loaded = {m: load_plan(folder / plan_file(m)) for m in MODELS}
        tuning = load_tuning(folder / TUNING_FILE) if settings.tune else None
        gains = tuning.gains if tuning else None  # None: each run's default gains
        nominal = {m: load_simulation(folder / sim_file(m)) for m in MODELS}
        mine = sorted((r for r in rows if (r.get("scenario"), r.get("variant")) == (v.scenario_key, v.name)
                       and r.get("run", -1) < settings.runs),
                      key=lambda r: (r["model"], r["run"], r.get("feedforward") or ""))
        study = ScenarioStudy(v.scenario, loaded, tuning, gains, nominal,
                              [r for r in mine if loop_of(r) is None],
                              [r for r in mine if settings.replan_hz is not None and loop_of(r) == settings.loop
                               and r.get("replan_hz") == float(settings.replan_hz)],
                              wall_time=session.wall.get(v.folder, {}), folder=v.folder,
                              force_headroom=settings.force_headroom, variant=v)
        t0 = time.perf_counter()
        study.figures = scenario_figures(study, folder)
        study.wall_time["figures"] = time.perf_counter() - t0
        studies.append(study)
    return studies, session.failed
