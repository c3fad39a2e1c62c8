"""Dense re-check of a planned trajectory, independent of the optimizer's formulation.

Every interval is sampled at ``sub + 1`` points ``tau = j h / sub`` (j = 0..sub) of its exact
quartic polynomial, so both one-sided limits at every knot are included (forces jump at
knots with piecewise-constant snap). At each sample the flat map is evaluated with the
plan's friction model and the **exact** sign of the velocity (not the optimizer's tanh), and
every constraint is checked:

* trolley travel x_t, y_t, rope length L, actuator forces F_x, F_y, F_l, and the payload
  position where the scenario bounds it (``limits.payload_x/y/z``): within their limits up
  to ``rel_tol`` times the largest bound magnitude;
* rope tension positive and z_p'' + g >= ``q_min`` (the flat map's condition);
* obstacle clearance of the **whole rope segment** trolley -> payload (the exact segment
  distance of the obstacle's shape, :func:`drake_crane.shapes.segment_distance`, which
  contains the payload and the paper's N_r rope points) >= safety margin - ``clearance_tol``;
  one row per obstacle whose bounds come within ``FAR`` of the rope's chunk boxes, and one
  row ``clearance[far obstacles]`` for the others, with their bounds' smallest gap (a lower
  bound of their distance: the broad phase of :mod:`drake_crane.shapes.broad`);
* with a friction uncertainty P > 0 (robust plans): the forces F_x, F_y, F_l again for the
  worst dry friction of the band |C~(q) - C(q)| <= P C(q) (rows ``band_force_*``): the
  upper limit against the largest force any C~ of the band needs at that sample, the lower
  limit against the smallest; within ``v_near`` of zero velocity both directions count
  (break-away toward + and toward -), since a trolley that sticks must be able to start
  again either way;
* with a payload-mass range [lo, hi] (plans for every load in it): the forces again at both
  ends (rows ``range_force_*``; with P > 0 at the band's corners, the band's worst forces at
  each end), which suffices because along the plan's flat path every force is affine in the
  payload mass (:func:`drake_crane.flatness.crane_with_payload`); the rope tension at both
  ends too (it is m_p times a factor of the motion);
* rest at start and goal (with an ``initial_state``: the plan's state at t = 0, through the
  flat map, against that state instead of rest), zero final snap, knot-to-knot consistency of the piecewise
  quartic (the discrete dynamics), and knot spacing within 10 % of ``planner.dt`` (for a
  plan longer than ``max_intervals`` x dt: of anything from dt to T / ``max_intervals``,
  :func:`~drake_crane.planning.mesh.knot_spacing`).

The report keeps, per constraint, the worst value, where (interval, sub-sample) and when.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import replace_fields
from ..flatness import crane_with_payload, flat_map
from ..friction import DEFAULT_V_EPS, FrictionLaws, friction_laws
from ..shapes import segment_distance
from ..shapes.broad import lower_bounds, rope_boxes
from ..scenario import PAYLOAD_BOUNDS, Scenario
from .mesh import MAX_INTERVALS, knot_spacing

# [m] beyond the margin: obstacles whose bounds stay this far from the rope share one row.
FAR = 0.05


@dataclass
class CheckResult:
    """The worst sample of one constraint: its ``value`` against its ``bound`` (in ``unit``),
    ``violation`` beyond the bound (<= 0: satisfied with that much slack) against the
    ``tolerance``, at ``time`` [s] in knot ``interval``; ``ok`` when within the tolerance."""

    name: str
    ok: bool
    violation: float  # amount beyond the bound (<= 0: satisfied with that much slack)
    tolerance: float  # allowed violation
    value: float  # the worst value
    bound: float  # the bound it is compared with
    time: float  # [s]
    interval: int
    unit: str = ""  # of the value and the bound
    violation_unit: str | None = None  # of the violation and the tolerance (None: ``unit``)

    def line(self) -> str:
        """One row: the worst value against its bound with the slack (satisfied) or the amount
        beyond it and whether the tolerance covers it; an error row (a deviation whose bound
        is 0) gives the error against its tolerance."""
        status = "ok  " if self.ok else "FAIL"
        unit = f" {self.unit}" if self.unit else ""
        v_unit = unit if self.violation_unit is None else f" {self.violation_unit}"
        where = f"at t = {self.time:.4f} s, interval {self.interval}"
        verdict = "within" if self.ok else "over"
        if self.bound == 0.0 and self.value == self.violation and self.violation_unit is None:
            return (f"  {status} {self.name:<22s} error {abs(self.value):.3g}{unit} ({verdict} the tolerance "
                    f"{self.tolerance:.3g}{unit}) {where}")
        if self.violation <= 0.0:
            margin = f"slack {abs(self.violation):.3g}{v_unit}"
        else:
            margin = (f"{'beyond by' if self.violation_unit is None else 'off by'} {self.violation:.3g}{v_unit}, "
                      f"{verdict} the tolerance {self.tolerance:.3g}{v_unit}")
        return (f"  {status} {self.name:<22s} worst {self.value:+.6g}{unit} vs bound {self.bound:+.6g}{unit} "
                f"({margin}) {where}")


@dataclass
class RecheckReport:
    """The dense re-check of a plan, independent of the optimizer (docs/PLANNING.md).

    Attributes:
        passed: Every row holds within its tolerance.
        checks: One result per row kind (forces, travel, rope, clearance, band and range rows,
            knot spacing): the worst value against its bound, where and when.
        samples: Samples per knot interval.
        model: The friction model checked with.
        friction_uncertainty: The band P of the ``band_force_*`` rows (0: none).
        payload_mass: The ``(lo, hi)`` range [kg] of the ``range_force_*`` rows (None: none).
    """

    passed: bool
    checks: list[CheckResult] = field(default_factory=list)
    samples: int = 0
    model: str = ""
    friction_uncertainty: float = 0.0  # P of the band rows (0: none)
    payload_mass: tuple[float, float] | None = None  # [kg] range of the range rows (None: none)

    def worst(self, name: str) -> CheckResult:
        """The result of the row kind ``name`` (``"force_x"``, ``"clearance"``, ...)."""
        return next(c for c in self.checks if c.name == name)

    @property
    def failures(self) -> list[CheckResult]:
        return [c for c in self.checks if not c.ok]

    def summary(self) -> str:
        band = (f", dry-friction band +-{self.friction_uncertainty:.0%}" if self.friction_uncertainty > 0
                else "")
        head = (f"dense re-check ({self.samples} samples, model {self.model}, exact friction sign{band}): "
                f"{'PASSED' if self.passed else 'FAILED'}")
        lines = [head] + [c.line() for c in self.checks]
        band_rows = [c for c in self.checks if c.name.startswith("band_")]
        if band_rows:
            lines.append("  worst robust force slack: " + ", ".join(
                f"{c.name[len('band_force_'):]} {-c.violation:+.4g} N" for c in band_rows))
        range_rows = [c for c in self.checks if c.name.startswith("range_force_")]
        if range_rows:
            lo, hi = self.payload_mass
            corners = " and the band's corners" if self.friction_uncertainty > 0 else ""
            lines.append(f"  worst force slack over the payload mass {lo:g}-{hi:g} kg (both ends{corners}): "
                         + ", ".join(f"{c.name[len('range_force_'):]} {-c.violation:+.4g} N" for c in range_rows))
        return "\n".join(lines)

    def to_json(self) -> str:
        return json.dumps({"passed": self.passed, "samples": self.samples, "model": self.model,
                           "friction_uncertainty": self.friction_uncertainty,
                           "payload_mass": None if self.payload_mass is None else list(self.payload_mass),
                           "checks": [asdict(c) for c in self.checks]}, sort_keys=True)


def dense_samples(t: np.ndarray, flat: np.ndarray, snap: np.ndarray, sub: int = 10):
    """Times (N, sub+1), interval index and derivatives (N, sub+1, 3, 5) on each closed interval."""
    N = len(snap)
    h = np.diff(t)
    frac = np.arange(sub + 1) / sub
    tau = h[:, None] * frac[None, :]  # (N, S)
    f = flat[:-1].reshape(N, 3, 4)
    s = snap
    p, v, a, j = (f[..., i][:, None, :] for i in range(4))  # (N, 1, 3)
    tt = tau[..., None]
    d = np.empty((N, sub + 1, 3, 5))
    d[..., 0] = p + tt * (v + tt * (a / 2 + tt * (j / 6 + tt * s[:, None] / 24)))
    d[..., 1] = v + tt * (a + tt * (j / 2 + tt * s[:, None] / 6))
    d[..., 2] = a + tt * (j + tt * s[:, None] / 2)
    d[..., 3] = j + tt * s[:, None]
    d[..., 4] = np.broadcast_to(s[:, None, :], (N, sub + 1, 3))
    times = t[:-1, None] + tau
    return times, np.broadcast_to(np.arange(N)[:, None], (N, sub + 1)), d


def band_forces(laws: FrictionLaws, state: np.ndarray, forces_without_friction: np.ndarray,
                uncertainty: float, v_near: float = DEFAULT_V_EPS) -> tuple[np.ndarray, np.ndarray]:
    """(largest, smallest) actuator forces (..., 3) [N] over the dry-friction band.

    ``state`` (..., 10) plant states, ``forces_without_friction`` (..., 3) the flat map's
    forces less its friction; the band is C~ in [max(0, 1 - P) C, (1 + P) C] per axis and
    direction. Exact sign of the velocity, except within ``v_near`` [m/s] of zero, where the
    largest force breaks away toward + and the smallest toward -.
    """
    P = float(uncertainty)
    big, small = 1.0 + P, max(0.0, 1.0 - P)
    up, lo = [], []
    for a, law in enumerate(laws.axes):
        q, v = state[..., 2 * a], state[..., 2 * a + 1]
        c_pos, c_neg = law.dry_bounds(q)
        viscous = np.where(v > 0, law.viscous_pos, law.viscous_neg) * v
        moving_pos, moving_neg = v > v_near, v < -v_near
        up.append(viscous + np.where(moving_neg, -small * c_neg, big * c_pos))
        lo.append(viscous + np.where(moving_pos, small * c_pos, -big * c_neg))
    return (forces_without_friction + np.stack(up, axis=-1),
            forces_without_friction + np.stack(lo, axis=-1))


def clearance_checks(scenario: Scenario, trolley: np.ndarray, payload: np.ndarray, times: np.ndarray,
                     intervals: np.ndarray, clearance_tol: float,
                     clearance_margin: np.ndarray | None = None) -> list[CheckResult]:
    """The rope segment's clearance rows at the samples (trolley, payload (..., 3) [m] at
    ``times`` [s] of ``intervals``): one per obstacle within ``FAR`` beyond the margin of the
    rope's chunk boxes (exact distance), one for all the others (their bounds' gap).
    ``clearance_margin`` (intervals, obstacles) [m]: the clearance required in each knot
    interval from each obstacle (None: the safety margin throughout)."""
    margin = scenario.planner.safety_margin
    checks = []
    bound = lower_bounds(scenario.obstacles, *rope_boxes(trolley.reshape(-1, 3), payload.reshape(-1, 3)))
    far = bound > margin + FAR
    if far.any():
        k = int(np.argmin(np.where(far, bound, np.inf)))
        checks.append(CheckResult(f"clearance[far obstacles ({int(far.sum())})]", True, float(margin - bound[k]),
                                  clearance_tol, float(bound[k]), margin, 0.0, 0, "m"))
    for k, obstacle in enumerate(scenario.obstacles):
        if far[k]:
            continue
        dist, _ = segment_distance(obstacle, trolley, payload)
        if clearance_margin is None:
            need = np.full(dist.shape, margin)
            i = np.unravel_index(int(np.argmin(dist)), dist.shape)
        else:
            need = np.asarray(clearance_margin, float)[intervals, k]
            i = np.unravel_index(int(np.argmax(need - dist)), dist.shape)
        label = obstacle.name or f"obstacles[{k}]"
        checks.append(CheckResult(f"clearance[{label}]", bool(dist[i] >= need[i] - clearance_tol),
                                  float(need[i] - dist[i]), clearance_tol, float(dist[i]), float(need[i]),
                                  float(times[i]), int(intervals[i]), "m"))
    return checks


@dataclass(frozen=True)
class RecheckOptions:
    """What :func:`recheck` checks and how strictly."""

    sub: int = 10  # sub-intervals sampled per knot interval
    rel_tol: float = 1e-3  # limits: tolerance relative to the largest bound magnitude
    clearance_tol: float = 1e-3  # clearance below the safety margin tolerated [m]
    q_min_fraction: float = 0.25  # z_p'' + g >= q_min_fraction * g
    rest_tol: float = 1e-6  # rest, start-state and final-snap errors [SI]
    friction_uncertainty: float = 0.0  # P of the dry-friction band (0: no band rows)
    payload_mass: tuple[float, float] | None = None  # (lo, hi) [kg] of the range rows
    max_intervals: int = MAX_INTERVALS  # the knot-spacing check's longest mesh
    initial_state: np.ndarray | None = None  # (10,) the state the plan must start from
    # (N, obstacles) [m]: the clearance required per knot interval and obstacle (None: the
    # safety margin throughout; a replan from within the margin ramps it up)
    clearance_margin: np.ndarray | None = None


class _Checks:
    """The report's rows, collected in order; the dense samples' times and intervals say
    where each worst value is."""

    def __init__(self, times: np.ndarray, intervals: np.ndarray, rel_tol: float):
        self.times, self.intervals, self.rel_tol = times, intervals, rel_tol
        self.rows: list[CheckResult] = []

    def limit(self, name: str, values: np.ndarray, lo: float, hi: float, unit: str,
              lower_values: np.ndarray | None = None) -> None:
        """Worst of ``values`` against [lo, hi] (``lower_values`` against lo, if given)."""
        low = values if lower_values is None else lower_values
        tol = self.rel_tol * max(abs(b) for b in (lo, hi) if np.isfinite(b))  # (an infinite bound gave tol = inf)
        viol = np.maximum(values - hi, lo - low)
        i = np.unravel_index(int(np.argmax(viol)), viol.shape)
        upper = values[i] - hi >= lo - low[i]
        bound = hi if upper else lo
        values = values if upper else low
        self.rows.append(CheckResult(name, bool(viol[i] <= tol), float(viol[i]), tol, float(values[i]),
                                     float(bound), float(self.times[i]), int(self.intervals[i]), unit))


def _force_checks(checks: _Checks, scenario: Scenario, laws: FrictionLaws, d: np.ndarray, fm,
                  opt: RecheckOptions) -> np.ndarray:
    """The force rows (nominal, band, mass range); returns the smallest rope tension over the
    payload masses checked [N]."""
    lim, crane, st = scenario.limits, scenario.crane, fm.state
    checks.limit("force_x", fm.forces[..., 0], *lim.force_x, "N")
    checks.limit("force_y", fm.forces[..., 1], *lim.force_y, "N")
    checks.limit("force_hoist", fm.forces[..., 2], *lim.force_hoist, "N")
    if opt.friction_uncertainty > 0:
        f_up, f_lo = band_forces(laws, st, fm.forces - fm.friction, opt.friction_uncertainty)
        for a, name in enumerate(("force_x", "force_y", "force_hoist")):
            checks.limit(f"band_{name}", f_up[..., a], *getattr(lim, name), "N", lower_values=f_lo[..., a])
    tension = np.asarray(fm.tension, float)
    if opt.payload_mass is not None:
        ups, lows = [], []
        for m in opt.payload_mass:
            fm_m = flat_map(crane_with_payload(crane, m), laws, d, smooth=False)
            if opt.friction_uncertainty > 0:
                f_up, f_lo = band_forces(laws, st, fm_m.forces - fm_m.friction, opt.friction_uncertainty)
            else:
                f_up, f_lo = fm_m.forces, fm_m.forces
            ups.append(f_up)
            lows.append(f_lo)
            tension = np.minimum(tension, np.asarray(fm_m.tension, float))
        f_up, f_lo = np.maximum(*ups), np.minimum(*lows)
        for a, name in enumerate(("force_x", "force_y", "force_hoist")):
            checks.limit(f"range_{name}", f_up[..., a], *getattr(lim, name), "N", lower_values=f_lo[..., a])
    return tension


def _end_checks(scenario: Scenario, t: np.ndarray, flat: np.ndarray, snap: np.ndarray, st: np.ndarray,
                d: np.ndarray, opt: RecheckOptions) -> list[CheckResult]:
    """Rest to rest (or from ``initial_state``), zero final snap, knot continuity, knot spacing."""
    checks = []
    rest_tol = opt.rest_tol
    start = np.zeros(12)
    goal = np.zeros(12)
    start[[0, 4, 8]] = scenario.start
    goal[[0, 4, 8]] = scenario.goal
    err_start = float(np.max(np.abs(flat[0] - start)))
    err_goal = float(np.max(np.abs(flat[-1] - goal)))
    err_snap = float(np.max(np.abs(snap[-1])))
    T = float(t[-1])
    flat_error = "(SI)"  # the largest error over the flat state: m, m/s, m/s^2, m/s^3
    if opt.initial_state is None:
        checks.append(CheckResult("rest_start", err_start <= rest_tol, err_start, rest_tol, err_start, 0.0, 0.0,
                                  0, flat_error))
    else:
        err = float(np.max(np.abs(st[0, 0] - np.asarray(opt.initial_state, float))))
        checks.append(CheckResult("start_state", err <= rest_tol, err, rest_tol, err, 0.0, 0.0, 0, "(SI)"))
    checks.append(CheckResult("rest_goal", err_goal <= rest_tol, err_goal, rest_tol, err_goal, 0.0, T,
                              len(snap) - 1, flat_error))
    checks.append(CheckResult("final_snap", err_snap <= rest_tol, err_snap, rest_tol, err_snap, 0.0, T,
                              len(snap) - 1, "m/s^4"))
    # Continuity of the piecewise quartic: the end of interval k is knot k+1.
    end = d[:, -1, :, :4].reshape(len(snap), 12)
    scale = np.maximum(1.0, np.abs(flat[1:]))
    cont = np.abs(end - flat[1:]) / scale
    i = int(np.argmax(np.max(cont, axis=1)))
    cont_max = float(np.max(cont))
    checks.append(CheckResult("knot_continuity", cont_max <= 1e-6, cont_max, 1e-6, cont_max, 0.0,
                              float(t[i + 1]), i, "relative"))
    h = np.diff(t)
    # Within 10 % of [dt, knot_spacing(T)] (one value, dt, unless the plan is long).
    lo, hi = scenario.planner.dt, knot_spacing(scenario.planner.dt, float(t[-1] - t[0]), opt.max_intervals)
    dev = float(max(np.max((lo - h) / lo), np.max((h - hi) / hi)))
    checks.append(CheckResult("knot_spacing", dev <= 0.10, dev, 0.10, float(np.mean(h)), hi, 0.0, 0, "s",
                              "relative"))
    return checks


def recheck(scenario: Scenario, model: str, t: np.ndarray, flat: np.ndarray, snap: np.ndarray,
            options: RecheckOptions | None = None, **changes) -> RecheckReport:
    """Check every constraint of the plan (t, flat, snap) densely; see the module docstring.

    ``options`` (:class:`RecheckOptions`), with ``changes`` to its fields by name. Its
    ``friction_uncertainty`` P adds the robust force rows (``band_force_*``) of the band
    |C~ - C| <= P C of the plan's own ``model``; ``payload_mass`` (lo, hi) [kg] the force rows
    at both ends of the mass range (``range_force_*``, with the band's corners if P > 0).
    ``initial_state`` (10,): the crane state the plan must start from (row ``start_state``:
    the largest difference of the 10 values [m, m/s, rad, rad/s] at most ``rest_tol``) instead
    of rest at the scenario's start (row ``rest_start``)."""
    opt = replace_fields(options or RecheckOptions(), changes, "re-check")
    laws = friction_laws(scenario, model)
    crane = scenario.crane
    lim = scenario.limits
    times, intervals, d = dense_samples(np.asarray(t, float), np.asarray(flat, float),
                                        np.asarray(snap, float), opt.sub)
    fm = flat_map(crane, laws, d, smooth=False)
    st = fm.state
    checks = _Checks(times, intervals, opt.rel_tol)
    checks.limit("trolley_x", st[..., 0], *lim.trolley_x, "m")
    checks.limit("trolley_y", st[..., 2], *lim.trolley_y, "m")
    checks.limit("rope_length", st[..., 4], *lim.rope_length, "m")
    for a, name in enumerate(PAYLOAD_BOUNDS):  # the optional payload workspace
        if getattr(lim, name) is not None:
            checks.limit(name, d[..., a, 0], *getattr(lim, name), "m")
    tension = _force_checks(checks, scenario, laws, d, fm, opt)
    q_min = opt.q_min_fraction * crane.gravity
    qz = d[..., 2, 2] + crane.gravity
    checks.limit("z_acc_plus_g", qz, q_min, np.inf, "m/s^2")
    rows = checks.rows
    i = np.unravel_index(int(np.argmin(tension)), tension.shape)
    rows.append(CheckResult("rope_tension", bool(tension[i] > 0), float(-tension[i]), 0.0,
                            float(tension[i]), 0.0, float(times[i]), int(intervals[i]), "N"))
    trolley = np.stack([st[..., 0], st[..., 2], np.zeros_like(st[..., 0])], axis=-1)
    rows += clearance_checks(scenario, trolley, d[..., 0], times, intervals, opt.clearance_tol,
                             opt.clearance_margin)
    rows += _end_checks(scenario, np.asarray(t), np.asarray(flat), np.asarray(snap), st, d, opt)
    return RecheckReport(passed=all(c.ok for c in rows), checks=rows, samples=int(times.size),
                         model=laws.model.value, friction_uncertainty=float(opt.friction_uncertainty),
                         payload_mass=None if opt.payload_mass is None else tuple(float(m) for m in opt.payload_mass))
