"""Closing a study's Dask cluster without noise on the terminal.

A sweep closes its client and the local cluster it started at the end of every study, and on
Ctrl-C while batches are still running. distributed logs the races of that teardown at ERROR,
with tracebacks, although nothing is lost (dask/distributed#7192 upstream):

- a worker's heartbeat already waiting on the scheduler when ``Worker.close`` closes its
  connection pool: "Failed to communicate with scheduler during heartbeat" and
  ``CommClosedError: ConnectionPool closing`` (the worker's process, whose stderr is the sweep's);
- the scheduler still gathering a result the client has released: "Couldn't gather keys"
  (the sweep's process, which hosts the local scheduler).

One Ctrl-C in 60 beside two busy processes printed one of them (and one fresh-clone suite in 8
beside one). A third comes before the teardown: Ctrl-C while the sweep's thread waits in
``distributed.utils.sync`` (``Future.result``) within its first turn of the client's loop makes
its ``cancel`` callback read a future it has not made yet, and tornado logs that ``NameError``
with its traceback (distributed 2026.11.0; one fresh-clone suite in 7, nothing quiet about it
but the line). Three pieces keep these quiet and leave everything else as it was:

- :func:`closing_quietly`, around the sweep's own closing of its client and cluster;
- :class:`QuietWhileClosing`, a worker plugin that drops the worker process's log records once
  the worker's status is closing or closed (a running worker, or one that failed, still logs);
- :class:`SyncCancelRace`, on the sweep's ``tornado.application`` logger: it drops that one
  record (a ``NameError`` raised in distributed's ``sync.<locals>.cancel``) and no other.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from typing import Any

from distributed.core import Status
from distributed.diagnostics.plugin import WorkerPlugin

#: The logger of ``Worker.heartbeat``'s failure.
HEARTBEAT_LOGGER = 'distributed.worker'

#: The loggers whose handlers print a worker process's records (dask's logging configuration
#: gives ``distributed`` and ``tornado`` handlers of their own, not propagating to the root).
WORKER_LOGGERS = ('', 'distributed', 'tornado', 'tornado.application')

_CLOSING = frozenset({Status.closing, Status.closed})


@contextlib.contextmanager
def closing_quietly() -> Iterator[None]:
    """Records up to ERROR are dropped in this process for the duration of the block (the close of
    the study's client and cluster); the previous :func:`logging.disable` level comes back after."""
    previous = logging.root.manager.disable
    logging.disable(logging.ERROR)
    try:
        yield
    finally:
        logging.disable(previous)


class WhileRunning(logging.Filter):
    """Passes records while ``worker`` is not closing or closed."""

    def __init__(self, worker: Any) -> None:
        super().__init__()
        self._worker = worker

    def filter(self, record: logging.LogRecord) -> bool:
        return self._worker.status not in _CLOSING


class QuietWhileClosing(WorkerPlugin):
    """Puts :class:`WhileRunning` on every handler of :data:`WORKER_LOGGERS` in the worker's
    process. The filter stays when the plugin is removed: ``Worker.close`` removes its plugins
    before it closes its connections, where the noise comes from."""

    name = 'deap-study-quiet-while-closing'

    def setup(self, worker: Any) -> None:
        quiet = WhileRunning(worker)
        for name in WORKER_LOGGERS:
            for handler in logging.getLogger(name).handlers:
                handler.addFilter(quiet)


class SyncCancelRace(logging.Filter):
    """Drops the record of the ``NameError`` that ``distributed.utils.sync``'s ``cancel`` callback
    raises when Ctrl-C comes before its coroutine made the future it cancels (module docstring)."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or exc.__traceback__ is None:
            return True
        frame = exc.__traceback__
        while frame.tb_next is not None:
            frame = frame.tb_next
        code = frame.tb_frame.f_code
        return not (code.co_name == 'cancel' and code.co_filename.replace('\\', '/').endswith('distributed/utils.py'))


def drop_sync_cancel_race() -> SyncCancelRace:
    """Put :class:`SyncCancelRace` on ``tornado.application`` in this process (once); return it."""
    logger = logging.getLogger('tornado.application')
    for existing in logger.filters:
        if isinstance(existing, SyncCancelRace):
            return existing
    race = SyncCancelRace()
    logger.addFilter(race)
    return race
