"""PI tuning (paper Sec. IV-A) on the NFM plan: the summed IAE of x_t, y_t and L plus the
feedback effort it costs.

The objective of one nominal closed-loop run on the **NFM** plan is, per axis a (x, y, hoist),

    J = sum_a [ IAE_a + E_a ],    E_a = (1 / kp0_a) * integral |u_fb,a| dt     [m s]

``IAE_a`` is the paper's integral of the absolute tracking error (what the report states as
"summed IAE", beside J); ``u_fb`` is the PI's force beyond the plan's feedforward and
``kp0_a`` the crane's default proportional gain of that axis (``default_gains.py``, pole
placement). ``E_a`` counts the feedback impulse as the error the crane's default loop would
answer with the same force, so the exchange rate between metres and newtons comes from the
crane, not from a hand-set weight: with the default gains both terms are of one order, and a
gain that halves the error by spending twice the force gains nothing. IAE alone falls with
every stiffer gain: against stiction and the payload's swing a stiff PI answers the last
millimetre with a chattering force (the impulse grows with the gain) and hunts instead of
coming to rest, which the IAE of the run hardly sees. An axis the plan does not move at all
(no error and no feedback force with the starting gains, to rounding) gives the run no say
over its gains: it keeps them (:attr:`TuningResult.untuned`).

The gains (kp, ki per axis; anti-windup tracking gain kb = 2 ki / kp) are searched in
log-space with SciPy's bounded Powell method. The search starts from the crane's default
gains and its box is derived from them the same way: each gain within a factor
``BOX_FACTOR`` of its default either way (``search_box``), so that a larger or smaller crane
gets a box of its own scale. Gains whose linearized loop is unstable (``ki >= kp D / M`` on
an axis, ``default_gains.closed_loop_poles``) count as an infinite cost, as does a run that
fails to simulate. The search is deterministic (no random start), so the same plan gives the
same gains.

Gains must also keep the loop's decay: every pole of each axis's linearized loop at least
``DECAY_SHARE`` (half) as fast as the default rule's ``D / (3 M)``, which puts all three
poles on the fastest common decay a PI can give that axis (its pole sum is ``-D / M``
whatever the gains). Gains that trade more decay for IAE are refused like unstable ones: a
lightly damped loop rings through the settling window (e.g. a trolley axis tuned to a pole
pair near the imaginary axis), which one NFM run's IAE and effort do not see either. A tuned
axis whose slowest pole ends within 1 % of that floor is reported
(:attr:`TuningResult.at_decay_floor`).

``drake-crane run`` and ``drake-crane study`` call the same :func:`tune_gains` with the same
budget (:data:`TUNING_EVALUATIONS` closed-loop runs after the start), so the same plan gets
the same gains from both. A gain that ends within 0.1 % of its search bound is reported as
at that bound (:attr:`TuningResult.at_bounds`): the optimum may lie outside the box.
"""

from __future__ import annotations

import dataclasses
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
IAE_NAMES = dict(zip(GAIN_AXES, ("x_t", "y_t", "L")))  # the metrics' IAE key of each gain axis
DECAY_SHARE = 0.5  # the slowest pole's decay rate, as a share of the rule's D / (3 M)
FAILED_COST = 1e6  # [m s] the cost of unstable gains or a run that fails to simulate
# An axis whose IAE + effort with the starting gains is at most this share of J is one the plan
# does not move (what is left is rounding: the run cannot tell its gains apart).
UNMOVED_SHARE = 1e-9


@dataclass(frozen=True)
class ObjectiveParts:
    """The objective's parts of one run, per gain axis (x, y, hoist) [m s]: ``iae`` (the
    paper's IAE of x_t, y_t, L) and ``effort`` (the feedback impulse over the default kp)."""

    iae: dict[str, float]
    effort: dict[str, float]

    @property
    def total(self) -> float:
        """The objective J = summed IAE + summed effort [m s]."""
        return self.summed_iae + float(sum(self.effort.values()))

    @property
    def summed_iae(self) -> float:
        return float(sum(self.iae.values()))

    def to_dict(self) -> dict:
        return {"iae": dict(self.iae), "effort": dict(self.effort), "objective": self.total}

    @staticmethod
    def from_dict(data: dict) -> "ObjectiveParts":
        return ObjectiveParts(iae={k: float(v) for k, v in data["iae"].items()},
                              effort={k: float(v) for k, v in data["effort"].items()})


