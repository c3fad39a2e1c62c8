"""Checks of the options that several commands share (``--force-headroom``,
``--friction-uncertainty``, ``--payload-mass``, positive numbers): a bad value is a :class:`UserInputError` naming the option."""

from __future__ import annotations

import math

from ..errors import UserInputError
from ..planning.mass_range import check_payload_mass
from ..planning.precheck import MAX_FRICTION_UNCERTAINTY
from ..scenario import Scenario


def check_force_headroom(scenario: Scenario, value) -> float:
    """``--force-headroom`` [N] as a float: finite, >= 0 and below half of the narrowest
    actuator-force range (else no force is left to plan with)."""
    headroom = float(value or 0.0)
    lim = scenario.limits
    narrowest = min(hi - lo for lo, hi in (lim.force_x, lim.force_y, lim.force_hoist))
    if not math.isfinite(headroom) or headroom < 0.0 or headroom >= 0.5 * narrowest:
        raise UserInputError(f"must be a number of newtons >= 0 and below half of the narrowest force "
                             f"range ({0.5 * narrowest:g} N here), got {value}", field="--force-headroom")
    return headroom


def check_friction_uncertainty(value) -> float:
    """``--friction-uncertainty`` P as a float in [0, 1.5) (the band |C~ - C| <= P C)."""
    try:
        P = float(value or 0.0)
    except (TypeError, ValueError):
        P = float("nan")
    if not math.isfinite(P) or not 0.0 <= P < MAX_FRICTION_UNCERTAINTY:
        raise UserInputError(f"must be a fraction of the model's dry friction in [0, {MAX_FRICTION_UNCERTAINTY:g}) "
                             f"(e.g. 0.3 for +-30 %), got {value}", field="--friction-uncertainty")
    return P


def check_payload_mass_option(scenario: Scenario, text) -> tuple[float, float] | None:
    """``--payload-mass LO:HI`` as (lo, hi) [kg] (None if not given): 0 < LO <= HI, containing
    the scenario's mass_payload."""
    if text is None:
        return None
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserInputError(f"must be a range LO:HI of payload masses in kg (e.g. 0.35:0.65), got {text!r}",
                             field="--payload-mass") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise UserInputError(f"must be a range LO:HI of payload masses with 0 < LO <= HI kg, got {text!r}",
                             field="--payload-mass")
    try:
        return check_payload_mass(scenario, (lo, hi))
    except ValueError as e:
        raise UserInputError(str(e), field="--payload-mass") from None


def positive(args, name: str, flag: str, upper: float = math.inf) -> float:
    """``args.<name>`` as a float in (0, upper], else a UserInputError naming ``flag``."""
    value = float(getattr(args, name))
    if not (math.isfinite(value) and 0.0 < value <= upper):
        bound = f" and at most {upper:g}" if math.isfinite(upper) else ""
        raise UserInputError(f"must be a positive number{bound}, got {value:g}", field=flag)
    return value
