"""The offline replay: one self-contained HTML file (Meshcat ``StaticHtml``)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams

from ..files import Plan, Simulation, write_text_atomic
from ..scenario import Scenario
from .animation import replay
from .style import DEFAULT_FPS


@contextmanager
def _quiet_meshcat_server() -> Iterator[None]:
    """Silence Drake's INFO log (``Meshcat listening for connections at ...``) meanwhile:
    the page is written to a file and nothing is served to anyone."""
    log = logging.getLogger("drake")  # pydrake forwards Drake's C++ log here
    level = log.level
    log.setLevel(max(logging.WARNING, log.getEffectiveLevel()))
    try:
        yield
    finally:
        log.setLevel(level)


def write_html(path: str | Path, draw: Callable[[Meshcat], object]) -> Path:
    """Write the page that ``draw(meshcat)`` builds as one self-contained HTML file (Meshcat
    ``StaticHtml``), atomically; returns its path. Prints nothing (Drake's Meshcat still
    binds a localhost port while the page is built)."""
    with _quiet_meshcat_server():
        meshcat = Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))
    try:
        draw(meshcat)
        html = meshcat.StaticHtml()
    finally:
        del meshcat
    return write_text_atomic(path, html)


def write_html_replay(scenario: Scenario, plan: Plan | Mapping[str, Plan] | None,
                      simulations: Mapping[str, Simulation] | Sequence[Simulation] | Simulation | None,
                      path: str | Path, *, fps: float = DEFAULT_FPS, autoplay: bool = True,
                      show_time: float = 0.0, labels: bool = True, side_by_side: bool = False) -> Path:
    """Write a self-contained HTML replay (:func:`replay`) atomically; returns its path.

    Arguments as in :func:`replay`. The file opens offline in any WebGL browser.
    """
    return write_html(path, lambda meshcat: replay(meshcat, scenario, plan, simulations, fps=fps,
                                                   autoplay=autoplay, show_time=show_time, labels=labels,
                                                   side_by_side=side_by_side))
