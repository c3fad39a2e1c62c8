"""Least-squares fit of the complete friction model (CM) to friction samples of slip phases.

Slip samples: |v| > ``v_slip`` and no sample with |v| <= v_slip within half a smoothing
window (the smoothing blurs break-away and re-stick, so their neighbourhood is left out).
Stick phases are not used (their friction is a reaction force, only bounded by the dry
friction).

Model per travel axis (x, y) and direction, linear in the parameters:

    v > 0:  f =  D+ v + C_pos(p),      v < 0:  f = D- v - C_neg(p),

C a 4th-order polynomial of the axis position p, fitted in a Legendre basis over the travel
(well conditioned) and written as monomial coefficients c0..c4 (FORMAT.md). The hoist:
f = D_l v + C_l sign(v), both directions together. ``scipy.optimize.lsq_linear`` with
D >= 0 (and C_l >= 0).

Checks before fitting (each a :class:`LogError`, exit 2): every axis slips in both
directions (``MIN_SLIP_SAMPLES``), and on x and y each direction covers at least
``min_coverage`` of the travel (the fraction of ``BINS`` equal bins holding at least
``MIN_BIN_SAMPLES`` slip samples). After fitting, a dry polynomial negative anywhere on the
travel (extrapolated beyond the covered part) is also refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import minimum_filter1d
from scipy.optimize import lsq_linear

from ..scenario import AxisFriction, Friction, HoistFriction, Scenario, polynomial
from .log import LogError
from .motion import FrictionSamples

V_SLIP = 0.005  # [m/s]
MIN_SLIP_SAMPLES = 100
BINS = 20
MIN_BIN_SAMPLES = 5
MIN_COVERAGE = 0.8
DEGREE = 4
AXIS_NAMES = ("x", "y", "hoist")
COORDINATE = ("x_t", "y_t", "L")
DIRECTIONS = ((1, "positive"), (-1, "negative"))


@dataclass
class DirectionFit:
    """The fit of one axis in one direction: samples used, covered range [m], coverage
    fraction, viscous coefficient [N s/m], dry coefficients c0..c4 [N], residual RMS [N]."""

    samples: int
    covered: tuple[float, float]
    coverage: float
    viscous: float
    dry: tuple[float, ...]
    residual_rms: float
    position: np.ndarray = field(repr=False)  # slip samples used [m]
    velocity: np.ndarray = field(repr=False)  # [m/s]
    friction: np.ndarray = field(repr=False)  # [N]


@dataclass
class Identification:
    """The identified friction, per axis (x, y, hoist) and direction (+1, -1)."""

    fits: dict[str, dict[int, DirectionFit]]
    travel: dict[str, tuple[float, float]]

    def friction(self) -> Friction:
        """The scenario's ``crane.friction`` section of the identified model."""
        def axis(name: str) -> AxisFriction:
            pos, neg = self.fits[name][1], self.fits[name][-1]
            return AxisFriction(viscous_pos=pos.viscous, viscous_neg=neg.viscous,
                                dry_pos=list(pos.dry), dry_neg=list(neg.dry))

        hoist = self.fits["hoist"][1]
        return Friction(x=axis("x"), y=axis("y"), hoist=HoistFriction(viscous=hoist.viscous, dry=hoist.dry[0]))


def slip_masks(samples: FrictionSamples, v_slip: float = V_SLIP) -> np.ndarray:
    """(M, 3, 2) booleans: sample slips in axis k, direction + (0) / - (1), away from stops."""
    half = samples.window // 2
    out = np.zeros(samples.qd.shape + (2,), bool)
    for k in range(3):
        v = samples.qd[:, k]
        for j, sign in enumerate((1.0, -1.0)):
            moving = (sign * v > v_slip).astype(np.uint8)
            out[:, k, j] = minimum_filter1d(moving, 2 * half + 1, mode="constant", cval=0).astype(bool)
    return out


def _coverage(p: np.ndarray, lo: float, hi: float) -> float:
    counts, _ = np.histogram(np.clip(p, lo, hi), bins=BINS, range=(lo, hi))
    return float(np.mean(counts >= MIN_BIN_SAMPLES))


def _legendre(p: np.ndarray, lo: float, hi: float) -> np.ndarray:
    xi = (2.0 * p - lo - hi) / (hi - lo)
    return np.polynomial.legendre.legvander(xi, DEGREE)


def _to_monomial(legendre: np.ndarray, lo: float, hi: float) -> tuple[float, ...]:
    poly = np.polynomial.Legendre(legendre, domain=[lo, hi]).convert(kind=np.polynomial.Polynomial)
    coefficients = np.zeros(DEGREE + 1)
    coefficients[:len(poly.coef)] = poly.coef
    return tuple(float(c) for c in coefficients)