@dataclass
class TuningResult:
    """What :func:`tune_gains` found: ``gains``, ``iae`` and ``initial_iae`` (the summed IAE
    [m s] at the optimum and at the start), ``objective`` and ``initial_objective`` (J [m s]),
    their ``parts`` and ``initial_parts``, ``evaluations``, ``wall_time`` [s], ``history``
    (gains, J), the search ``bounds`` and the ``untuned`` axes (kept at their start)."""

    gains: PIGains
    iae: float  # summed IAE at the optimum [m s]
    initial_iae: float  # summed IAE with the starting gains [m s]
    evaluations: int
    wall_time: float  # [s]
    history: list[tuple[list[float], float]]
    bounds: dict = field(default_factory=dict)  # {"x": {"kp": [lo, hi], "ki": [lo, hi]}, ...}
    objective: float | None = None  # J at the optimum [m s] (None: a record of IAE alone)
    initial_objective: float | None = None  # J with the starting gains [m s]
    parts: ObjectiveParts | None = None
    initial_parts: ObjectiveParts | None = None
    untuned: list[str] = field(default_factory=list)  # axes the plan does not move
    decay: dict = field(default_factory=dict)  # {axis: [slowest decay rate, its floor]} [1/s]

    @property
    def at_bounds(self) -> list[str]:
        """The gains that ended at a search bound, e.g. ``["hoist kp at its upper bound 5430"]``."""
        out = []
        for axis, g in zip(GAIN_AXES, self.gains.axes):
            if axis in self.untuned:
                continue
            for name, value in (("kp", g.kp), ("ki", g.ki)):
                lo, hi = self.bounds.get(axis, {}).get(name, (0.0, math.inf))
                for side, bound in (("lower", lo), ("upper", hi)):
                    if abs(value - bound) <= BOUND_TOLERANCE * bound:
                        out.append(f"{axis} {name} at its {side} bound {bound:.4g}")
        return out

    @property
    def at_decay_floor(self) -> list[str]:
        """The tuned axes whose slowest pole ended within 1 % of the decay floor, e.g.
        ``["x decays at its floor 0.385 1/s"]``."""
        return [f"{axis} decays at its floor {floor:.3g} 1/s" for axis, (rate, floor) in self.decay.items()
                if axis not in self.untuned and rate <= 1.01 * floor]

    def describe(self) -> str:
        """One line: gains (4 significant digits), J and IAE before -> after, runs, bounds reached."""
        text = describe_gains(self.gains) + " ("
        if self.objective is not None and self.initial_objective is not None:
            text += f"objective {self.initial_objective:.4g} -> {self.objective:.4g} m s, "
        text += f"summed IAE {self.initial_iae:.4g} -> {self.iae:.4g} m s, {self.evaluations} closed-loop runs)"
        if self.untuned:
            text += "; kept at the start (the plan does not move them): " + ", ".join(self.untuned)
        if self.at_decay_floor:
            text += "; " + ", ".join(self.at_decay_floor)
        if self.at_bounds:
            text += "; the tuning ended at a search bound: " + ", ".join(self.at_bounds)
        return text

    def to_dict(self) -> dict:
        return {"gains": self.gains.to_dict(), "iae": self.iae, "initial_iae": self.initial_iae,
                "objective": self.objective, "initial_objective": self.initial_objective,
                "parts": None if self.parts is None else self.parts.to_dict(),
                "initial_parts": None if self.initial_parts is None else self.initial_parts.to_dict(),
                "untuned": list(self.untuned), "decay": self.decay, "at_decay_floor": self.at_decay_floor,
                "evaluations": self.evaluations, "wall_time": self.wall_time,
                "method": "scipy.optimize.minimize(Powell), log-space, bounded; "
                          "objective: summed IAE + feedback impulse / default kp",
                "bounds": self.bounds, "at_bounds": self.at_bounds,
                "history": self.history}

    @staticmethod
    def from_dict(data: dict) -> "TuningResult":
        """Inverse of :meth:`to_dict` (e.g. a study's ``tuning.json``; a record without the
        objective's fields, written by IAE alone, reads with them None)."""
        def parts(key):
            return ObjectiveParts.from_dict(data[key]) if data.get(key) else None

        def number(key):
            return None if data.get(key) is None else float(data[key])

        return TuningResult(gains=PIGains.from_dict(data["gains"]), iae=float(data["iae"]),
                            initial_iae=float(data["initial_iae"]), evaluations=int(data["evaluations"]),
                            wall_time=float(data["wall_time"]),
                            history=[(list(g), float(v)) for g, v in data.get("history", [])],
                            bounds=data.get("bounds") if isinstance(data.get("bounds", {}).get("x"), dict) else {},
                            objective=number("objective"), initial_objective=number("initial_objective"),
                            parts=parts("parts"), initial_parts=parts("initial_parts"),
                            untuned=list(data.get("untuned", [])),
                            decay={k: [float(r), float(f)] for k, (r, f) in data.get("decay", {}).items()})


