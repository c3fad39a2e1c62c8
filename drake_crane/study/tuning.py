"""PI tuning as in the paper (Sec. IV-A): minimize the summed IAE of x_t, y_t and L.

The gains (kp, ki per axis; anti-windup tracking gain kb = 2 ki / kp) are searched in
log-space with SciPy's bounded Powell method, tracking the **NFM** plan in the nominal
simulator. The search starts from the crane's default gains (``default_gains.py``, pole
placement) and its box is derived from them the same way: each gain within a factor
``BOX_FACTOR`` of its default either way (``search_box``), so that a larger or
smaller crane gets a box of its own scale. Gains whose linearized loop is unstable
(``ki >= kp D / M`` on an axis, ``default_gains.closed_loop_poles``) count as an infinite
cost, as does a run that fails to simulate: the IAE of one saturated plan does not see an
unstable loop. The search is deterministic (no random start), so the same plan gives the
same gains.

``drake-crane run`` and ``drake-crane study`` call the same :func:`tune_gains` with the same
budget (:data:`TUNING_EVALUATIONS` closed-loop runs after the start), so the same plan gets
the same gains from both. A gain that ends within 0.1 % of its search bound is reported as
at that bound (:attr:`TuningResult.at_bounds`): the optimum may lie outside the box.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.optimize import minimize

from ..files import Plan, write_text_atomic
from ..scenario import Scenario
from ..simulation import simulate_plan
from ..simulation.controller import GAIN_AXES, AxisGains, PIGains
from ..simulation.default_gains import axis_models, closed_loop_poles, default_gains

# The search box: each gain within this factor of the crane's default gain, either way (a
# decade: the default's poles may move by about sqrt(10) in frequency).
BOX_FACTOR = 10.0
TUNING_EVALUATIONS = 120  # closed-loop runs after the starting gains (run and study alike)
BOUND_TOLERANCE = 1e-3  # relative distance to a bound that counts as "at the bound"


@dataclass
class TuningResult:
    """What :func:`tune_gains` found: ``gains``, ``iae`` and ``initial_iae`` (the summed IAE
    [m s] at the optimum and at the start), ``evaluations``, ``wall_time`` [s], ``history``."""

    gains: PIGains
    iae: float  # summed IAE at the optimum [m s]
    initial_iae: float  # summed IAE with the starting gains [m s]
    evaluations: int
    wall_time: float  # [s]
    history: list[tuple[list[float], float]]
    bounds: dict = field(default_factory=dict)  # {"x": {"kp": [lo, hi], "ki": [lo, hi]}, ...}

    @property
    def at_bounds(self) -> list[str]:
        """The gains that ended at a search bound, e.g. ``["hoist kp at its upper bound 5430"]``."""
        out = []
        for axis, g in zip(GAIN_AXES, self.gains.axes):
            for name, value in (("kp", g.kp), ("ki", g.ki)):
                lo, hi = self.bounds.get(axis, {}).get(name, (0.0, math.inf))
                for side, bound in (("lower", lo), ("upper", hi)):
                    if abs(value - bound) <= BOUND_TOLERANCE * bound:
                        out.append(f"{axis} {name} at its {side} bound {bound:.4g}")
        return out

    def describe(self) -> str:
        """One line: gains (4 significant digits), IAE before -> after, runs, bounds reached."""
        text = (f"{describe_gains(self.gains)} (summed IAE {self.initial_iae:.4g} -> {self.iae:.4g} m s, "
                f"{self.evaluations} closed-loop runs)")
        if self.at_bounds:
            text += "; the tuning ended at a search bound: " + ", ".join(self.at_bounds)
        return text

    def to_dict(self) -> dict:
        return {"gains": self.gains.to_dict(), "iae": self.iae, "initial_iae": self.initial_iae,
                "evaluations": self.evaluations, "wall_time": self.wall_time,
                "method": "scipy.optimize.minimize(Powell), log-space, bounded",
                "bounds": self.bounds, "at_bounds": self.at_bounds,
                "history": self.history}

    @staticmethod
    def from_dict(data: dict) -> "TuningResult":
        """Inverse of :meth:`to_dict` (e.g. a study's ``tuning.json``)."""
        return TuningResult(gains=PIGains.from_dict(data["gains"]), iae=float(data["iae"]),
                            initial_iae=float(data["initial_iae"]), evaluations=int(data["evaluations"]),
                            wall_time=float(data["wall_time"]),
                            history=[(list(g), float(v)) for g, v in data.get("history", [])],
                            bounds=data.get("bounds") if isinstance(data.get("bounds", {}).get("x"), dict) else {})


def describe_gains(gains: PIGains) -> str:
    """``x kp 1234 ki 56.78, y ..., hoist ...`` with 4 significant digits [N/m, N/(m s)]."""
    return ", ".join(f"{axis} kp {g.kp:.4g} ki {g.ki:.4g}" for axis, g in zip(GAIN_AXES, gains.axes))


def _gains_from_vector(z: np.ndarray) -> PIGains:
    g = [float(v) for v in np.exp(z)]
    return PIGains(x=AxisGains(kp=g[0], ki=g[1]), y=AxisGains(kp=g[2], ki=g[3]),
                   hoist=AxisGains(kp=g[4], ki=g[5]))


def search_box(scenario: Scenario) -> dict:
    """``{axis: {"kp": [lo, hi], "ki": [lo, hi]}}`` [N/m, N/(m s)]: each of the crane's default
    gains divided and multiplied by ``BOX_FACTOR``."""
    rule = default_gains(scenario)
    return {axis: {name: [value / BOX_FACTOR, value * BOX_FACTOR] for name, value in (("kp", g.kp), ("ki", g.ki))}
            for axis, g in zip(GAIN_AXES, rule.axes)}


def stable(scenario: Scenario, gains: PIGains) -> bool:
    """Every axis's linearized loop (``default_gains.closed_loop_poles``) strictly stable."""
    return all(max(closed_loop_poles(model, g).real) < 0.0
               for model, g in zip(axis_models(scenario).values(), gains.axes))


def summed_iae(scenario: Scenario, plan: Plan, gains: PIGains) -> float:
    """IAE(x_t) + IAE(y_t) + IAE(L) [m s] of one nominal closed-loop run."""
    metrics = simulate_plan(scenario, plan, gains).metrics
    return float(sum(metrics["iae"].values()))


def tune_gains(scenario: Scenario, plan: Plan, start: PIGains | None = None, *,
               max_evaluations: int = TUNING_EVALUATIONS, progress: Callable[[str], None] | None = None
               ) -> TuningResult:
    """PI gains that minimize the summed IAE of x_t, y_t and L on ``plan``.

    SciPy's bounded Powell in log-space over the crane's search box (``search_box``,
    ``BOX_FACTOR`` either way of each default gain); linearized-unstable gains count as an
    infinite IAE. The study tunes on the NFM plan, as the paper does.

    Args:
        scenario: The scenario (its crane is simulated nominally).
        plan: The plan to track.
        start: The starting gains (default: the crane's default gains,
            ``simulation.default_gains.default_gains``).
        max_evaluations: Closed-loop runs after the start.
        progress: Called with a progress line every 10 runs.

    Returns:
        The gains, the summed IAE [m s] before and after, the runs made and the wall time [s].
    """
    start = start or default_gains(scenario)
    box = search_box(scenario)
    lo = np.log([box[a][name][0] for a in GAIN_AXES for name in ("kp", "ki")])
    hi = np.log([box[a][name][1] for a in GAIN_AXES for name in ("kp", "ki")])
    z0 = np.clip(np.log([start.x.kp, start.x.ki, start.y.kp, start.y.ki, start.hoist.kp, start.hoist.ki]), lo, hi)
    history: list[tuple[list[float], float]] = []
    began = time.perf_counter()

    def cost(z: np.ndarray) -> float:
        z = np.clip(z, lo, hi)
        gains = _gains_from_vector(z)
        try:
            value = summed_iae(scenario, plan, gains) if stable(scenario, gains) else math.inf
        except RuntimeError:  # the integrator gave up: an unstable loop
            value = math.inf
        if not math.isfinite(value):
            value = 1e6
        history.append((np.exp(z).tolist(), value))
        if progress and len(history) % 10 == 0:
            best = min(v for _, v in history)
            progress(f"  tuning: {len(history)} runs, best summed IAE {best:.5f} m s")
        return value

    initial = cost(z0)
    minimize(cost, z0, method="Powell", bounds=list(zip(lo, hi)),
                      options={"maxfev": max_evaluations, "xtol": 1e-2, "ftol": 1e-4})
    best_index = int(np.argmin([v for _, v in history]))
    best_gains, best_value = history[best_index]
    gains = _gains_from_vector(np.log(best_gains))
    return TuningResult(gains=gains, iae=float(best_value), initial_iae=float(initial),
                        evaluations=len(history), wall_time=time.perf_counter() - began,
                        history=history, bounds=box)


def save_gains(path, result: TuningResult) -> None:
    """Write the gains file that ``drake-crane simulate --gains`` reads."""
    write_text_atomic(path, json.dumps(result.gains.to_dict(), indent=2, sort_keys=True) + "\n")


def save_tuning(path, result: TuningResult) -> None:
    """Write the whole tuning record (gains, IAE, budget, bounds reached, history) as JSON."""
    write_text_atomic(path, json.dumps(result.to_dict(), indent=1) + "\n")


def load_tuning(path) -> TuningResult:
    return TuningResult.from_dict(json.loads(open(path).read()))
