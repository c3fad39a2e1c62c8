"""A plan as a reference table for a controller (``drake-crane export``, docs/FORMAT.md "Reference").

The table samples the plan at exactly ``1 / rate`` from t = 0, with one more sample at the
plan's end T when T is not a multiple of the period (the last step is then shorter); with a
hold of S seconds it stays on that grid instead, through the first grid time at or after
T + S, the rows after T at the plan's final values (the goal at rest, the static holding
forces), so a fixed-rate consumer never meets an off-grid row. Every
value comes from the plan's exact quartic pieces through the flat map, as the simulator's
feedforward source computes it (:func:`~drake_crane.simulation.feedforward.plan_flat_map`:
the plan's friction model, smooth form, the plan's ``v_eps``; at T the payload at rest, so
the forces at T are the static holding forces). After T the plan holds its last row; what a
controller does after it is the user's choice.

Columns (SI; the first nine are the identification log's, docs/IDENTIFICATION.md, so an
exported reference and a logged run line up): ``t``, trolley ``x_t``, ``y_t``, rope ``L``,
swing ``alpha`` (pi/2 at rest), ``beta`` (0 at rest), feedforward ``F_x``, ``F_y``, ``F_l``
(``F_l`` along increasing L: holding the payload is -m_p g), then the first (``_dot``) and
second (``_ddot``) time derivatives of x_t, y_t, L, alpha, beta, and the payload position
``x_p``, ``y_p``, ``z_p`` with its first and second derivatives.

``--payload-mass M``: the same flat trajectory (the states do not depend on the payload's
mass, only on g) with the forces of the flat map for a payload of M kg
(:func:`crane_with_payload_mass`), e.g. for a lift heavier than the plan's.
"""

from __future__ import annotations

import io as _io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserInputError
from ..flatness import crane_with_payload
from ..files import Plan, check_output_path, versions, write_bytes_atomic, write_text_atomic
from ..scenario import Crane, Scenario, scenario_from_text
from .controller import controller_description
from .default_gains import default_gains_for_run
from .feedforward import plan_flat_map

SUFFIXES = (".csv", ".json", ".mat")
MAX_SAMPLES = 20_000_000  # a larger table is almost surely a mistyped rate

_STATE_NAMES = ("x_t", "y_t", "L", "alpha", "beta")
_STATE_UNITS = ("m", "m", "m", "rad", "rad")
_PAYLOAD_NAMES = ("x_p", "y_p", "z_p")


def _columns() -> dict[str, str]:
    """Column name -> unit, in table order."""
    units = {"t": "s"}
    units.update(zip(_STATE_NAMES, _STATE_UNITS))
    units.update({"F_x": "N", "F_y": "N", "F_l": "N"})
    for suffix, per in (("_dot", "/s"), ("_ddot", "/s^2")):
        units.update({n + suffix: u + per for n, u in zip(_STATE_NAMES, _STATE_UNITS)})
    for suffix, unit in (("", "m"), ("_dot", "m/s"), ("_ddot", "m/s^2")):
        units.update({n + suffix: unit for n in _PAYLOAD_NAMES})
    return units


COLUMNS = _columns()
IDENTIFICATION_COLUMNS = tuple(COLUMNS)[:9]  # t,x_t,y_t,L,alpha,beta,F_x,F_y,F_l: the log's columns
CONVENTIONS = ("state as the plant's: alpha = pi/2 and beta = 0 with the payload at rest below the trolley; "
               "payload [x_t + L sin(alpha) sin(beta), y_t + L cos(alpha), -L sin(alpha) cos(beta)]; "
               "z up, trolley plane at z = 0; F_l along increasing L (holding the payload is -m_p g)")


@dataclass
class Reference:
    """An exported plan.

    Attributes:
        columns: Column name -> (M,) values, SI units (docs/FORMAT.md, "Reference").
        metadata: Scenario, model, T [s], rate [Hz], payload masses [kg], units, versions, ...
    """

    columns: dict[str, np.ndarray]
    metadata: dict


def sample_times(duration: float, rate: float, hold: float | None = None) -> np.ndarray:
    """Times k / rate for k = 0, 1, ... up to the duration T [s], and T itself as the last
    sample; with ``hold`` S [s], k / rate only, through the first of them at or after T + S."""
    if hold is not None:
        return np.arange(int(math.ceil((duration + hold) * rate - 1e-9)) + 1) / rate
    n = int(math.floor(duration * rate + 1e-9))
    t = np.arange(n + 1) / rate
    if duration - t[-1] > 1e-9 / rate:
        t = np.append(t, duration)
    else:
        t[-1] = duration  # T is a multiple of the period (to rounding)
    return t


