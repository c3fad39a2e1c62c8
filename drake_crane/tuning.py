"""PI tuning as in the paper (Sec. IV-A): minimize the summed IAE of x_t, y_t and L.

The gains (kp, ki per axis; anti-windup tracking gain kb = 2 ki / kp) are searched in
log-space with SciPy's bounded Powell method, tracking the **NFM** plan in the nominal
simulator. The search is deterministic (no random start), so the same plan gives the
same gains. A run that fails to simulate counts as an infinite cost.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import minimize

from .io import Plan, write_text_atomic
from .scenario import Scenario
from .simulation import simulate_plan
from .simulation.controller import AxisGains, PIGains

# Search box per axis [N/m] and [N/(m s)]: wide enough for the shared crane (M_x = 4.4 kg,
# M_y = 1.8 kg) and narrow enough to keep every loop well inside the stable region.
KP_BOUNDS = (10.0, 3000.0)
KI_BOUNDS = (1.0, 5000.0)


@dataclass
class TuningResult:
    gains: PIGains
    iae: float  # summed IAE at the optimum [m s]
    initial_iae: float  # summed IAE with the starting gains [m s]
    evaluations: int
    wall_time: float  # [s]
    history: list[tuple[list[float], float]]

    def to_dict(self) -> dict:
        return {"gains": self.gains.to_dict(), "iae": self.iae, "initial_iae": self.initial_iae,
                "evaluations": self.evaluations, "wall_time": self.wall_time,
                "method": "scipy.optimize.minimize(Powell), log-space, bounded",
                "bounds": {"kp": KP_BOUNDS, "ki": KI_BOUNDS}}


def _gains_from_vector(z: np.ndarray) -> PIGains:
    g = [float(v) for v in np.exp(z)]
    return PIGains(x=AxisGains(kp=g[0], ki=g[1]), y=AxisGains(kp=g[2], ki=g[3]),
                   hoist=AxisGains(kp=g[4], ki=g[5]))


def summed_iae(scenario: Scenario, plan: Plan, gains: PIGains) -> float:
    """IAE(x_t) + IAE(y_t) + IAE(L) [m s] of one nominal closed-loop run."""
    metrics = simulate_plan(scenario, plan, gains).metrics
    return float(sum(metrics["iae"].values()))


def tune_gains(scenario: Scenario, plan: Plan, start: PIGains | None = None, *,
               max_evaluations: int = 120, progress: Callable[[str], None] | None = None
               ) -> TuningResult:
    """Gains minimizing the summed IAE on ``plan`` (the NFM plan in the paper)."""
    start = start or PIGains()
    z0 = np.log([start.x.kp, start.x.ki, start.y.kp, start.y.ki, start.hoist.kp, start.hoist.ki])
    lo = np.log([KP_BOUNDS[0], KI_BOUNDS[0]] * 3)
    hi = np.log([KP_BOUNDS[1], KI_BOUNDS[1]] * 3)
    history: list[tuple[list[float], float]] = []
    began = time.perf_counter()

    def cost(z: np.ndarray) -> float:
        z = np.clip(z, lo, hi)
        try:
            value = summed_iae(scenario, plan, _gains_from_vector(z))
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
                        history=history)


def save_gains(path, result: TuningResult) -> None:
    """Write the gains file that ``drake-crane simulate --gains`` reads."""
    write_text_atomic(path, json.dumps(result.gains.to_dict(), indent=2, sort_keys=True) + "\n")
