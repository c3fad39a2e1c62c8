"""The study's figures (matplotlib), each written as PNG and SVG.

Sized for a paper column (~3.5 in wide per panel column), labelled axes with units, one
colour per friction model throughout: CM blue, SM orange, NFM red.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402

from ..friction import friction_laws  # noqa: E402
from ..models import MODELS  # noqa: E402
from ..files import Plan, Simulation, write_bytes_atomic  # noqa: E402
from ..scenario import Scenario, polynomial  # noqa: E402
from ..shapes import outline  # noqa: E402
from ..simulation.metrics import box_clearances  # noqa: E402
from ..visualization.style import MODEL_COLORS  # noqa: E402

BOX_COLOR = "#7f7f7f"
plt.rcParams.update({"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "legend.fontsize": 7,
                     "xtick.labelsize": 7, "ytick.labelsize": 7, "figure.dpi": 150})


def _save(fig, path: Path, tight: bool = True) -> list[Path]:
    """Write ``fig`` as PNG and SVG next to ``path`` (laid out tightly unless ``tight=False``),
    each atomically: a Ctrl-C while drawing leaves no half-written picture."""
    if tight:
        fig.tight_layout()
    out = [path.with_suffix(".png"), path.with_suffix(".svg")]
    for p in out:
        picture = io.BytesIO()
        fig.savefig(picture, format=p.suffix[1:])
        write_bytes_atomic(p, picture.getvalue())
    plt.close(fig)
    return out


def _boxes(ax, scenario: Scenario, axes: tuple[int, int]) -> None:
    """Obstacles projected on the plane of coordinates ``axes`` (0 x, 1 y, 2 z)."""
    for obstacle in scenario.obstacles:
        corners = outline(obstacle, axes)
        ax.add_patch(Polygon(corners, closed=True, facecolor=BOX_COLOR, alpha=0.35, edgecolor="k", lw=0.6))
        middle = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
        ax.text(middle[0], middle[1], obstacle.name, ha="center", va="center", fontsize=6)


def _markers(ax, scenario: Scenario, axes: tuple[int, int]) -> None:
    s, g = np.asarray(scenario.start), np.asarray(scenario.goal)
    ax.plot(s[axes[0]], s[axes[1]], "go", ms=4, label="start")
    ax.plot(g[axes[0]], g[axes[1]], "k*", ms=6, label="goal")


def _views(ncols_rows=(1, 2), figsize=(7.0, 3.0)):
    fig, axs = plt.subplots(*ncols_rows, figsize=figsize, squeeze=False)
    return fig, axs


def _legend(ax) -> None:
    """A legend of ``ax``'s labelled lines, if it has any (a panel whose series are all empty,
    e.g. stop times in a sweep where no run stops, gets none instead of a warning)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", framealpha=0.8)


def _label_views(ax_top, ax_side, scenario: Scenario) -> None:
    lim = scenario.limits
    ax_top.set_xlabel("x [m]")
    ax_top.set_ylabel("y [m]")
    ax_top.set_xlim(lim.trolley_x[0] - 0.02, lim.trolley_x[1] + 0.02)
    ax_top.set_ylim(lim.trolley_y[0] - 0.02, lim.trolley_y[1] + 0.02)
    ax_top.set_aspect("equal")
    ax_top.set_title("top view")
    ax_side.set_xlabel("x [m]")
    ax_side.set_ylabel("z [m]")
    ax_side.set_xlim(lim.trolley_x[0] - 0.02, lim.trolley_x[1] + 0.02)
    ax_side.set_ylim(-lim.rope_length[1] - 0.05, 0.02)
    ax_side.set_aspect("equal")
    ax_side.set_title("side view")


def guess_vs_optimized(scenario: Scenario, plan: Plan, path: Path) -> list[Path]:
    """Paper Fig. 4: RRT* initial guess vs optimized payload and trolley paths."""
    fig, axs = _views()
    top, side = axs[0]
    guess = np.asarray(plan.extras.get("guess_flat", np.empty((0, 12))))
    for ax, (i, j) in ((top, (0, 1)), (side, (0, 2))):
        _boxes(ax, scenario, (i, j))
        if len(guess):
            ax.plot(guess[:, 4 * i], guess[:, 4 * j], "--", color="0.35", lw=1.0, label="initial guess")
        ax.plot(plan.flat[:, 4 * i], plan.flat[:, 4 * j], "-", color=MODEL_COLORS.get(plan.model, "C0"),
                lw=1.4, label=f"payload ({plan.model})")
        trolley = np.stack([plan.states[:, 0], plan.states[:, 2], np.zeros(len(plan.t))], axis=1)
        ax.plot(trolley[:, i], trolley[:, j], ":", color="k", lw=1.0, label="trolley")
        _markers(ax, scenario, (i, j))
    _label_views(top, side, scenario)
    _legend(top)
    fig.suptitle(f"{scenario.name}: initial guess and optimized trajectory", fontsize=8)
    return _save(fig, path)