def check_rate(rate: float, duration: float, field: str = "--rate") -> float:
    """The sample rate [Hz] as a float: finite, positive and not absurdly high for the plan."""
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise UserInputError(f"must be a positive number of samples per second, got {rate:g}", field=field)
    if duration * rate > MAX_SAMPLES:
        raise UserInputError(f"{rate:g} Hz gives {duration * rate:.3g} samples for a {duration:.3g} s plan "
                             f"(more than {MAX_SAMPLES:.0e}); give a lower rate", field=field)
    return rate


def check_hold(hold: float | None, field: str = "--hold") -> float | None:
    """The hold after T [s] as a float (None: no hold): finite and >= 0."""
    if hold is None:
        return None
    hold = float(hold)
    if not (math.isfinite(hold) and hold >= 0.0):
        raise UserInputError(f"must be a number of seconds >= 0 to hold the final row after T, got {hold:g}",
                             field=field)
    return hold


def crane_with_payload_mass(crane: Crane, mass: float) -> Crane:
    """The plan's crane carrying a payload of ``mass`` [kg] instead of its own (checked: a
    positive, finite mass; else the ``--payload-mass`` error).

    The flat map of the same payload trajectory with this crane gives the feedforward for
    that mass (:func:`~drake_crane.flatness.crane_with_payload`, the lift feedforward of
    :func:`~drake_crane.simulation.feedforward.feedforward_for_mass` too): the states are
    unchanged, the forces move (at rest F_l = -mass g, i.e. by -(mass - m_p) g against the
    plan's).
    """
    mass = float(mass)
    if not (math.isfinite(mass) and mass > 0.0):
        raise UserInputError(f"must be a positive mass in kg, got {mass:g}", field="--payload-mass")
    return crane_with_payload(crane, mass)


def plan_scenario(plan: Plan, source: str = "plan") -> Scenario:
    """The scenario embedded in a plan file (the crane its feedforward is made for)."""
    if not plan.scenario.strip():
        raise UserInputError("the plan file carries no scenario (key 'scenario' is empty)", source=source)
    return scenario_from_text(plan.scenario, source=f"{source} (key 'scenario')")


def reference_table(plan: Plan, rate: float, payload_mass: float | None = None,
                    scenario: Scenario | None = None, hold: float | None = None) -> Reference:
    """Sample a plan for a controller, without writing it.

    Args:
        plan: The plan.
        rate: Samples per second [Hz]: ``t = k / rate``, and the plan's end T last (unless
            ``hold``).
        payload_mass: Recompute the forces for this payload [kg] on the same path (default: the
            scenario's ``mass_payload``). The forces are not re-checked against the limits: the
            metadata's ``force_limit_excess`` [N] says by how much each axis exceeds its limit.
        scenario: The crane to compute the forces for (default: the plan's own scenario).
        hold: Continue the ``k / rate`` grid this many seconds [s] after T at the final values
            (the goal at rest, the holding forces); None: the last row at T.

    Returns:
        The columns (docs/FORMAT.md, "Reference": positions [m], angles [rad], forces [N] and
        their derivatives, SI) and the metadata.

    Raises:
        UserInputError: ``rate`` or ``hold`` is not a valid number, or they give more than
            ``MAX_SAMPLES`` samples; ``payload_mass`` is not a positive mass.
    """
    scenario = plan_scenario(plan) if scenario is None else scenario
    hold = check_hold(hold)
    rate = check_rate(rate, plan.duration)
    if hold is not None and (plan.duration + hold) * rate > MAX_SAMPLES:
        raise UserInputError(f"{hold:g} s after the {plan.duration:.3g} s plan at {rate:g} Hz gives "
                             f"{(plan.duration + hold) * rate:.3g} samples (more than {MAX_SAMPLES:.0e}); "
                             "give a shorter hold", field="--hold")
    nominal = scenario.crane.mass_payload
    crane = scenario.crane if payload_mass is None else crane_with_payload_mass(scenario.crane, payload_mass)
    t = sample_times(plan.duration, rate, hold)
    d, fm = plan_flat_map(plan, crane, scenario, t)
    s = fm.state
    columns = {"t": t}
    columns.update({name: s[:, 2 * i] for i, name in enumerate(_STATE_NAMES)})
    columns.update({name: fm.forces[:, i] for i, name in enumerate(("F_x", "F_y", "F_l"))})
    columns.update({name + "_dot": s[:, 2 * i + 1] for i, name in enumerate(_STATE_NAMES)})
    second = (fm.x_t_ddot, fm.y_t_ddot, fm.L_ddot, fm.alpha_ddot, fm.beta_ddot)
    columns.update({name + "_ddot": np.asarray(v, dtype=float) for name, v in zip(_STATE_NAMES, second)})
    for order, suffix in enumerate(("", "_dot", "_ddot")):
        columns.update({name + suffix: d[:, i, order] for i, name in enumerate(_PAYLOAD_NAMES)})
    lim = scenario.limits
    gains, gains_source = default_gains_for_run(scenario, nominal, payload_mass, "lift")
    excess = {axis: float(max(0.0, np.max(columns[col]) - hi, lo - np.min(columns[col])))
              for axis, col, (lo, hi) in (("x", "F_x", lim.force_x), ("y", "F_y", lim.force_y),
                                          ("hoist", "F_l", lim.force_hoist))}
    metadata = {
        "format": "drake-crane reference (docs/FORMAT.md)",
        "scenario": scenario.name, "scenario_yaml": plan.scenario, "model": plan.model,
        "T": plan.duration, "rate": rate, "samples": len(t), "hold": hold, "t_end": float(t[-1]),
        "payload_mass": crane.mass_payload, "payload_mass_plan": nominal,
        "payload_mass_range": list(plan.payload_mass) if plan.payload_mass else None,
        "friction_uncertainty": plan.friction_uncertainty,
        "force_headroom": float(plan.extras.get("force_headroom", 0.0)),
        "force_limit_excess": excess,
        # The controller `simulate` runs this plan with by default (for this payload, as its
        # lift feedforward): gains, anti-windup and limits, exact.
        "controller": controller_description(gains, *lim.force_bounds()),
        "controller_gains_source": gains_source,
        "units": dict(COLUMNS), "conventions": CONVENTIONS,
        "version": versions().get("drake-crane", "unknown"), "versions": versions(),
    }
    return Reference(columns=columns, metadata=metadata)


