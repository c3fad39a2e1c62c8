"""Three independent PI controllers with back-calculation anti-windup (paper Sec. IV-A).

One PI law per actuated coordinate q = (x_t, y_t, L), vectorized in one block for speed
(the three channels share nothing but the block):

    e      = q_ref - q                                  [m]
    u_fb   = kp e + I                                   [N]
    u      = u_ff + u_fb            (output ``command``, unsaturated)
    u_sat  = sat(u)                 (a Drake ``Saturation`` block at the scenario's limits)
    dI/dt  = ki e + kb (u_sat - u)  (back-calculation anti-windup)

Anti-windup scheme: **back-calculation** (Astrom & Hagglund). While the actuator is
unsaturated ``u_sat = u`` and the law is a plain PI. While saturated, the extra term drives
the integrator toward the value at which the command sits at the limit; the integrator
settles at ``I`` such that ``ki e = kb (u - u_sat)`` instead of growing without bound. It
keeps the right-hand side continuous (no events needed). Default tracking gain
``kb = 1 / Tt`` with ``Tt = Ti / 2 = kp / (2 ki)``.

``PIGains()`` holds fixed values (x kp 200 N/m, ki 200 N/(m s); y and hoist kp 100, ki 100;
kb = 2 ki / kp), the base of a gains file read without one. The default gains everywhere
(``simulate_plan(gains=None)``, ``drake-crane simulate`` without ``--gains``, the untuned
study and its viewer) are instead derived from the scenario's crane by
``default_gains.default_gains_for_run`` (pole placement per axis, for the payload mass the
controller knows).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, Integrator, MatrixGain, Multiplexer, Saturation

from ..errors import UserInputError

GAIN_AXES = ("x", "y", "hoist")


@dataclass(frozen=True)
class AxisGains:
    """PI gains of one axis: kp [N/m], ki [N/(m s)], kb [1/s] (anti-windup tracking gain)."""

    kp: float
    ki: float
    kb: float | None = None  # default 2 ki / kp (Tt = Ti / 2)

    @property
    def tracking_gain(self) -> float:
        if self.kb is not None:
            return float(self.kb)
        return 2.0 * self.ki / self.kp if self.kp > 0 else 10.0


@dataclass(frozen=True)
class PIGains:
    """Gains of the three PI controllers with anti-windup (x_t, y_t, L).

    ``PIGains()`` is a fixed set (kp 200 N/m and ki 200 N/(m s) on x, 100 and 100 on y and on
    the hoist); ``simulate_plan(..., gains=None)`` derives gains from the crane instead
    (docs/SIMULATION.md, "Default gains").

    Attributes:
        x: The x axis's :class:`AxisGains`.
        y: The y axis's.
        hoist: The hoist's (rope length L).
    """

    x: AxisGains = field(default_factory=lambda: AxisGains(kp=200.0, ki=200.0))
    y: AxisGains = field(default_factory=lambda: AxisGains(kp=100.0, ki=100.0))
    hoist: AxisGains = field(default_factory=lambda: AxisGains(kp=100.0, ki=100.0))

    @property
    def axes(self) -> tuple[AxisGains, AxisGains, AxisGains]:
        return self.x, self.y, self.hoist

    def to_dict(self) -> dict:
        return {name: {"kp": a.kp, "ki": a.ki, "kb": a.tracking_gain}
                for name, a in zip(GAIN_AXES, self.axes)}

    @staticmethod
    def from_dict(data: dict, source: str = "<gains>", base: "PIGains | None" = None) -> "PIGains":
        """From ``{"x": {"kp": .., "ki": .., "kb": ..(optional)}, "y": .., "hoist": ..}``.

        Missing axes and gains keep those of ``base`` (default ``PIGains()``); unknown keys
        and negative gains are errors.
        """
        if not isinstance(data, dict):
            raise UserInputError("the gains file must hold a JSON object", source=source)
        unknown = sorted(set(data) - set(GAIN_AXES))
        if unknown:
            raise UserInputError(f"unknown axes {unknown} (expected x, y, hoist)", source=source)
        default = base or PIGains()
        axes = {}
        for name, d in zip(GAIN_AXES, default.axes):
            entry = data.get(name, {})
            if not isinstance(entry, dict):
                raise UserInputError("must be an object with kp, ki (and optionally kb)",
                                     field=name, source=source)
            bad = sorted(set(entry) - {"kp", "ki", "kb"})
            if bad:
                raise UserInputError(f"unknown keys {bad} (expected kp, ki, kb)", field=name, source=source)
            values = {}
            for key in ("kp", "ki", "kb"):
                if key not in entry:
                    continue
                v = entry[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise UserInputError(f"must be a finite number >= 0, got {v!r}",
                                         field=f"{name}.{key}", source=source)
                values[key] = float(v)
            axes[name] = AxisGains(kp=values.get("kp", d.kp), ki=values.get("ki", d.ki), kb=values.get("kb"))
        return PIGains(**axes)

    @staticmethod
    def load(path: str | Path, base: "PIGains | None" = None) -> "PIGains":
        """A gains file (see :meth:`from_dict`; missing entries from ``base``)."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise UserInputError("no such gains file", source=str(path)) from None
        except (OSError, json.JSONDecodeError) as e:
            raise UserInputError(f"not a readable JSON gains file: {e}", source=str(path)) from None
        return PIGains.from_dict(data, source=str(path), base=base)


