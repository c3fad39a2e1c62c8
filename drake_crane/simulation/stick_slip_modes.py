"""The stick/slip modes of the simulator's plant: their values and tolerances, the
constrained dynamics under a mode set and the resolution of a consistent mode set at a
switching instant (:func:`resolve_modes`; the mode logic is in ``stick_slip.py``'s
docstring)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..scenario import Crane
from .stick_slip_kernels import _crane_constants, _resolved_law

STUCK, SLIP_POS, SLIP_NEG = 0, 1, -1
AXES = ("x", "y", "hoist")
VELOCITY_INDEX = (1, 3, 5)  # x_t', y_t', L' in the 10-state
EPS_V = 1e-12  # [m/s] witness offset after a switch
EPS_F = 1e-9  # [N] witness offset of the break-away bounds
_MODE_NAMES = {STUCK: "stuck", SLIP_POS: "slipping +", SLIP_NEG: "slipping -"}


def constrained_dynamics(crane: Crane, state: Sequence[float], actuation: Sequence[float],
                         law: Sequence[float], modes: Sequence[int], exact_rope_reaction: bool
                         ) -> tuple[list[float], list[float], list[float]]:
    """Accelerations (5), friction (3) and break-away margins (6) under ``modes``.

    Slipping axes take the law's friction for their direction; stuck axes take the friction
    that makes their accelerations exactly zero (a linear solve: the accelerations are
    affine in the friction forces). Margins per axis are ``(C_pos - f, C_neg + f)`` for
    stuck axes (>= 0 while the stick is consistent) and ``NO_MARGIN`` for slipping ones.
    """
    r = _resolved_law(_crane_constants(crane), np.array(state, dtype=float), np.array(actuation, dtype=float),
                      np.array(law, dtype=float), np.array(modes, dtype=float), bool(exact_rope_reaction))
    return r[1:10:2].tolist(), r[10:13].tolist(), r[13:19].tolist()


def resolve_modes(crane: Crane, state: Sequence[float], actuation: Sequence[float],
                  law: Sequence[float], modes: Sequence[int], exact_rope_reaction: bool
                  ) -> tuple[list[int], list[float]]:
    """A consistent mode set and state at a switching instant (see the module docstring).

    Returns (modes, state) with the velocities of stuck axes set to exactly zero.
    """
    x = [float(v) for v in state]
    modes = [int(m) for m in modes]
    for k, i in enumerate(VELOCITY_INDEX):
        if modes[k] == STUCK and x[i] != 0.0:  # a velocity set from outside (initial state)
            modes[k] = SLIP_POS if x[i] > 0.0 else SLIP_NEG
        elif modes[k] != STUCK and modes[k] * x[i] <= 0.0:
            modes[k] = STUCK
        if modes[k] == STUCK:
            x[i] = 0.0
    for _ in range(8):
        acc, f, margins = constrained_dynamics(crane, x, actuation, law, modes, exact_rope_reaction)
        # Break away the stuck axis with the largest violation, beyond its bound by at least
        # eps_f (the witness condition; keeps an axis whose bound is 0, possible under a large
        # friction perturbation, from "breaking away" under rounding noise of 1e-16 N).
        worst, worst_value, direction = -1, -EPS_F, STUCK
        for k in range(3):
            if modes[k] != STUCK:
                continue
            for d, margin in ((SLIP_POS, margins[2 * k]), (SLIP_NEG, margins[2 * k + 1])):
                if margin <= worst_value:
                    worst, worst_value, direction = k, margin, d
        if worst >= 0:
            modes[worst] = direction
            continue
        # An axis at zero velocity whose acceleration opposes its slip direction sticks.
        back = [k for k in range(3) if modes[k] != STUCK and x[VELOCITY_INDEX[k]] == 0.0
                and modes[k] * acc[k] < 0.0]
        if not back:
            break
        modes[back[0]] = STUCK
    return modes, x