def identify(scenario: Scenario, samples: list[FrictionSamples], *, v_slip: float = V_SLIP,
             min_coverage: float = MIN_COVERAGE) -> Identification:
    """Fit the CM friction of ``scenario``'s crane to the slip samples of all logs."""
    lim = scenario.limits
    travel = {"x": tuple(lim.trolley_x), "y": tuple(lim.trolley_y), "hoist": tuple(lim.rope_length)}
    masks = [slip_masks(s, v_slip) for s in samples]
    sources = ", ".join(s.source for s in samples)
    pooled = {}
    for k, name in enumerate(AXIS_NAMES):
        for j, (sign, word) in enumerate(DIRECTIONS):
            p = np.concatenate([s.q[m[:, k, j], k] for s, m in zip(samples, masks)])
            v = np.concatenate([s.qd[m[:, k, j], k] for s, m in zip(samples, masks)])
            f = np.concatenate([s.friction[m[:, k, j], k] for s, m in zip(samples, masks)])
            if len(p) < MIN_SLIP_SAMPLES:
                raise LogError(f"{name}: never slips in the {word} direction ({len(p)} samples with "
                               f"{COORDINATE[k]}' {'>' if sign > 0 else '<'} {sign * v_slip:g} m/s away from "
                               f"stops; at least {MIN_SLIP_SAMPLES} are needed)", source=sources)
            lo, hi = travel[name]
            if name != "hoist":
                coverage = _coverage(p, lo, hi)
                if coverage < min_coverage:
                    raise LogError(f"{name}: {word} direction covers {p.min():.2f}..{p.max():.2f} m of the "
                                   f"travel {lo:g}..{hi:g} m ({100 * coverage:.0f} % of {BINS} bins; at "
                                   f"least {100 * min_coverage:.0f} % needed)", source=sources)
            pooled[name, sign] = (p, v, f)
    fits: dict[str, dict[int, DirectionFit]] = {name: {} for name in AXIS_NAMES}
    for name in ("x", "y"):
        lo, hi = travel[name]
        for sign, word in DIRECTIONS:
            p, v, f = pooled[name, sign]
            A = np.column_stack([v, sign * _legendre(p, lo, hi)])
            solution = lsq_linear(A, f, bounds=([0.0] + [-np.inf] * (DEGREE + 1), np.inf))
            residual = f - A @ solution.x
            dry = _to_monomial(solution.x[1:], lo, hi)
            grid = np.linspace(lo, hi, 2001)
            values = polynomial(np.asarray(dry), grid)
            if values.min() < 0.0:
                where = grid[np.argmin(values)]
                field = "dry_pos" if sign > 0 else "dry_neg"
                raise LogError(f"{name}: the identified dry friction {field} is negative ({values.min():.3g} N) at "
                               f"{COORDINATE[AXIS_NAMES.index(name)]} = "
                               f"{where:.3g} m, outside the covered {p.min():.2f}..{p.max():.2f} m; cover more "
                               "of the travel", source=sources)
            fits[name][sign] = DirectionFit(
                samples=len(p), covered=(float(p.min()), float(p.max())), coverage=_coverage(p, lo, hi),
                viscous=float(solution.x[0]), dry=dry, residual_rms=float(np.sqrt(np.mean(residual ** 2))),
                position=p, velocity=v, friction=f)
    # Hoist: one viscous and one dry coefficient for both directions.
    parts = [pooled["hoist", sign] for sign, _ in DIRECTIONS]
    v = np.concatenate([pt[1] for pt in parts])
    f = np.concatenate([pt[2] for pt in parts])
    A = np.column_stack([v, np.sign(v)])
    solution = lsq_linear(A, f, bounds=([0.0, 0.0], np.inf))
    D, C = (float(c) for c in solution.x)
    for (sign, _), (p, vs, fs) in zip(DIRECTIONS, parts):
        residual = fs - (D * vs + C * sign)
        fits["hoist"][sign] = DirectionFit(
            samples=len(p), covered=(float(p.min()), float(p.max())),
            coverage=_coverage(p, *travel["hoist"]), viscous=D, dry=(C, 0.0, 0.0, 0.0, 0.0),
            residual_rms=float(np.sqrt(np.mean(residual ** 2))), position=p, velocity=vs, friction=fs)
    return Identification(fits=fits, travel=travel)


PRIOR_ECHO = 0.01  # an identified model this close to the scenario's (relative) is the prior restated


def change_from(prior: Friction, identification: Identification) -> float:
    """The largest relative difference between the identified friction and ``prior``: over
    the viscous coefficients and the dry functions (sampled over each axis's travel, relative
    to the prior's largest value there). Near 0 means the logs only restate ``prior``, e.g.
    the ``excite`` table itself, whose forces are the feedforward computed from it."""
    fitted = identification.friction()
    changes = []
    for name in ("x", "y"):
        a, b = getattr(prior, name), getattr(fitted, name)
        p = np.linspace(*identification.travel[name], 101)
        for sign in ("pos", "neg"):
            va, vb = getattr(a, f"viscous_{sign}"), getattr(b, f"viscous_{sign}")
            changes.append(abs(vb - va) / max(abs(va), 1e-12))
            ca, cb = (polynomial(np.asarray(getattr(f, f"dry_{sign}"), float), p) for f in (a, b))
            changes.append(float(np.max(np.abs(cb - ca)) / max(float(np.max(np.abs(ca))), 1e-12)))
    for key in ("viscous", "dry"):
        va, vb = getattr(prior.hoist, key), getattr(fitted.hoist, key)
        changes.append(abs(vb - va) / max(abs(va), 1e-12))
    return max(changes)
