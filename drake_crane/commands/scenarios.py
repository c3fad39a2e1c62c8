"""``drake-crane scenarios``: the built-in scenarios, one line each (name, task, what it is)."""

from __future__ import annotations

import argparse

from ..scenario import builtin_path, builtin_scenarios, load_scenario


def _about(text: str) -> str:
    """The first sentence of a scenario file's leading comment block."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(lines)
    return text.split(". ")[0].rstrip(".")


def scenario_line(name: str) -> str:
    """One line about built-in scenario ``name``: start, goal, obstacles and its description."""
    scenario = load_scenario(name)
    obstacles = ", ".join(box.name or f"box {i}" for i, box in enumerate(scenario.obstacles)) or "none"
    about = _about(builtin_path(name).read_text())
    return (f"{name:<16} {list(scenario.start)} -> {list(scenario.goal)} m, obstacles: {obstacles}"
            + (f". {about}" if about else ""))


def run_scenarios(args: argparse.Namespace) -> int:
    """The ``scenarios`` sub-command: print one line per built-in scenario."""
    for name in builtin_scenarios():
        print(scenario_line(name))
    return 0
