"""The worst sweep runs of a study, re-simulated and laid out beside the nominal runs as
:class:`~drake_crane.visualization.animation.Panel` s: the viewer is handed only what to draw.

Ranking: runs with a collision first, then by the largest tracking error [m] (ties by
model, then run number). Each chosen run is simulated again from the study's files
(its model's plan, the study's gains, its friction variation and seed, and its payload mass
and feedforward mode when the study drew loads): the simulator is
deterministic, so the metrics of the re-run are the ones in ``runs.jsonl``;
:func:`differences` lists any that are not (e.g. a study made with other code).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..files import Simulation
from ..simulation import simulate_plan
from ..visualization.animation import Panel
from ..visualization.style import sim_color
from .files import StudyFiles
from .tasks import record

# Fields of a runs.jsonl row that are not metrics of the run: its inputs and labels (given),
# and the speed of the machine that ran it.
UNCOMPARED = ("scenario", "model", "run", "variation", "seed", "real_time_factor", "wall_time")


@dataclass
class WorstRun:
    rank: int  # 1 = the worst
    row: dict  # its runs.jsonl row
    simulation: Simulation  # re-simulated
    differences: list[str]  # fields whose re-simulated value is not the recorded one


def rank_worst(runs: list[dict], n: int) -> list[dict]:
    """The ``n`` worst rows: collisions first, then the largest ``max_tracking_error`` (NaN,
    a diverged run, counts as the largest)."""
    def badness(r: dict) -> tuple:
        error = r["max_tracking_error"]
        return (not r["collision"], -(math.inf if math.isnan(error) else error), r["model"], r["run"])

    return sorted(runs, key=badness)[:n]


def rerun_row(row: dict, sim: Simulation) -> dict:
    """The runs.jsonl row that the study's own ``record`` makes of ``sim`` (its labels left
    empty: only the metrics are compared)."""
    return record({}, row["model"], row["run"], row["variation"], row["seed"], sim)


def differences(recorded: dict, rerun: dict, rel: float = 1e-9, abs_tol: float = 1e-12) -> list[str]:
    """``field: recorded -> re-run`` for every metric of ``rerun`` that ``recorded`` holds
    with another value (floats to ``rel``/``abs_tol``; NaN equals NaN)."""
    out = []
    for key, new in rerun.items():
        if key in UNCOMPARED or key not in recorded:
            continue
        value = recorded[key]
        if isinstance(value, float) and isinstance(new, float):
            same = math.isclose(value, new, rel_tol=rel, abs_tol=abs_tol) or (math.isnan(value) and math.isnan(new))
        else:
            same = value == new
        if not same:
            out.append(f"{key}: {value!r} -> {new!r}")
    return out


def resimulate_worst(study: StudyFiles, n: int) -> list[WorstRun]:
    """Simulate the ``n`` worst runs of ``study`` again and compare them with their rows."""
    worst = []
    for rank, row in enumerate(rank_worst(study.runs, n), start=1):
        sim = simulate_plan(study.scenario, study.plans[row["model"]], study.gains,
                            friction_variation=row["variation"], seed=row["seed"],
                            payload_mass=row.get("payload_mass"), feedforward=row.get("feedforward"))
        worst.append(WorstRun(rank, row, sim, differences(row, rerun_row(row, sim))))
    return worst


def describe(row: dict) -> str:
    """One line of a run's outcome: collision, largest tracking error [mm], stop."""
    stop = row.get("stop_time")
    parts = ["collision" if row["collision"] else "no collision",
             f"max error {1000 * row['max_tracking_error']:.1f} mm",
             "does not stop" if stop is None else f"stops at {stop:.1f} s"]
    return ", ".join(parts)


def run_title(worst: WorstRun) -> str:
    """The label of a worst run: rank, model, friction variation, seed."""
    return f"#{worst.rank} {worst.row['model']}, {run_conditions(worst.row)}"


def run_conditions(row: dict) -> str:
    """A sweep run's friction variation [% of the nominal dry friction] and seed (and its load)."""
    text = f"variation {100 * row['variation']:.0f} %, seed {row['seed']}"
    if row.get("payload_mass") is not None:
        text += f", {row['payload_mass']:.3g} kg, feedforward {row.get('feedforward')}"
    return text


def study_panels(study: StudyFiles, worst: list[WorstRun]) -> list[Panel]:
    """The nominal runs (one per model, first row) and then the worst runs, in rank order,
    each with its model's plan as the ghost and its model's colour."""
    panels = [Panel(f"nominal_{m}", sim, study.plans[m], title=f"{m} nominal",
                    subtitle=describe_simulation(sim), color=sim_color(m)) for m, sim in study.nominal.items()]
    for w in worst:
        m = w.row["model"]
        panels.append(Panel(f"worst{w.rank}_{m}_run{w.row['run']}", w.simulation, study.plans[m],
                            title=f"#{w.rank} {m}", subtitle=f"{run_conditions(w.row)}\n{describe(w.row)}",
                            color=sim_color(m)))
    return panels


def describe_simulation(sim: Simulation) -> str:
    """:func:`describe` of a simulation's own metrics."""
    m = sim.metrics
    return describe({"collision": bool(m["collisions"]["any"]), "max_tracking_error": m["tracking"]["max"],
                     "stop_time": m["stop_time"]["crane"]})
