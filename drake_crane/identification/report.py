"""The fit report (text) and the figure of the identified curves against the binned data."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..files import _write_atomic, versions  # noqa: E402
from ..scenario import Scenario, polynomial, scenario_to_text  # noqa: E402
from .fitting import BINS, COORDINATE, Identification  # noqa: E402
from .motion import FrictionSamples  # noqa: E402


def report_text(identification: Identification, samples: list[FrictionSamples]) -> str:
    """Per log what was assumed, per axis and direction the samples, travel covered,
    parameters and residual RMS."""
    lines = []
    for s in samples:
        notes = []
        if not s.angles_logged:
            notes.append("angles not logged: swing reconstructed from eqs. (4)-(5), from rest at the first sample")
        if s.resampled:
            notes.append(f"resampled to a uniform {s.t[1] - s.t[0]:.4g} s step")
        dt = s.t[1] - s.t[0]
        lines.append(f"log {s.source}: {len(s.t)} samples, {s.t[-1] - s.t[0]:.1f} s, smoothing window "
                     f"{s.window} samples ({s.window * dt:.3g} s)" + ("; " + "; ".join(notes) if notes else ""))
    lines.append(f"{'axis':<6}{'dir':<5}{'slip samples':>13}{'covered [m]':>16}{'of travel':>11}"
                 f"{'viscous [N s/m]':>17}{'dry [N]':>16}{'residual rms [N]':>18}")
    for name, fits in identification.fits.items():
        lo, hi = identification.travel[name]
        for sign, fit in fits.items():
            p = np.linspace(*fit.covered, 101)
            dry = polynomial(np.asarray(fit.dry), p)
            dry_text = f"{dry.min():.3f}..{dry.max():.3f}" if name != "hoist" else f"{fit.dry[0]:.3f}"
            lines.append(f"{name:<6}{'+' if sign > 0 else '-':<5}{fit.samples:>13}"
                         f"{fit.covered[0]:>8.3f}..{fit.covered[1]:<6.3f}{100 * fit.coverage:>10.0f}%"
                         f"{fit.viscous:>17.3f}{dry_text:>16}{fit.residual_rms:>18.4f}")
    return "\n".join(lines)


def binned(position: np.ndarray, values: np.ndarray, lo: float, hi: float, bins: int = BINS
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, mean, standard deviation) of ``values`` in equal position bins (NaN if empty)."""
    edges = np.linspace(lo, hi, bins + 1)
    which = np.clip(np.digitize(position, edges) - 1, 0, bins - 1)
    mean = np.full(bins, np.nan)
    std = np.full(bins, np.nan)
    for b in range(bins):
        v = values[which == b]
        if len(v):
            mean[b], std[b] = v.mean(), v.std()
    return 0.5 * (edges[:-1] + edges[1:]), mean, std


def figure_png(identification: Identification, prior: Scenario) -> bytes:
    """PNG bytes: per travel axis the identified C_pos(p), C_neg(p) against the binned dry
    part of the slip samples (|f| - D |v|) and the prior; for the hoist f against v."""
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 3.8))
    colors = {1: "tab:orange", -1: "tab:blue"}
    for ax, name in zip(axes[:2], ("x", "y")):
        lo, hi = identification.travel[name]
        grid = np.linspace(lo, hi, 200)
        prior_axis = getattr(prior.crane.friction, name)
        for sign, fit in identification.fits[name].items():
            word = "C_pos (v > 0)" if sign > 0 else "C_neg (v < 0)"
            dry_data = sign * fit.friction - fit.viscous * np.abs(fit.velocity)
            centres, mean, std = binned(fit.position, dry_data, lo, hi)
            ax.errorbar(centres, mean, yerr=std, fmt="o", ms=3, color=colors[sign], alpha=0.7,
                        label=f"binned data {'+' if sign > 0 else '-'}")
            ax.plot(grid, polynomial(np.asarray(fit.dry), grid), color=colors[sign], label=f"identified {word}")
            prior_c = prior_axis.dry_pos if sign > 0 else prior_axis.dry_neg
            ax.plot(grid, polynomial(np.asarray(prior_c, float), grid), "--", color=colors[sign], lw=0.8,
                    label=f"scenario {'+' if sign > 0 else '-'}")
        ax.set_xlabel(f"{COORDINATE[('x', 'y').index(name)]} [m]")
        ax.set_ylabel("dry friction magnitude [N]")
        ax.set_title(f"{name}: dry friction over the travel")
        ax.legend(fontsize=7)
    ax = axes[2]
    fits = identification.fits["hoist"]
    v = np.concatenate([f.velocity for f in fits.values()])
    f = np.concatenate([f.friction for f in fits.values()])
    top = float(np.max(np.abs(v)))
    centres, mean, std = binned(v, f, -top, top, 2 * BINS)
    ax.errorbar(centres, mean, yerr=std, fmt="o", ms=3, color="tab:green", alpha=0.7, label="binned data")
    fit = fits[1]
    for sign in (1, -1):
        vs = np.linspace(0.0, sign * top, 50)
        ax.plot(vs, fit.viscous * vs + sign * fit.dry[0], color="tab:green",
                label="identified" if sign > 0 else None)
        h = prior.crane.friction.hoist
        ax.plot(vs, h.viscous * vs + sign * h.dry, "--", color="tab:green", lw=0.8,
                label="scenario" if sign > 0 else None)
    ax.set_xlabel("L' [m/s]")
    ax.set_ylabel("f_l [N]")
    ax.set_title("hoist: friction against rope speed")
    ax.legend(fontsize=7)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()


def write_png(path: str | Path, data: bytes) -> Path:
    """Write PNG bytes atomically."""
    return _write_atomic(path, lambda out: out.write(data), "wb")


def identified_scenario_text(scenario, identification, logs: list[str]) -> str:
    """YAML of ``scenario`` with the identified friction, headed by its provenance."""
    crane = dataclasses.replace(scenario.crane, friction=identification.friction())
    text = scenario_to_text(dataclasses.replace(scenario, crane=crane))
    header = [f"# crane.friction identified by 'drake-crane identify' (docs/IDENTIFICATION.md) from "
              f"{', '.join(logs)}", f"# on the scenario {scenario.name or '(unnamed)'}; versions: "
              f"{json.dumps(versions(), sort_keys=True)}"]
    return "\n".join(header) + "\n" + text
