"""Serving Meshcat on localhost: start it, wait for a browser, keep it alive until Ctrl-C."""

from __future__ import annotations

import math
import sys
import time

from pydrake.geometry import Meshcat, MeshcatParams

from ..errors import UserInputError


def _wait_forever() -> None:  # replaced in tests (monkeypatch visualization.serve)
    while True:
        time.sleep(1.0)


def serve_until_interrupted() -> None:
    """Keep the process (and so the Meshcat server thread) alive until Ctrl-C."""
    try:
        _wait_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)


def wait_for_browser(meshcat: Meshcat, timeout: float | None = None, poll: float = 0.1) -> bool:
    """Block until a browser has the Meshcat page open, or ``timeout`` [s] passed; returns
    whether one has (Ctrl-C raises KeyboardInterrupt). Call it from the thread that made
    ``meshcat`` (Drake's Meshcat methods are single-threaded)."""
    end = math.inf if timeout is None else time.monotonic() + timeout
    while meshcat.GetNumActiveConnections() == 0:
        if time.monotonic() >= end:
            return False
        time.sleep(poll)
    return True


def start_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server on localhost (``port``, or the first free one from 7000); a port in
    use is a :class:`UserInputError`."""
    try:
        return Meshcat(MeshcatParams(host="localhost", port=port, show_stats_plot=False))
    except RuntimeError as e:
        where = f"port {port}" if port else "a free port in 7000-7099"
        raise UserInputError(f"cannot start Meshcat on {where} (in use?): {e}") from None