ANTI_WINDUP = "back-calculation"
CONTROL_LAW = ("per axis q in (x_t, y_t, L): e = q_ref - q [m]; u = u_ff + kp e + I [N]; applied "
               "sat(u), clipped to [lower, upper]; dI/dt = ki e + kb (sat(u) - u), I(0) = 0")


def controller_description(gains: PIGains, lower: Sequence[float], upper: Sequence[float],
                           rest_hold: "RestHold | None" = None) -> dict:
    """The PI law as data, for a user who rebuilds it (``simulate --json``, the export's
    metadata): the gains kp [N/m], ki [N/(m s)], kb [1/s] per axis (floats, exact in JSON),
    the anti-windup scheme and the saturation limits [N] it works against, and the rest
    hold (None: the paper's law). ``PIGains.from_dict(d["gains"])`` gives the same gains."""
    limits = {name: [float(lo), float(hi)] for name, lo, hi in zip(GAIN_AXES, lower, upper)}
    return {
        "law": CONTROL_LAW,
        "gains": gains.to_dict(),
        "anti_windup": {"scheme": ANTI_WINDUP, "tracking_gain": "kb of each axis [1/s]",
                        "saturation": limits},
        "rest_hold": None if rest_hold is None else {
            "tolerance": float(rest_hold.tolerance),
            "after": None if rest_hold.after is None else float(rest_hold.after)},  # None: the plan in effect's end
        "units": {"kp": "N/m", "ki": "N/(m s)", "kb": "1/s", "saturation": "N"},
    }


@dataclass(frozen=True)
class RestHold:
    """Option (not the paper's PI): from ``after`` [s] (the plan's end) on, the integrator of
    an axis holds its value while that axis's error is within ``tolerance`` [m].

    Why: at the goal a stuck axis keeps a residual error e0 (friction the feedforward did not
    know); the paper's integrator winds up at ki e0 until it breaks the axis away, after
    (C - |f_stuck|) / (ki e0) seconds, and the axis then creeps toward the reference in
    micro-slips (no sign change of e: not a limit cycle, measured in docs/SIMULATION.md).
    With the hold the axis stays stuck within ``tolerance`` of the goal. Outside the band
    the law is the paper's PI with anti-windup.

    ``after=None``: the hold starts at the end of the plan in effect, read from the
    :class:`IntegratorHold`'s ``after`` input (with replanning, whose plans end elsewhere
    than the first one)."""

    tolerance: float  # [m]
    after: float | None  # [s]


class IntegratorHold(LeafSystem):
    """``rate`` (dI/dt of the three PI laws) passed through, or 0 for an axis with
    |``error``| <= tolerance at t >= after (:class:`RestHold`). A kink in I, no event: the
    hold switches only while the error crosses the band's edge or at ``after`` (a knot).
    With ``hold.after = None`` a third input port ``after`` (1) gives that time [s]."""

    def __init__(self, hold: RestHold):
        super().__init__()
        self.hold = hold
        self.DeclareVectorInputPort("rate", 3)
        self.DeclareVectorInputPort("error", 3)
        self._after = None if hold.after is not None else self.DeclareVectorInputPort("after", 1)
        self.DeclareVectorOutputPort("held_rate", BasicVector(3), self._calc)

    def _calc(self, context, output) -> None:
        rate = self.get_input_port(0).Eval(context)
        after = self.hold.after if self._after is None else self._after.Eval(context)[0]
        if context.get_time() < after:
            output.SetFromVector(rate)
            return
        error = self.get_input_port(1).Eval(context)
        output.SetFromVector(np.where(np.abs(error) <= self.hold.tolerance, 0.0, rate))


