"""Repeated warnings, summarized once per run.

A sweep that simulates hundreds of loads outside a plan's range would print one
``UserWarning`` per simulation (Python shows a warning again whenever its text differs, and
here only the mass differs; worker processes print their own). :func:`recorded_warnings`
catches them where the work is done (also in a worker, which returns them with its result),
and a :class:`WarningSummary` counts them by kind (the text with its numbers blanked) and
reports each kind once: its first message and how many there were.
"""

from __future__ import annotations

import re
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def warning_kind(message: str) -> str:
    """The message with its numbers blanked: warnings that differ only in a value share it."""
    return _NUMBER.sub("#", message)


@contextmanager
def recorded_warnings(category: type[Warning] = UserWarning) -> Iterator[list[str]]:
    """Inside, warnings of ``category`` are not printed but appended (as their text) to the
    list this yields; others pass as usual."""
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as raw:
        warnings.simplefilter("always", category)
        yield caught
    for w in raw:
        if issubclass(w.category, category):
            caught.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


@dataclass
class WarningSummary:
    """Warnings counted by kind (:func:`warning_kind`), for one report at the end of a run."""

    kinds: dict[str, list] = field(default_factory=dict)  # kind -> [count, first message]

    def add(self, messages: list[str]) -> None:
        for message in messages:
            entry = self.kinds.setdefault(warning_kind(message), [0, message])
            entry[0] += 1

    @property
    def total(self) -> int:
        return sum(count for count, _ in self.kinds.values())

    def lines(self) -> list[str]:
        """One line per kind: the first message, and the count when it came more than once."""
        return [first if count == 1 else f"{first} (and {count - 1} more like it: {count} in this run)"
                for count, first in self.kinds.values()]
