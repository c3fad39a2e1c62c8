"""The paper's five claims: each one's test, threshold and why, and the claims map.

Every claim is tested on one variant's numbers (:func:`nominal_rows` of the nominal runs and
:func:`sweep_summary` of the sweep, both here); the verdict is ``True`` (reproduced),
``False`` (not reproduced) or ``None`` (n/a: the numbers it needs are missing, e.g. no
sweep). ``CLAIMS`` states each test and justifies its threshold from the paper's wording
(Sec. IV, paper.tex); docs/STUDY.md repeats them.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Sequence

import numpy as np

from ..files import write_text_atomic
from ..models import MODELS
PAPER_NFM_ERROR = 0.0224  # the paper's largest NFM payload error in the nominal case [m]
PROLONGED = 0.10  # claim 1: NFM saturated >= 10 % of its plan duration
CONTRAST = 3.0  # claim 1: NFM saturated >= 3 x as long as CM and as SM
TWICE = 2.0  # claim 3: the paper's "more than twice"
CLEAR_WIN = 0.10  # claim 5: a winner is clear when >= 10 % below the runner-up

CLAIMS = [
    {"id": 1, "short": "NFM saturates, CM/SM tracked",
     "claim": "CM and SM plans are tracked closely (simulated forces match planned ones); NFM saturates "
              "the actuators for long stretches.",
     "test": f"NFM saturated (sum of axes) >= {PROLONGED:.0%} of its plan duration and >= {CONTRAST:g}x "
             "as long as CM and as SM; NFM's RMS |u - u_ff| the largest",
     "why": "\"prolonged actuator saturation\" is read relative to the motion: a tenth of T is a stretch, "
            "not a touch (the former absolute 0.1 s was 2-7 % of these 1.5-4 s plans and did not scale). "
            "\"closely match\" vs \"prolonged\" is a contrast between models, not zero saturation: a "
            "time-optimal plan rides its limits, so even a well-modelled crane's PI touches them on every "
            "correction; a factor 3 keeps the contrast clear when tuning and sampling move saturation "
            "times by tens of percent."},
    {"id": 2, "short": "NFM collides nominally",
     "claim": "NFM's tracking error leads to collisions in the nominal case "
              f"(paper: payload errors up to {PAPER_NFM_ERROR} m).",
     "test": "NFM's nominal run collides; CM's and SM's do not",
     "why": "\"These errors ultimately result in collisions\" (NFM) while \"for the friction-aware models "
            "(CM and SM) ... accurate tracking\": the paper's nominal figure shows only the NFM row "
            "colliding, so SM is held to it too (formerly only CM was)."},
    {"id": 3, "short": "NFM residual osc. > 2x",
     "claim": "Up to ~100% friction uncertainty, NFM's median residual oscillation is more than twice "
              "that of CM and SM.",
     "test": f"median over runs <= 100 %: NFM > {TWICE:g} x CM and > {TWICE:g} x SM",
     "why": "the paper's words: \"the NFM's median oscillation is more than twice that of the other "
            "models\", on box plots that \"aggregate results up to 100% uncertainty\"."},
    {"id": 4, "short": "CM collides only > 100 %",
     "claim": "Collisions for CM appear only beyond ~100% uncertainty; SM collides more often.",
     "test": "no CM collision in runs <= 100 % and SM's collision rate (all runs) above CM's",
     "why": "\"the SM showed a high collision rate, the other models only experienced significant "
            "collisions when friction uncertainty exceeded 100%\". Any contact counts as significant "
            "(the metrics count penetration of the box itself, not of the safety margin). NFM is left "
            "out: it collides nominally (claim 2), so the sentence cannot hold for it."},
    {"id": 5, "short": "stop time: no clear winner",
     "claim": "Stop time shows no clear winner.",
     "test": f"best median stop time (runs <= 100 %) less than {CLEAR_WIN:.0%} below the runner-up's",
     "why": "\"yielding no clear winner among the models\" is about the best against the rest: a winner "
            "is clear when it beats the second best by a margin a user would act on (10 %, e.g. 0.3 s of "
            "a 3 s stop). The former test (all three within 10 %) also failed when one model was clearly "
            "worst, which the paper does not exclude."},
]


def nominal_rows(study) -> list[dict]:
    """Per model: the nominal-case numbers used by the table and the claims."""
    rows = []
    for model in MODELS:
        if model not in study.nominal:
            continue
        m = study.nominal[model].metrics
        sim = study.nominal[model]
        u_ff = np.asarray(sim.extras["u_ff"])
        plan_end = sim.t <= study.plans[model].duration + 1e-9
        deviation = np.abs(sim.forces - u_ff)[plan_end]
        col = m["collisions"]
        rows.append({
            "model": model, "T": study.plans[model].duration, "solve_time": study.plans[model].solve_time,
            "collision": col["any"], "payload_samples": col["payload"]["samples"],
            "rope_samples": col["rope"]["samples"],
            "depth": max(col["payload"]["max_depth"], col["rope"]["max_depth"]),
            "stop_time": m["stop_time"]["crane"], "residual": m["residual_oscillation"],
            "max_error": m["tracking"]["max"], "rms_error": m["tracking"]["rms"],
            "saturation": m["saturation_time"], "saturation_total": sum(m["saturation_time"].values()),
            "force_deviation_rms": float(np.sqrt(np.mean(deviation ** 2))),
            "force_deviation_max": float(deviation.max()),
            "iae": float(sum(m["iae"].values())),
        })
    return rows


def feedforward_modes(records: Sequence[dict]) -> list[str]:
    """The feedforward modes of a random-load sweep, lift first ([] without random loads)."""
    modes = {r["feedforward"] for r in records if r.get("feedforward")}
    return sorted(modes, key=lambda m: (m != "lift", m))


def primary_records(records: Sequence[dict]) -> list[dict]:
    """The sweep runs the tables, figures and claims count: with random loads every run is
    simulated with both feedforward modes, and these are the lift's (the default of
    ``simulate --payload-mass``); otherwise all of them."""
    modes = feedforward_modes(records)
    return [r for r in records if r.get("feedforward") == modes[0]] if modes else list(records)


def collision_split(records: Sequence[dict], at: float) -> dict[str, tuple[int, int, int, int]]:
    """Per model: (collisions, runs) with variation <= ``at`` and (collisions, runs) above it."""
    out = {}
    for model in MODELS:
        rows = [r for r in records if r["model"] == model]
        low = [r for r in rows if r["variation"] <= at + 1e-12]
        high = [r for r in rows if r["variation"] > at + 1e-12]
        if rows:
            out[model] = (sum(r["collision"] for r in low), len(low), sum(r["collision"] for r in high), len(high))
    return out


def sweep_summary(records: Sequence[dict], up_to: float = 1.0) -> dict[str, dict]:
    """Per model: collision rates and medians of stop time and residual oscillation."""
    out = {}
    for model in MODELS:
        rows = [r for r in records if r["model"] == model]
        if not rows:
            continue
        low = [r for r in rows if r["variation"] <= up_to + 1e-12]
        high = [r for r in rows if r["variation"] > up_to + 1e-12]

        def rate(rs):
            return float(np.mean([r["collision"] for r in rs])) if rs else None

        def median(rs, key):
            values = [r[key] for r in rs if r[key] is not None]
            return float(np.median(values)) if values else None

        first = [r["variation"] for r in sorted(rows, key=lambda r: r["variation"]) if r["collision"]]
        out[model] = {"runs": len(rows), "collision_rate": rate(rows), "collision_rate_low": rate(low),
                      "collision_rate_high": rate(high), "collisions_low": sum(r["collision"] for r in low), "runs_low": len(low),
                      "first_collision_variation": first[0] if first else None,
                      "median_stop_low": median(low, "stop_time"),
                      "median_residual_low": median(low, "residual_oscillation"),
                      "median_error_low": median(low, "max_tracking_error"),
                      "not_stopped": sum(r["stop_time"] is None for r in rows),
                      # None for records written before the rest metrics existed
                      "creeping": (sum(r.get("rest_state") == "creeping" for r in rows)
                                   if all("rest_state" in r for r in rows) else None),
                      "hunting": (sum(r.get("rest_state") == "hunting" for r in rows)
                                  if all("rest_state" in r for r in rows) else None)}
    return out


def _claim(i: int, verdict, numbers: str) -> dict:
    c = CLAIMS[i - 1]
    return {"id": i, "claim": c["claim"], "short": c["short"], "test": c["test"], "why": c["why"],
            "verdict": verdict, "numbers": numbers}


def evaluate_claims(rows: list[dict], summary: dict[str, dict]) -> list[dict]:
    """The paper's five claims, each with a verdict (True/False/None) and its numbers."""
    by = {r["model"]: r for r in rows}
    out = []
    if all(m in by for m in MODELS):
        sat = {m: by[m]["saturation_total"] for m in MODELS}
        dev = {m: by[m]["force_deviation_rms"] for m in MODELS}
        share = sat["NFM"] / max(by["NFM"]["T"], 1e-9)
        ok = (share >= PROLONGED and sat["NFM"] >= CONTRAST * max(sat["CM"], sat["SM"], 1e-3)
              and dev["NFM"] > max(dev["CM"], dev["SM"]))
        out.append(_claim(1, ok, "saturation time (sum of axes) CM %.2f s, SM %.2f s, NFM %.2f s (%.0f%% of "
                                 "its T); RMS |u - u_ff| during the plan CM %.3f N, SM %.3f N, NFM %.3f N"
                          % (sat["CM"], sat["SM"], sat["NFM"], 100 * share, dev["CM"], dev["SM"], dev["NFM"])))
        out.append(_claim(2, bool(by["NFM"]["collision"]) and not by["CM"]["collision"] and not by["SM"]["collision"],
                          "nominal max payload error CM %.1f mm, SM %.1f mm, NFM %.1f mm; collisions CM %s, "
                          "SM %s, NFM %s" % (1000 * by["CM"]["max_error"], 1000 * by["SM"]["max_error"],
                                             1000 * by["NFM"]["max_error"], by["CM"]["collision"],
                                             by["SM"]["collision"], by["NFM"]["collision"])))
    else:
        out += [_claim(1, None, "no nominal runs"), _claim(2, None, "no nominal runs")]
    have = all(m in summary for m in MODELS)
    med = {m: summary[m]["median_residual_low"] for m in MODELS} if have else {}
    if have and None not in med.values():
        out.append(_claim(3, med["NFM"] > TWICE * med["CM"] and med["NFM"] > TWICE * med["SM"],
                          "median residual oscillation (<=100%%) CM %.2f mm, SM %.2f mm, NFM %.2f mm "
                          "(NFM/CM %.2f, NFM/SM %.2f)"
                          % (1000 * med["CM"], 1000 * med["SM"], 1000 * med["NFM"],
                             med["NFM"] / max(med["CM"], 1e-12), med["NFM"] / max(med["SM"], 1e-12))))
    else:
        out.append(_claim(3, None, "no sweep runs at <= 100 % with a residual oscillation"))
    if have:
        cm, sm = summary["CM"], summary["SM"]
        first = cm["first_collision_variation"]
        out.append(_claim(4, cm["collisions_low"] == 0 and sm["collision_rate"] > cm["collision_rate"],
                          "CM collisions at <=100%%: %d of %d runs, first at %s; collision rate CM %.0f%%, "
                          "SM %.0f%%, NFM %.0f%%"
                          % (cm["collisions_low"], cm["runs_low"], "-" if first is None else f"{100 * first:.0f}%",
                             100 * cm["collision_rate"], 100 * sm["collision_rate"],
                             100 * summary["NFM"]["collision_rate"])))
    else:
        out.append(_claim(4, None, "no sweep runs"))
    stops = {m: summary[m]["median_stop_low"] for m in MODELS} if have else {}
    if have and None not in stops.values():
        ranked = sorted(stops.values())
        margin = (ranked[1] - ranked[0]) / max(ranked[1], 1e-9)
        best = min(stops, key=stops.get)
        out.append(_claim(5, margin < CLEAR_WIN,
                          "median stop time (<=100%%) CM %.2f s, SM %.2f s, NFM %.2f s (best %s, %.0f%% below "
                          "the runner-up)" % (stops["CM"], stops["SM"], stops["NFM"], best, 100 * margin)))
    else:
        out.append(_claim(5, None, "no sweep runs at <= 100 % that came to rest"))
    return out