def describe_gains(gains: PIGains) -> str:
    """``x kp 1234 ki 56.78, y ..., hoist ...`` with 4 significant digits [N/m, N/(m s)]."""
    return ", ".join(f"{axis} kp {g.kp:.4g} ki {g.ki:.4g}" for axis, g in zip(GAIN_AXES, gains.axes))


def search_box(scenario: Scenario) -> dict:
    """``{axis: {"kp": [lo, hi], "ki": [lo, hi]}}`` [N/m, N/(m s)]: each of the crane's default
    gains divided and multiplied by ``BOX_FACTOR``."""
    rule = default_gains(scenario)
    return {axis: {name: [value / BOX_FACTOR, value * BOX_FACTOR] for name, value in (("kp", g.kp), ("ki", g.ki))}
            for axis, g in zip(GAIN_AXES, rule.axes)}


def effort_scales(scenario: Scenario) -> dict[str, float]:
    """kp0 [N/m] per gain axis: the crane's default proportional gain, the exchange rate of
    the objective's effort term (feedback force -> the error the default loop answers it with)."""
    return {axis: g.kp for axis, g in zip(GAIN_AXES, default_gains(scenario).axes)}


def decay_rates(scenario: Scenario, gains: PIGains) -> dict[str, list[float]]:
    """``{axis: [rate, floor]}`` [1/s]: the decay rate of the slowest pole of each axis's
    linearized loop (``default_gains.closed_loop_poles``; negative if unstable) and the
    least the tuning accepts, ``DECAY_SHARE * D / (3 M)``."""
    return {axis: [float(-max(closed_loop_poles(model, g).real)),
                   DECAY_SHARE * model.damping / (3.0 * model.mass)]
            for axis, model, g in zip(GAIN_AXES, axis_models(scenario).values(), gains.axes)}


def admissible(scenario: Scenario, gains: PIGains) -> bool:
    """Every axis's linearized loop decays at least at its floor (:func:`decay_rates`)."""
    return all(rate >= floor for rate, floor in decay_rates(scenario, gains).values())


def objective_parts(scenario: Scenario, plan: Plan, gains: PIGains) -> ObjectiveParts:
    """The objective's parts [m s] of one nominal closed-loop run of ``plan`` with ``gains``."""
    sim = simulate_plan(scenario, plan, gains)
    u_fb = np.asarray(sim.extras["u_fb"], float)
    scales = effort_scales(scenario)
    return ObjectiveParts(
        iae={axis: float(sim.metrics["iae"][IAE_NAMES[axis]]) for axis in GAIN_AXES},
        effort={axis: float(np.trapezoid(np.abs(u_fb[:, k]), sim.t)) / scales[axis]
                for k, axis in enumerate(GAIN_AXES)})


def _gain_vector(gains: PIGains) -> np.ndarray:
    return np.array([v for g in gains.axes for v in (g.kp, g.ki)], float)


def _gains_from_vector(values: np.ndarray) -> PIGains:
    g = [float(v) for v in values]
    return PIGains(**{axis: AxisGains(kp=g[2 * k], ki=g[2 * k + 1]) for k, axis in enumerate(GAIN_AXES)})