def forces(scenario: Scenario, simulations: dict[str, Simulation], path: Path) -> list[Path]:
    """Paper Fig. 5: planned u_ff vs simulated u_ff + u_fb (saturated) per model and axis."""
    models = [m for m in MODELS if m in simulations]
    fig, axs = plt.subplots(len(models), 3, figsize=(7.0, 1.7 * len(models) + 0.4), squeeze=False,
                            sharex=True)
    lower, upper = scenario.limits.force_bounds()
    names = ("$F_x$ [N]", "$F_y$ [N]", "$F_l$ [N]")
    for r, model in enumerate(models):
        sim = simulations[model]
        u_ff = np.asarray(sim.extras["u_ff"])
        for k in range(3):
            ax = axs[r, k]
            ax.plot(sim.t, u_ff[:, k], "--", color="k", lw=0.9, label="planned $u_{ff}$")
            ax.plot(sim.t, sim.forces[:, k], "-", color=MODEL_COLORS[model], lw=1.0,
                    label="simulated $u_{ff}+u_{fb}$")
            ax.axhline(lower[k], color="0.5", lw=0.6, ls=":")
            ax.axhline(upper[k], color="0.5", lw=0.6, ls=":")
            ax.set_ylabel(f"{model}: {names[k]}")
            if r == len(models) - 1:
                ax.set_xlabel("t [s]")
    _legend(axs[0, 0])
    fig.suptitle(f"{scenario.name}: planned vs simulated actuator forces (limits dotted)", fontsize=8)
    return _save(fig, path)


def colliding_samples(scenario: Scenario, states: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """Mask (M,) of samples where the payload or any rope point is inside a box (the
    simulation metrics' own clearances; the rope's last point is the payload)."""
    hit = np.zeros(len(states), dtype=bool)
    for _, _, rope in box_clearances(scenario, states, payload):
        hit |= rope < 0
    return hit


def trajectories(scenario: Scenario, plans: dict[str, Plan], simulations: dict[str, Simulation],
                 path: Path) -> list[Path]:
    """Paper Fig. 6: planned vs simulated payload paths per model, collisions marked."""
    models = [m for m in MODELS if m in simulations]
    fig, axs = plt.subplots(len(models), 2, figsize=(7.0, 2.6 * len(models)), squeeze=False)
    for r, model in enumerate(models):
        sim, plan = simulations[model], plans[model]
        hit = colliding_samples(scenario, sim.states, sim.payload)
        for c, (i, j) in enumerate(((0, 1), (0, 2))):
            ax = axs[r, c]
            _boxes(ax, scenario, (i, j))
            ax.plot(plan.flat[:, 4 * i], plan.flat[:, 4 * j], "--", color="k", lw=0.9, label="planned")
            ax.plot(sim.payload[:, i], sim.payload[:, j], "-", color=MODEL_COLORS[model], lw=1.1,
                    label="simulated")
            if hit.any():
                ax.plot(sim.payload[hit, i], sim.payload[hit, j], "x", color="red", ms=3,
                        label=f"collision ({hit.sum()} samples)")
            _markers(ax, scenario, (i, j))
        _label_views(axs[r, 0], axs[r, 1], scenario)
        axs[r, 0].set_title(f"{model}: top view")
        axs[r, 1].set_title(f"{model}: side view")
        _legend(axs[r, 0])
    fig.suptitle(f"{scenario.name}: planned (target) vs simulated payload", fontsize=8)
    return _save(fig, path)


def friction_profiles(scenario: Scenario, profiles: Sequence[dict], path: Path) -> list[Path]:
    """Paper Fig. 7: randomized dry-friction profiles vs nominal CM and the SM constant.

    ``profiles``: dicts from ``simulation.uncertainty.dry_profiles`` plus ``"variation"``.
    """
    cm = friction_laws(scenario, "CM")
    sm = friction_laws(scenario, "SM")
    fig, axs = plt.subplots(2, 2, figsize=(7.0, 4.4), sharex="col")
    cmap = plt.get_cmap("viridis")
    pmax = max([p["variation"] for p in profiles] + [1e-9])
    for c, (axis, law, sm_law, lim) in enumerate((("x", cm.x, sm.x, scenario.limits.trolley_x),
                                                  ("y", cm.y, sm.y, scenario.limits.trolley_y))):
        q = np.linspace(lim[0], lim[1], 201)
        for r, (direction, coeffs) in enumerate((("pos", law.dry_pos), ("neg", law.dry_neg))):
            ax = axs[r, c]
            for prof in profiles:
                ax.plot(prof[f"{axis}_position"], prof[f"{axis}_dry_{direction}"], lw=0.5, alpha=0.6,
                        color=cmap(prof["variation"] / pmax))
            ax.plot(q, polynomial(np.asarray(coeffs), q), "k-", lw=1.6, label="nominal (CM)")
            ax.axhline(sm_law.dry_pos[0], color="0.5", ls=":", lw=1.4, label="simplified (SM)")
            sign = "+" if direction == "pos" else "-"
            ax.set_ylabel(f"$C_{axis}^{sign}$ [N]")
            if r == 1:
                ax.set_xlabel(f"${axis}_t$ [m]")
    _legend(axs[0, 0])
    sm_map = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 100 * pmax))
    fig.colorbar(sm_map, ax=axs, label="friction variation [%]", shrink=0.8)
    fig.suptitle(f"{scenario.name}: randomized dry-friction profiles", fontsize=8)
    return _save(fig, path, tight=False)