def verdict_text(v) -> str:
    return {True: "reproduced", False: "not reproduced"}.get(v, "n/a")


CSV_COLUMNS = ("scenario", "variant", "axis", "value", "claim", "verdict", "numbers")


def claims_rows(studies, failed: list = ()) -> list[dict]:
    """One row per (scenario, variant, claim) for ``claims.csv``; the variants in ``failed``
    ((variant, reason) pairs: no plans) get n/a with the reason."""
    out = []
    for v, reason in failed:
        out += [{"scenario": v.scenario_key, "variant": v.name, "axis": v.axis_label, "value": v.value_label,
                 "claim": c["id"], "verdict": "n/a", "numbers": f"no plans: {reason}"} for c in CLAIMS]
    for study in studies:
        v = study.variant
        claims = evaluate_claims(nominal_rows(study), sweep_summary(primary_records(study.records)))
        for c in claims:
            out.append({"scenario": v.scenario_key if v else study.scenario.name,
                        "variant": v.name if v else "base",
                        "axis": v.axis_label if v else "", "value": v.value_label if v else "",
                        "claim": c["id"], "verdict": verdict_text(c["verdict"]), "numbers": c["numbers"]})
    order = {(r["scenario"], r["variant"]): i for i, r in enumerate(out)}
    return sorted(out, key=lambda r: (r["scenario"], _value_key(r["value"]), order[(r["scenario"], r["variant"])],
                                      r["claim"]))


def _value_key(value: str) -> tuple:
    """Sort variants by their axis values numerically (``1.25`` before ``2``)."""
    try:
        return tuple(float(x) for x in value.split(";")) if value else ()
    except ValueError:
        return ()


def write_claims_csv(path: Path, rows: list[dict]) -> Path:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return write_text_atomic(path, buffer.getvalue())
