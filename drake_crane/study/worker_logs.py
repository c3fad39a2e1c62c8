"""Logging inside the workers of the study's local Dask cluster (imported with distributed).

On that cluster the scheduler and the client run in the study's own process, so a stream
between a worker and them closes only when the study shuts the cluster down, or when a
process of the cluster died (which the study reports as failed tasks). Ctrl-C while the
workers are busy then makes a worker log distributed's errors with a traceback: "Failed to
communicate with scheduler during heartbeat" for a heartbeat in flight, "failed during get
data with ..." for a result it was sending. Shutdown chatter, not failures: each made the
interrupted-sweep test fail about once in ten runs.
"""

from __future__ import annotations

import logging

from distributed import WorkerPlugin
from distributed.comm.core import CommClosedError

HEARTBEAT_FAILED = "Failed to communicate with scheduler during heartbeat"


class ClosedStreamRecord(logging.Filter):
    """Drops a record whose exception is a closed stream (``CommClosedError``), and the
    heartbeat error for any ``OSError`` (the scheduler's port closed too); others pass."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if isinstance(error, CommClosedError):
            return False
        return not (isinstance(error, OSError) and record.getMessage().startswith(HEARTBEAT_FAILED))


class QuietClosedStreams(WorkerPlugin):
    """Installs :class:`ClosedStreamRecord` on the handlers of each worker's ``distributed``
    logger, which every ``distributed.*`` record reaches (register it with
    ``Client.register_plugin``; only for the study's own local cluster)."""

    name = "drake-crane-quiet-closed-streams"

    def setup(self, worker) -> None:
        for handler in logging.getLogger("distributed").handlers:
            if not any(isinstance(f, ClosedStreamRecord) for f in handler.filters):
                handler.addFilter(ClosedStreamRecord())