def tune_gains(scenario: Scenario, plan: Plan, start: PIGains | None = None, *,
               max_evaluations: int = TUNING_EVALUATIONS, progress: Callable[[str], None] | None = None
               ) -> TuningResult:
    """PI gains that minimize the objective J (summed IAE + feedback effort) on ``plan``.

    SciPy's bounded Powell in log-space over the crane's search box (``search_box``,
    ``BOX_FACTOR`` either way of each default gain); gains whose linearized loop decays slower
    than its floor (``decay_rates``) count as an infinite cost; an axis the plan does not
    move keeps its start. The study tunes on the NFM plan, as the paper does.

    Args:
        scenario: The scenario (its crane is simulated nominally).
        plan: The plan to track.
        start: The starting gains (default: the crane's default gains,
            ``simulation.default_gains.default_gains``).
        max_evaluations: Closed-loop runs after the start.
        progress: Called with a progress line every 10 runs.

    Returns:
        The gains, J and the summed IAE [m s] (with their parts) before and after, the runs
        made, the wall time [s] and the axes left untuned.
    """
    start = start or default_gains(scenario)
    box = search_box(scenario)
    lo = np.log([box[a][name][0] for a in GAIN_AXES for name in ("kp", "ki")])
    hi = np.log([box[a][name][1] for a in GAIN_AXES for name in ("kp", "ki")])
    z_start = np.clip(np.log(_gain_vector(start)), lo, hi)
    history: list[tuple[list[float], float]] = []
    parts_of: list[ObjectiveParts | None] = []
    began = time.perf_counter()

    def evaluate(z_full: np.ndarray) -> float:
        gains = _gains_from_vector(np.exp(z_full))
        parts = None
        if admissible(scenario, gains):
            try:
                parts = objective_parts(scenario, plan, gains)
            except RuntimeError:  # the integrator gave up: an unstable loop
                parts = None
        value = parts.total if parts is not None and math.isfinite(parts.total) else FAILED_COST
        history.append((np.exp(z_full).tolist(), value))
        parts_of.append(parts)
        if progress and len(history) % 10 == 0:
            progress(f"  tuning: {len(history)} runs, best objective {min(v for _, v in history):.5f} m s")
        return value

    evaluate(z_start)
    first = parts_of[0]
    untuned = [axis for axis in GAIN_AXES if first is not None
               and first.iae[axis] + first.effort[axis] <= UNMOVED_SHARE * first.total]
    free = np.array([2 * k + j for k, axis in enumerate(GAIN_AXES) if axis not in untuned for j in (0, 1)], int)

    def cost(z: np.ndarray) -> float:
        z_full = z_start.copy()
        z_full[free] = np.clip(z, lo[free], hi[free])
        return evaluate(z_full)

    if free.size:
        minimize(cost, z_start[free], method="Powell", bounds=list(zip(lo[free], hi[free])),
                 options={"maxfev": max_evaluations, "xtol": 1e-2, "ftol": 1e-4})
    best = int(np.argmin([v for _, v in history]))
    best_parts = parts_of[best] or first
    gains = dataclasses.replace(_gains_from_vector(np.array(history[best][0])),
                                **{axis: getattr(start, axis) for axis in untuned})  # exactly the start
    return TuningResult(gains=gains,
                        iae=best_parts.summed_iae if best_parts else math.inf,
                        initial_iae=first.summed_iae if first else math.inf,
                        evaluations=len(history), wall_time=time.perf_counter() - began, history=history,
                        bounds=box, objective=float(history[best][1]), initial_objective=float(history[0][1]),
                        parts=best_parts, initial_parts=first, untuned=untuned,
                        decay=decay_rates(scenario, gains))


def save_gains(path, result: TuningResult) -> None:
    """Write the gains file that ``drake-crane simulate --gains`` reads."""
    write_text_atomic(path, json.dumps(result.gains.to_dict(), indent=2, sort_keys=True) + "\n")


def save_tuning(path, result: TuningResult) -> None:
    """Write the whole tuning record (gains, objective and IAE, budget, bounds reached, history) as JSON."""
    write_text_atomic(path, json.dumps(result.to_dict(), indent=1) + "\n")


def load_tuning(path) -> TuningResult:
    return TuningResult.from_dict(json.loads(open(path).read()))
