"""Fixtures of the deap-bench test suite.

Pure-logic tests need nothing from here. ROS tests take ``ros_graph``: a
:class:`deap_testing.rosgraph.RosGraph` (the product's bench starter,
:class:`deap_bench.starter.BenchStarter`, with the test's probe) on a domain
of their own whose processes are always ended when the test ends, pass or
fail; their logs are printed when a test fails. What the tests share (the
graph and bench fixtures, the board's vectors, the firmware builds, the laws
of the shipped configuration) is the package ``deap_testing``.

SIGINT is the default Ctrl-C handler in this process and every process it
starts, however the suite was started: a job started with ``&`` from a shell
without job control inherits SIGINT ignored, and the tests of Ctrl-C would
then test that disposition instead.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from pathlib import Path

import pytest

from deap_bench.processes import dds_env
from deap_testing.rosgraph import RosGraph

# the test process's own participants (probes) use the project's DDS settings too
os.environ.update(dds_env(os.environ))
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def frozen_heap():
    """The test process's heap frozen out of the garbage collector for one test (``gc.freeze``).

    The fake board (``deap_driver.fake_board``) streams from threads of the test process
    itself. A suite run grows that process's heap until a full collection takes 50-145 ms
    (measured on the tests before ``test_bench_serial``), which stops the board's threads
    as an unplugged board would: a driver then rightly reports a stale sensor. Frozen
    objects are not traversed, so during the test a collection sees only what the test
    allocated. Modules with a fake board use it (``pytestmark``).
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@pytest.fixture
def ros_graph(tmp_path: Path, request: pytest.FixtureRequest):
    graph = RosGraph(tmp_path)
    try:
        yield graph
    finally:
        graph.close()
        report = getattr(request.node, 'rep_call', None)
        if report is not None and report.failed:
            for process in graph.processes:
                sys.stderr.write(f'\n----- {process.log_path.name} -----\n{process.output()[-4000:]}')


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)