class PIController(Diagram):
    """Three PI controllers with back-calculation anti-windup, as a Drake sub-diagram.

    Input ports: ``reference`` [x_t, y_t, L] [m], ``feedforward`` u_ff [N], ``state``
    (plant 10-state). Output ports: ``command`` u = u_ff + u_fb (unsaturated) [N],
    ``feedback`` u_fb [N], ``error`` e = q_ref - q [m], ``integral`` I [N].

    Inside (all C++ primitives, the simulator's hot path): a ``Multiplexer`` of
    [reference, feedforward, state, I], a ``MatrixGain`` giving [command, feedback, error],
    a ``Saturation`` at the actuator limits ``lower``/``upper`` [N] (the same as the
    ``Saturation`` block after the controller: the controller knows its actuator for the
    anti-windup term), a ``MatrixGain`` giving dI/dt = ki e + kb (sat(u) - u), and an
    ``Integrator`` holding I. With ``rest_hold`` (an option, not the paper's law) an
    :class:`IntegratorHold` sits between the rate and the integrator; a hold without a fixed
    start (``RestHold.after = None``) adds the input port ``hold_after`` (1) [s].
    """

    def __init__(self, gains: PIGains, lower: Sequence[float], upper: Sequence[float],
                 rest_hold: RestHold | None = None):
        super().__init__()
        self.gains = gains
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        kp = np.array([a.kp for a in gains.axes], dtype=float)
        ki = np.array([a.ki for a in gains.axes], dtype=float)
        kb = np.array([a.tracking_gain for a in gains.axes], dtype=float)
        eye = np.eye(3)
        select = np.zeros((3, 10))
        select[[0, 1, 2], [0, 2, 4]] = 1.0  # q = (x_t, y_t, L) from the 10-state
        # [command; feedback; error] = D @ [reference; feedforward; state; I]
        error = np.hstack([eye, np.zeros((3, 3)), -select, np.zeros((3, 3))])
        feedback = np.diag(kp) @ error + np.hstack([np.zeros((3, 16)), eye])
        command = feedback + np.hstack([np.zeros((3, 3)), eye, np.zeros((3, 13))])
        D = np.vstack([command, feedback, error])
        # dI/dt = W @ [error; command; saturated command]
        W = np.hstack([np.diag(ki), -np.diag(kb), np.diag(kb)])
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("inputs", Multiplexer([3, 3, 10, 3]))
        law = builder.AddNamedSystem("pi_law", MatrixGain(D))
        split = builder.AddNamedSystem("split", Demultiplexer([3, 3, 3]))
        saturation = builder.AddNamedSystem("actuator_model", Saturation(self.lower, self.upper))
        windup = builder.AddNamedSystem("windup_inputs", Multiplexer([3, 3, 3]))
        rate = builder.AddNamedSystem("integrator_rate", MatrixGain(W))
        self.integrator = builder.AddNamedSystem("integrator", Integrator(3))
        builder.Connect(inputs.get_output_port(), law.get_input_port())
        builder.Connect(law.get_output_port(), split.get_input_port())
        builder.Connect(split.get_output_port(0), saturation.get_input_port())
        builder.Connect(split.get_output_port(2), windup.get_input_port(0))
        builder.Connect(split.get_output_port(0), windup.get_input_port(1))
        builder.Connect(saturation.get_output_port(), windup.get_input_port(2))
        builder.Connect(windup.get_output_port(), rate.get_input_port())
        self.rest_hold = rest_hold
        if rest_hold is None:
            builder.Connect(rate.get_output_port(), self.integrator.get_input_port())
        else:
            hold = builder.AddNamedSystem("rest_hold", IntegratorHold(rest_hold))
            builder.Connect(rate.get_output_port(), hold.GetInputPort("rate"))
            builder.Connect(split.get_output_port(2), hold.GetInputPort("error"))
            builder.Connect(hold.get_output_port(), self.integrator.get_input_port())
            if rest_hold.after is None:
                builder.ExportInput(hold.GetInputPort("after"), "hold_after")
        builder.Connect(self.integrator.get_output_port(), inputs.get_input_port(3))
        for i, name in enumerate(("reference", "feedforward", "state")):
            builder.ExportInput(inputs.get_input_port(i), name)
        for i, name in enumerate(("command", "feedback", "error")):
            builder.ExportOutput(split.get_output_port(i), name)
        builder.ExportOutput(self.integrator.get_output_port(), "integral")
        builder.BuildInto(self)

    def describe(self) -> dict:
        """This controller's law, gains, anti-windup and limits (:func:`controller_description`)."""
        return controller_description(self.gains, self.lower, self.upper, self.rest_hold)
