"""Live progress of a running solve: iteration, objective and constraint violation about
once a second, so that a stage of several seconds is not silence between stage lines.

With Drake's ``IpoptSolver`` the numbers are IPOPT's own iteration lines, read from its
output file as it grows (IPOPT flushes the file after each iteration); the read is
triggered by a visualization callback on the program, which Drake calls on every objective
evaluation and which only reads: it changes neither the problem nor the iterates.
:meth:`LiveProgress.report` takes the same numbers from any other source (the
cyipopt probe in examples/benchmarks feeds it from IPOPT's intermediate callback).
"""

from __future__ import annotations

import re
import time
from typing import Callable

# One line of IPOPT's iteration table: iter (an "r" in restoration), objective, inf_pr, inf_du.
_ITERATION = re.compile(r"^\s*(\d+)r?\s+(\S+)\s+(\S+)\s+(\S+)\s+\S+\s", re.M)

# Seconds between two live lines.
PERIOD = 1.0


class LiveProgress:
    """Says ``label: iteration i, objective f, constraint violation v, t s`` at most once per
    ``period`` seconds [s] through ``say``."""

    def __init__(self, say: Callable[[str], None], label: str, period: float | None = None):
        self.say, self.label = say, label
        self.period = PERIOD if period is None else float(period)
        self.start = self.last = time.perf_counter()

    def due(self) -> bool:
        """Whether a line may be said now (``period`` seconds since the start or the last)."""
        return time.perf_counter() - self.last >= self.period

    def report(self, iteration: int, objective: float, violation: float) -> None:
        """Say the line now if it is due."""
        if not self.due():
            return
        self.last = now = time.perf_counter()
        self.say(f"  {self.label}: iteration {iteration}, objective {objective:.5g}, "
                 f"constraint violation {violation:.1e}, {now - self.start:.0f} s")


class IpoptLogTail(LiveProgress):
    """A :class:`LiveProgress` fed by IPOPT's output file at ``path``; call it (with any
    arguments: it is a visualization callback) as often as convenient."""

    def __init__(self, path: str, say: Callable[[str], None], label: str, period: float | None = None):
        super().__init__(say, label, period)
        self.path = path
        self.offset = 0
        self.latest: tuple[int, float, float] | None = None

    def __call__(self, *_ignored) -> None:
        if not self.due():
            return
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                data = f.read()
        except OSError:
            return
        # Only whole lines: a line IPOPT is still writing is read at the next call.
        end = data.rfind(b"\n") + 1
        self.offset += end
        for m in _ITERATION.finditer(data[:end].decode(errors="replace")):
            try:
                self.latest = (int(m.group(1)), float(m.group(2)), float(m.group(3)))
            except ValueError:
                continue
        if self.latest is not None:
            self.report(*self.latest)
