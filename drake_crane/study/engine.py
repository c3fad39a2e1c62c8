"""The study's engine: a Dask distributed client, and a progress bar over finished tasks.

By default a :class:`distributed.LocalCluster` of ``jobs`` single-threaded worker processes
on this machine; with ``scheduler`` the same tasks go to an existing cluster (started with
``dask scheduler`` and ``dask worker``). Local workers are born ignoring Ctrl-C (an ignored
signal stays ignored across the spawn's exec, and Python then installs no handler of its
own): Ctrl-C is the study's to handle, which cancels what is queued and keeps what finished.
Two shutdown messages of distributed are filtered: :class:`_SyncCancelRace` here, and the
workers' errors about streams that the shutdown closed (``worker_logs.py``, local clusters only).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import sys
from typing import Iterator

from ..errors import UserInputError


class _SyncCancelRace(logging.Filter):
    """Drops the error that distributed (2026.11) logs through tornado when Ctrl-C arrives
    before one of its blocking calls has started: ``distributed.utils.sync`` then schedules
    its ``cancel``, which reads the call's ``future`` before it is assigned (a NameError with
    a traceback on stderr). The interrupt itself is the study's to handle."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if not isinstance(error, NameError) or error.__traceback__ is None:
            return True
        tb = error.__traceback__
        while tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code
        return not (code.co_name == "cancel"
                    and code.co_filename.replace("\\", "/").endswith("distributed/utils.py"))


@contextlib.contextmanager
def dask_client(jobs: int | None = None, scheduler: str | None = None) -> Iterator:
    """A connected :class:`distributed.Client`; the local cluster (if any) is closed on exit."""
    tornado_log, race = logging.getLogger("tornado.application"), _SyncCancelRace()
    tornado_log.addFilter(race)
    try:
        with _client(jobs, scheduler) as client:
            yield client
    finally:
        tornado_log.removeFilter(race)


@contextlib.contextmanager
def _client(jobs: int | None, scheduler: str | None) -> Iterator:
    import distributed

    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise UserInputError(f"cannot reach the Dask scheduler: {e}", field="--scheduler",
                                 source=scheduler) from None
        try:
            yield client
        finally:
            client.close()
        return
    workers = max(1, jobs or os.cpu_count() or 1)
    # The workers' own loggers: a task's failure is reported by the study, not as a warning.
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=logging.ERROR,
                                           memory_limit=0)
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
    client = distributed.Client(cluster)
    try:
        from .worker_logs import QuietClosedStreams

        client.register_plugin(QuietClosedStreams())
        yield client
    finally:
        _quiet_close(client, cluster)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _quiet_close(client, cluster) -> None:
    """Close the client and the local cluster without the shutdown chatter of its loggers."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        client.close()
        cluster.close()
    finally:
        logging.getLogger("distributed").setLevel(logging.ERROR)


class _Lines:
    """A file for tqdm on a pipe or log: each refresh of the bar becomes one whole line."""

    def write(self, text: str) -> None:
        text = text.replace("\r", "").rstrip()
        if text:
            sys.stderr.write(text + "\n")

    def flush(self) -> None:
        sys.stderr.flush()


def progress_bar(total: int, label: str, enabled: bool = True):
    """A tqdm bar on stderr; on a pipe or a log file one line per 10 % of the tasks."""
    from tqdm import tqdm

    if sys.stderr.isatty():
        return tqdm(total=total, desc=label, unit="task", file=sys.stderr, dynamic_ncols=True,
                    disable=not enabled)
    return tqdm(total=total, desc=label, unit="task", file=_Lines(), ncols=80, ascii=True,
                mininterval=0, maxinterval=math.inf, miniters=max(1, total // 10), disable=not enabled)


def drain(client, handlers: dict, bar, on_error=None) -> None:
    """Wait for every future in ``handlers`` (future -> callback of its result), calling each
    callback as its future finishes (in finishing order) and advancing ``bar``.

    A failed task's exception goes to ``on_error(future, exception)``; if that returns false
    (or there is none) it propagates. Cancelled futures are skipped. On an exception or
    Ctrl-C the futures not yet finished are cancelled."""
    import distributed

    pending = set(handlers)
    try:
        for future in distributed.as_completed(list(handlers)):
            pending.discard(future)
            if future.status == "cancelled":
                bar.update(1)
                continue
            if future.status == "error":
                error = future.exception()
                if on_error is None or not on_error(future, error):
                    raise error
                bar.update(1)
                continue
            handlers[future](future.result())
            bar.update(1)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(pending), force=True)
        raise
    finally:
        bar.close()
