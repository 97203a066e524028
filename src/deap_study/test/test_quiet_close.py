"""A study's Dask teardown stays off the terminal (:mod:`deap_study.quiet_close`).

The worker's race is made certain in this process: the scheduler's heartbeat handler never
answers, so the worker closes with its heartbeat in flight. A bare worker logs the failure at
ERROR (the upstream noise this module exists for); a worker with :class:`QuietWhileClosing`
logs nothing from the moment it starts closing, and everything before.
"""

from __future__ import annotations

import asyncio
import logging
import sys

import pytest
from distributed import Scheduler, Worker

from deap_study.quiet_close import (
    HEARTBEAT_LOGGER,
    WORKER_LOGGERS,
    QuietWhileClosing,
    SyncCancelRace,
    closing_quietly,
    drop_sync_cancel_race,
)


@pytest.fixture(autouse=True)
def handler_filters_restored():
    """The plugin's filters stay on the handlers of the process it runs in: here, this one's."""
    handlers = {h for name in WORKER_LOGGERS for h in logging.getLogger(name).handlers}
    before = {h: list(h.filters) for h in handlers}
    yield
    for handler, filters in before.items():
        handler.filters[:] = filters


class Capture(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


async def close_with_a_heartbeat_in_flight(plugins: tuple) -> list[logging.LogRecord]:
    capture = Capture()
    logger = logging.getLogger(HEARTBEAT_LOGGER.split('.')[0])
    logger.addHandler(capture)
    try:
        async with Scheduler(dashboard_address=':0', port=0) as scheduler:
            asked = asyncio.Event()

            async def heartbeat_never_answered(**_kwargs: object) -> None:
                asked.set()
                await asyncio.Event().wait()

            scheduler.handlers['heartbeat_worker'] = heartbeat_never_answered
            async with Worker(scheduler.address, nthreads=1, plugins=plugins):
                await asyncio.wait_for(asked.wait(), 30.0)
    finally:
        logger.removeHandler(capture)
    return capture.records


@pytest.mark.parametrize('quiet', [False, True], ids=['bare', 'quiet-while-closing'])
def test_a_worker_closing_with_its_heartbeat_in_flight(quiet):
    records = asyncio.run(close_with_a_heartbeat_in_flight((QuietWhileClosing(),) if quiet else ()))
    messages = [r.getMessage().strip() for r in records]
    failed = [r for r in records if r.getMessage().startswith('Failed to communicate with scheduler during heartbeat')]
    assert any(m.startswith('Start worker at') for m in messages), messages   # the running worker still logs
    if quiet:
        assert not failed and not any(r.levelno >= logging.ERROR for r in records), messages
    else:
        assert len(failed) == 1 and failed[0].levelno == logging.ERROR and failed[0].exc_info, messages


def test_closing_quietly_drops_errors_for_the_block_only():
    capture = Capture()
    logger = logging.getLogger('deap_study.test.quiet')
    logger.addHandler(capture)
    try:
        with closing_quietly():
            logger.error('in the block')
            logger.critical('critical in the block')
        logger.error('after the block')
    finally:
        logger.removeHandler(capture)
    assert [r.getMessage() for r in capture.records] == ['critical in the block', 'after the block']


def _record_of(source: str, filename: str) -> logging.LogRecord:
    """The record tornado logs for the exception ``cancel()`` raises, compiled from ``filename``."""
    namespace: dict = {}
    exec(compile(source, filename, 'exec'), namespace)
    try:
        namespace['cancel']()
    except Exception:
        exc_info = sys.exc_info()
    return logging.LogRecord('tornado.application', logging.ERROR, filename, 1, 'Exception in callback %r',
                             ('cancel',), exc_info)


def test_only_distributed_sync_cancel_race_is_dropped():
    race = SyncCancelRace()
    unbound = 'def cancel():\n    if future is not None:\n        future.cancel()\n    future = None\n'
    assert not race.filter(_record_of(unbound, '/venv/site-packages/distributed/utils.py'))
    assert race.filter(_record_of(unbound, '/venv/site-packages/deap_study/runner.py'))   # not distributed's
    other = 'def cancel():\n    raise ValueError("a real failure")\n'
    assert race.filter(_record_of(other, '/venv/site-packages/distributed/utils.py'))     # not the race
    assert race.filter(logging.LogRecord('tornado.application', logging.ERROR, 'x', 1, 'no exception', (), None))
    logger = logging.getLogger('tornado.application')
    installed = drop_sync_cancel_race()
    try:
        assert drop_sync_cancel_race() is installed and logger.filters.count(installed) == 1
    finally:
        logger.removeFilter(installed)
