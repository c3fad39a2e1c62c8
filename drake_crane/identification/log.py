"""Motion logs for identification: reading, checking and writing the CSV.

A log is a CSV file with a header line and one row per sample, SI units:

    t,x_t,y_t,L,alpha,beta,F_x,F_y,F_l

``t`` [s] strictly increasing; ``x_t``, ``y_t`` trolley position [m]; ``L`` rope length
[m]; ``alpha``, ``beta`` the swing angles as in the plant [rad] (optional: both or none);
``F_x``, ``F_y``, ``F_l`` the applied actuator forces [N] (``F_l`` along increasing L).
Column order is free; other columns are ignored. Every problem is a :class:`LogError`
(exit 2) naming the file, the column or row, and the problem.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserInputError
from ..files import write_text_atomic

REQUIRED = ("t", "x_t", "y_t", "L", "F_x", "F_y", "F_l")
ANGLES = ("alpha", "beta")
COLUMNS = ("t", "x_t", "y_t", "L", "alpha", "beta", "F_x", "F_y", "F_l")
MIN_DURATION = 2.0  # shortest usable log [s]
MIN_SAMPLES = 50


class LogError(UserInputError):
    """A motion log that cannot be used for identification."""


@dataclass
class MotionLog:
    """One log: sample times (M,) [s], coordinates q = [x_t, y_t, L] (M, 3) [m], angles
    [alpha, beta] (M, 2) [rad] or None, applied forces [F_x, F_y, F_l] (M, 3) [N]."""

    source: str
    t: np.ndarray
    q: np.ndarray
    angles: np.ndarray | None
    forces: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def read_log(path: str | Path) -> MotionLog:
    """Read and check one log file; raises :class:`LogError` naming the problem."""
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise LogError("no such log file" if not path.exists() else "is not a file", source=source)
    try:
        text = path.read_text()
    except UnicodeDecodeError as e:
        raise LogError(f"not a text (CSV) file: {e.reason} at byte {e.start}", source=source) from None
    except OSError as e:
        raise LogError(f"cannot read: {e.strerror or e}", source=source) from None
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r and any(cell.strip() for cell in r)]
    if not rows:
        raise LogError("empty file: expected the header " + ",".join(COLUMNS), source=source)
    header = [h.strip() for h in rows[0]]
    index = {name: i for i, name in enumerate(header)}
    missing = [name for name in REQUIRED if name not in index]
    if missing:
        raise LogError(f"missing columns {', '.join(missing)} (header must name {','.join(COLUMNS)}; "
                       "alpha and beta are optional)", source=source)
    have = [name for name in ANGLES if name in index]
    if len(have) == 1:
        other = ANGLES[1 - ANGLES.index(have[0])]
        raise LogError(f"column {have[0]} is given without {other}: give both angles or neither",
                       source=source)
    names = list(REQUIRED[:4]) + list(have) + list(REQUIRED[4:])
    data = np.empty((len(rows) - 1, len(names)))
    for r, row in enumerate(rows[1:]):
        for c, name in enumerate(names):
            line = r + 2
            if index[name] >= len(row):
                raise LogError(f"line {line} has {len(row)} values, no value for column {name}", source=source)
            cell = row[index[name]].strip()
            try:
                value = float(cell)
            except ValueError:
                raise LogError(f"line {line}, column {name}: not a number: {cell!r}", source=source) from None
            if not math.isfinite(value):
                raise LogError(f"line {line}, column {name}: {cell} (NaN or inf) is not allowed", source=source)
            data[r, c] = value
    t = data[:, 0]
    if len(t) < MIN_SAMPLES or t[-1] - t[0] < MIN_DURATION:
        span = t[-1] - t[0] if len(t) else 0.0
        raise LogError(f"too short: {len(t)} samples over {span:.3g} s (at least {MIN_SAMPLES} samples "
                       f"over {MIN_DURATION:g} s are needed)", source=source)
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise LogError(f"column t is not increasing: line {k + 3} has t = {t[k + 1]:.6g} s after "
                       f"t = {t[k]:.6g} s", source=source)
    col = {name: data[:, i] for i, name in enumerate(names)}
    angles = np.column_stack([col["alpha"], col["beta"]]) if have else None
    return MotionLog(source=source, t=t, q=np.column_stack([col["x_t"], col["y_t"], col["L"]]),
                     angles=angles, forces=np.column_stack([col["F_x"], col["F_y"], col["F_l"]]))


def log_text(t: np.ndarray, states: np.ndarray, forces: np.ndarray, *, angles: bool = True) -> str:
    """CSV text of a log from plant states (M, 10) and applied forces (M, 3)."""
    s = np.asarray(states)
    columns = [t, s[:, 0], s[:, 2], s[:, 4]]
    names = list(REQUIRED[:4])
    if angles:
        columns += [s[:, 6], s[:, 8]]
        names += list(ANGLES)
    columns += [forces[:, 0], forces[:, 1], forces[:, 2]]
    names += list(REQUIRED[4:])
    buffer = io.StringIO()
    buffer.write(",".join(names) + "\n")
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.9g")
    return buffer.getvalue()


def write_log(path: str | Path, t: np.ndarray, states: np.ndarray, forces: np.ndarray, *,
              angles: bool = True) -> Path:
    """Write a log CSV (atomically) from plant states and applied forces, e.g. of a simulation."""
    return write_text_atomic(path, log_text(t, states, forces, angles=angles))