def check_export_path(path: str | Path, field: str = "--output") -> Path:
    """The output path, checked now: writable and with a known suffix (.csv, .json, .mat)."""
    return check_output_path(path, field=field, suffixes=SUFFIXES)


def _mat_name(key: str) -> str:
    """A MATLAB struct field name for a metadata key (letters, digits, underscores)."""
    return "".join(c if c.isalnum() or c == "_" else "_" for c in key)


def _mat_value(value):
    if isinstance(value, dict):
        return {_mat_name(k): _mat_value(v) for k, v in value.items()}
    return "" if value is None else value


def write_reference(path: str | Path, reference: Reference) -> Path:
    """Write the table as CSV (one header line), JSON (``metadata``, ``columns``, ``data``)
    or MAT (one variable per column and a ``metadata`` struct), chosen by the suffix."""
    path = check_export_path(path)
    names = list(reference.columns)
    table = np.column_stack([reference.columns[n] for n in names])
    suffix = path.suffix.lower()
    if suffix == ".csv":
        buffer = _io.StringIO()
        np.savetxt(buffer, table, fmt="%.12g", delimiter=",", header=",".join(names), comments="")
        return write_text_atomic(path, buffer.getvalue())
    if suffix == ".json":
        document = {"metadata": reference.metadata, "columns": names,
                    "data": {n: reference.columns[n].tolist() for n in names}}
        return write_text_atomic(path, json.dumps(document) + "\n")
    from scipy.io import savemat

    buffer = _io.BytesIO()
    variables = {n: reference.columns[n].reshape(-1, 1) for n in names}
    variables["metadata"] = _mat_value(reference.metadata)
    savemat(buffer, variables, long_field_names=True, do_compression=True)
    return write_bytes_atomic(path, buffer.getvalue())


def export(plan: Plan | str | Path, output: str | Path, rate: float = 1000.0,
           payload_mass: float | None = None, hold: float | None = None) -> Reference:
    """Write a plan as a reference table for a controller (``drake-crane export``).

    Args:
        plan: A :class:`~drake_crane.files.Plan`, or the path of a plan file.
        output: The file to write; its suffix picks the format: ``.csv``, ``.json`` or ``.mat``
            (docs/FORMAT.md, "Reference").
        rate: Samples per second [Hz].
        payload_mass: The payload the forces are for [kg] (default: the scenario's
            ``mass_payload``).
        hold: Seconds [s] after T that the table continues on the same grid at the goal at rest
            with the holding forces (default: none, the last row at T).

    Returns:
        The table written (see :func:`reference_table`).

    Raises:
        UserInputError: ``output`` has another suffix, ``rate`` or ``hold`` is invalid, or the
            plan file is unreadable; checked before anything is computed.
    """
    from ..files import load_plan

    check_export_path(output)
    if not isinstance(plan, Plan):
        plan = load_plan(plan)
    reference = reference_table(plan, rate, payload_mass, hold=hold)
    write_reference(output, reference)
    return reference


__all__ = ["COLUMNS", "CONVENTIONS", "IDENTIFICATION_COLUMNS", "Reference", "SUFFIXES", "check_export_path", "check_hold",
           "check_rate",
           "crane_with_payload_mass", "export", "plan_scenario", "reference_table", "sample_times",
           "write_reference"]
