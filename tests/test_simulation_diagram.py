"""The checked-in closed-loop diagram matches the code (Drake's GetGraphvizString)."""

from __future__ import annotations

from pathlib import Path

from drake_crane.simulation.diagram import closed_loop_graphviz, normalize_graphviz

DOT = Path(__file__).resolve().parents[1] / "diagrams" / "closed_loop.dot"


def test_checked_in_dot_matches_the_code():
    for path, depth in ((DOT, 1), (DOT.with_name("closed_loop_detail.dot"), 2)):
        assert path.exists(), "run: python examples/render_diagram.py"
        assert path.read_text() == closed_loop_graphviz(max_depth=depth), \
            f"diagrams/{path.name} is stale: run python examples/render_diagram.py"


def test_diagram_has_the_closed_loop_blocks():
    text = closed_loop_graphviz()
    for name in ("feedforward", "pi_controllers", "saturation", "crane", "friction_law"):
        assert f"name={name}" in text


def test_normalization_renumbers_ids_only():
    assert normalize_graphviz("digraph _31 {\ns12:y0 -> s7:u0\ncluster31diagram s12 u0") == \
        "digraph _0 {\ns1:y0 -> s2:u0\ncluster0diagram s1 u0"