def _by_model(records: Sequence[dict], key: str):
    out = {}
    for m in MODELS:
        rows = [r for r in records if r["model"] == m and r.get(key) is not None]
        if rows:
            out[m] = (np.array([r["variation"] for r in rows]), np.array([r[key] for r in rows], float))
    return out


def sweep(scenario_name: str, records: Sequence[dict], path: Path, box_up_to: float = 1.0) -> list[Path]:
    """Paper Fig. 8: stop time and residual oscillation vs friction variation, with box plots
    aggregated up to ``box_up_to`` (100 %)."""
    fig, axs = plt.subplots(2, 2, figsize=(7.0, 4.6), gridspec_kw={"width_ratios": [2.2, 1]})
    for r, (key, label) in enumerate((("stop_time", "stop time [s]"),
                                      ("residual_oscillation", "residual oscillation [mm]"))):
        scale = 1000.0 if key == "residual_oscillation" else 1.0
        data = _by_model(records, key)
        ax = axs[r, 0]
        for m, (p, v) in data.items():
            order = np.argsort(p)
            ax.plot(100 * p[order], scale * v[order], "o-", ms=2, lw=0.7, color=MODEL_COLORS[m], label=m)
        ax.set_xlabel("dry-friction variation [%]")
        ax.set_ylabel(label)
        ax.axvline(100 * box_up_to, color="0.6", lw=0.6, ls="--")
        _legend(ax)
        box = axs[r, 1]
        names = list(data)
        values = [scale * v[p <= box_up_to + 1e-12] for m, (p, v) in data.items()]
        if names:
            bp = box.boxplot(values, patch_artist=True)
            box.set_xticks(range(1, len(names) + 1), names)
            for patch, m in zip(bp["boxes"], names):
                patch.set_facecolor(MODEL_COLORS[m])
                patch.set_alpha(0.6)
        box.set_title(f"variation <= {100 * box_up_to:.0f} %")
        box.set_ylabel(label)
    fig.suptitle(f"{scenario_name}: robustness to dry-friction uncertainty", fontsize=8)
    return _save(fig, path)


def collision_rate(scenario_name: str, records: Sequence[dict], path: Path, bins: int = 6) -> list[Path]:
    """Share of runs with a payload or rope collision, per model and variation bin."""
    fig, ax = plt.subplots(figsize=(3.5, 2.4))
    variations = np.array([r["variation"] for r in records]) if records else np.array([0.0, 1.5])
    edges = np.linspace(variations.min(), variations.max() + 1e-9, bins + 1)
    centers = 0.5 * (edges[1:] + edges[:-1])
    width = (edges[1] - edges[0]) / 4
    for k, m in enumerate(MODELS):
        rows = [r for r in records if r["model"] == m]
        if not rows:
            continue
        p = np.array([r["variation"] for r in rows])
        hit = np.array([bool(r["collision"]) for r in rows])
        rate = [hit[(p >= a) & (p < b)].mean() if np.any((p >= a) & (p < b)) else np.nan
                for a, b in zip(edges[:-1], edges[1:])]
        ax.bar(100 * (centers + (k - 1) * width), 100 * np.array(rate), width=100 * width,
               color=MODEL_COLORS[m], label=m)
    ax.set_xlabel("dry-friction variation [%]")
    ax.set_ylabel("runs with a collision [%]")
    ax.set_ylim(0, 105)
    _legend(ax)
    ax.set_title(f"{scenario_name}: collision rate", fontsize=8)
    return _save(fig, path)


