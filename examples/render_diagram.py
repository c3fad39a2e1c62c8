"""Regenerate ``diagrams/closed_loop.dot`` and ``closed_loop_detail.dot`` (the sub-diagrams
opened), and their ``.svg``/``.png`` when Graphviz ``dot`` is installed.

Usage: ``python examples/render_diagram.py``. The ``.dot`` is Drake's ``GetGraphvizString``
of the closed loop with system ids renumbered (``drake_crane.simulation.diagram``); the test
``tests/test_simulation_diagram.py`` fails when the checked-in file no longer matches.
(``apt-get install -y graphviz`` provides ``dot``.)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from drake_crane.simulation.diagram import closed_loop_graphviz

OUT = Path(__file__).resolve().parents[1] / "diagrams"


def main() -> int:
    OUT.mkdir(exist_ok=True)
    dot = shutil.which("dot")
    for name, depth in (("closed_loop", 1), ("closed_loop_detail", 2)):
        dot_path = OUT / f"{name}.dot"
        dot_path.write_text(closed_loop_graphviz(max_depth=depth))
        print(f"wrote {dot_path}")
        if dot is None:
            print("Graphviz 'dot' not found: .svg not rendered (apt-get install -y graphviz)")
            continue
        for fmt in ("svg", "png"):
            target = OUT / f"{name}.{fmt}"
            subprocess.run([dot, f"-T{fmt}", str(dot_path), "-o", str(target)], check=True)
            print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
