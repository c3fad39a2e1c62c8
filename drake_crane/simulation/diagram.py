"""The closed-loop diagram as Graphviz text, from Drake's own ``GetGraphvizString``.

Drake names Graphviz nodes after system ids, which depend on how many systems the process
created before; :func:`normalize_graphviz` renumbers them in order of first appearance so
the text is reproducible, and sorts the edge lines, which Drake emits in an
address-dependent order (``diagrams/closed_loop.dot`` is checked against it in the tests;
``examples/render_diagram.py`` regenerates the ``.dot`` and the ``.svg``).
"""

from __future__ import annotations

import re

import numpy as np

from ..files import Plan
from ..scenario import Scenario, load_scenario

_ID = re.compile(r"(clusters|cluster|\bs|\b_)(\d+)")
_EDGE = re.compile(r"^\S+ -> \S+$")


def normalize_graphviz(text: str) -> str:
    """Renumber Drake's system ids (``s12``, ``cluster31...``, ``_31``) as 0, 1, 2, ..."""
    mapping: dict[str, str] = {}

    def repl(m: re.Match) -> str:
        number = mapping.setdefault(m.group(2), str(len(mapping)))
        return m.group(1) + number

    lines = _ID.sub(repl, text).split("\n")
    # Drake emits the edges in an address-dependent order: sort each run of edge lines.
    out, run = [], []
    for line in lines + [""]:
        if _EDGE.match(line):
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    return "\n".join(out[:-1])


def rest_plan(scenario: Scenario, duration: float = 1.0) -> Plan:
    """A trivial plan that holds the payload at the scenario's start (for diagram building)."""
    flat = np.zeros((2, 12))
    flat[:, 0::4] = np.asarray(scenario.start, float)
    state = np.array([scenario.start[0], 0, scenario.start[1], 0, -scenario.start[2], 0,
                      np.pi / 2, 0, 0, 0])
    force = np.array([0.0, 0.0, -scenario.crane.mass_payload * scenario.crane.gravity])
    return Plan(t=np.array([0.0, duration]), flat=flat, snap=np.zeros((1, 3)),
                states=np.stack([state, state]), forces=np.stack([force, force]), model="CM",
                scenario=scenario.source_text, solve_time=0.0, success=True)


def closed_loop_graphviz(max_depth: int = 1) -> str:
    """Normalized Graphviz text of the closed loop (built-in ``hoist_over`` crane)."""
    from .closed_loop import build_closed_loop

    scenario = load_scenario("hoist_over")
    loop = build_closed_loop(scenario, rest_plan(scenario))
    return normalize_graphviz(loop.diagram.GetGraphvizString(max_depth=max_depth))