def replanning(scenario_name: str, records: Sequence[dict], replan_records: Sequence[dict], path: Path,
               bins: int = 6, loop: str = "replanning") -> list[Path]:
    """The same sweep runs without (dashed, open) and with a loop (solid, filled; ``loop``:
    its name, "replanning" or "retiming"), per model: the collision rate per variation bin,
    and each run's stop time (runs that never stopped at the top, at the end of the run)."""
    fig, (ax, stop_ax) = plt.subplots(1, 2, figsize=(7.0, 2.6))
    every = [r["variation"] for r in records] or [0.0, 1.5]
    edges = np.linspace(min(every), max(every) + 1e-9, bins + 1)
    centers = 0.5 * (edges[1:] + edges[:-1])
    end = max([r["stop_time"] for r in [*records, *replan_records] if r["stop_time"] is not None] or [1.0])
    for m in MODELS:
        for rows, style, label in ((records, "--o", "without"), (replan_records, "-o", loop)):
            mine = [r for r in rows if r["model"] == m]
            if not mine:
                continue
            p = np.array([r["variation"] for r in mine])
            hit = np.array([bool(r["collision"]) for r in mine])
            rate = [hit[(p >= a) & (p < b)].mean() if np.any((p >= a) & (p < b)) else np.nan
                    for a, b in zip(edges[:-1], edges[1:])]
            filled = MODEL_COLORS[m] if label == loop else "none"
            ax.plot(100 * centers, 100 * np.array(rate), style, ms=3, lw=0.8, color=MODEL_COLORS[m],
                    mfc=filled, label=f"{m} {label}")
            stops = np.array([end * 1.05 if r["stop_time"] is None else r["stop_time"] for r in mine])
            stop_ax.plot(100 * p, stops, "o", ms=3, color=MODEL_COLORS[m], mfc=filled, lw=0)
    ax.set_xlabel("dry-friction variation [%]")
    ax.set_ylabel("runs with a collision [%]")
    ax.set_ylim(-3, 105)
    ax.legend(loc="best", framealpha=0.8, ncol=2)
    stop_ax.axhline(end * 1.05, color="0.6", lw=0.6, ls=":")
    stop_ax.set_xlabel("dry-friction variation [%]")
    stop_ax.set_ylabel("stop time [s] (top line: never)")
    fig.suptitle(f"{scenario_name}: without (open) and with {loop} (filled)", fontsize=8)
    return _save(fig, path)


VERDICT_COLORS = {"reproduced": "#2ca02c", "not reproduced": "#d62728", "n/a": "#c7c7c7"}


def claims_map(rows: Sequence[dict], path: Path, n_claims: int = 5) -> list[Path]:
    """The claims map: one panel per scenario, claims (rows) by variant (columns, labelled by
    axis value), each cell coloured by its verdict (``claims.claims_rows`` rows)."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows)) or ["(none)"]
    variants = {s: list(dict.fromkeys(r["variant"] for r in rows if r["scenario"] == s)) for s in scenarios}
    width = max(len(v) for v in variants.values()) if rows else 1
    fig, axs = plt.subplots(1, len(scenarios), figsize=(1.2 + 0.75 * width * len(scenarios), 2.4),
                            squeeze=False)
    for ax, scenario in zip(axs[0], scenarios):
        names = variants[scenario]
        labels = []
        for j, variant in enumerate(names):
            cells = [r for r in rows if r["scenario"] == scenario and r["variant"] == variant]
            labels.append(cells[0]["value"].replace(";", "\n") if cells and cells[0]["value"] else variant)
            for r in cells:
                ax.add_patch(Rectangle((j - 0.45, r["claim"] - 0.45), 0.9, 0.9,
                                       color=VERDICT_COLORS[r["verdict"]]))
        ax.set_xlim(-0.6, max(len(names), 1) - 0.4)
        ax.set_ylim(n_claims + 0.6, 0.4)
        ax.set_xticks(range(len(names)), labels)
        ax.set_yticks(range(1, n_claims + 1), [f"claim {i}" for i in range(1, n_claims + 1)])
        axis = next((r["axis"] for r in rows if r["scenario"] == scenario and r["axis"]), "")
        ax.set_xlabel(axis.replace(";", ", ") or "variant")
        ax.set_title(scenario)
    handles = [Rectangle((0, 0), 1, 1, color=c) for c in VERDICT_COLORS.values()]
    fig.legend(handles, list(VERDICT_COLORS), loc="lower center", ncol=3, frameon=False,
               bbox_to_anchor=(0.5, -0.02))
    fig.suptitle("the paper's claims by variant", fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path, tight=False)
