"""Run deap-bench nodes as separate processes and talk to them over DDS: the tests' names for the product's.

The processes are :class:`deap_bench.starter.BenchStarter`'s (a leased
``ROS_DOMAIN_ID`` per test, nodes resolved through the ament index exactly as
``ros2 run`` does, every process ended at the end: SIGINT, SIGTERM, SIGKILL);
the test's own node is :class:`deap_bench.observer.Observer`. What this module
adds for tests:

* :class:`Probe`: the observer spun in a background thread whose waits fail
  as assertions (``timeout`` in seconds, as the tests pass it);
* :class:`RosGraph`: the processes and the probe of one test, with its logs
  named ``NN-package-node.log``;
* :func:`process_state`: what a process that stopped answering is doing (its
  state, CPU over a second, and its threads' native stacks where gdb is
  installed), for a failure message.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deap_bench import observer
from deap_bench.observer import parameter_value  # noqa: F401  (a name the tests import from here)
from deap_bench.processes import NodeProcess
from deap_bench.starter import BenchStarter

RosProcess = NodeProcess  # the tests' name for a started node


def process_state(pid: int, *, stacks: bool = True) -> str:
    """What process ``pid`` is doing, in a few lines: for the message of a failed wait.

    Its state letter and the CPU seconds it used over one second (a spin at 100 %
    reads about 1.0) from ``/proc``, and with ``stacks`` and gdb installed, the
    native stacks of its threads (``thread apply all bt``; an executor stuck in C++
    shows there, not in a Python traceback).
    """
    def cpu() -> tuple[str, float]:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return fields[0], (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    try:
        state, before = cpu()
        time.sleep(1.0)  # a measurement window, not synchronisation
        _, after = cpu()
    except (OSError, IndexError, ValueError) as exc:
        return f'pid {pid}: no state ({exc})'
    lines = [f'pid {pid}: state {state}, {after - before:.2f} s of CPU in 1 s']
    gdb = shutil.which('gdb')
    if stacks and gdb:
        try:
            out = subprocess.run([gdb, '-p', str(pid), '-batch', '-ex', 'thread apply all bt 12'],
                                 capture_output=True, text=True, timeout=30.0).stdout
        except subprocess.TimeoutExpired:
            out = 'gdb timed out'
        lines.append('\n'.join(line for line in out.splitlines() if line.startswith(('#', 'Thread'))))
    return '\n'.join(lines)


@dataclass
class Inbox(observer.Inbox):
    """:class:`deap_bench.observer.Inbox` whose waits fail as assertions."""

    timeout_error = AssertionError

    def wait_for(self, predicate: Callable[[list], bool], timeout: float, what: str) -> list:
        return super().wait_for(predicate, timeout, what)

    def wait_count(self, count: int, timeout: float) -> list:
        return super().wait_count(count, timeout)


class Probe(observer.Observer):
    """The test's own node, in its own context on the test's domain, spun in a thread."""

    timeout_error = AssertionError
    inbox_type = Inbox

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        super().__init__(domain_id, name, executor='events', spin_in_thread=True)

    def wait_until(self, predicate: Callable[[], bool], timeout: float, what: str,
                   poll_s: float = 0.02) -> None:
        """Wait for a graph condition (checked every ``poll_s``)."""
        super().wait_until(predicate, timeout, what, poll_s=poll_s)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 10.0) -> None:
        super().wait_for_subscribers(publisher, count, timeout)

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 10.0) -> None:
        super().wait_for_publishers(topic, count, timeout)

    def call(self, srv_type: Any, service: str, request: Any, timeout: float = 10.0, *,
             resend_after_s: float | None = None) -> Any:
        return super().call(srv_type, service, request, timeout, resend_after_s=resend_after_s)

    def set_parameters(self, node: str, values: Mapping[str, Any], timeout: float = 10.0) -> list:
        """Set parameters as ``ros2 param set`` does; return the SetParametersResults."""
        return super().set_parameters(node, values, timeout)

    def set_parameters_each(self, node: str, items: list[tuple[str, Any]], timeout: float = 10.0) -> list:
        """One SetParameters request; the node sets (or refuses) each item on its own."""
        return super().set_parameters(node, items, timeout)

    def get_parameters(self, node: str, names: list[str], timeout: float = 10.0) -> dict:
        return super().get_parameters(node, names, timeout)


class RosGraph(BenchStarter):
    """The processes and the probe of one test, on one leased domain."""

    def __init__(self, log_dir: Path) -> None:
        super().__init__(log_dir)
        self._probe: Probe | None = None

    def run(self, package: str, executable: str, *args: str, node_name: str | None = None,
            name: str | None = None, **kwargs: Any) -> RosProcess:
        """:meth:`BenchStarter.run`, its log named ``NN-package-node.log``."""
        return super().run(package, executable, *args, node_name=node_name,
                           name=name or f'{package}-{node_name or executable}', **kwargs)

    def launch(self, package: str, executable: str, *args: str,
               params: Mapping[str, Any] | None = None, params_file: str | Path | None = None,
               remap: Mapping[str, str] | None = None, name: str | None = None,
               env: Mapping[str, str] | None = None) -> RosProcess:
        """Start ``ros2 run package executable args --ros-args ...`` as a process (``name``: the node's)."""
        return self.run(package, executable, *args, params=params, params_file=params_file, remap=remap,
                        node_name=name, env=env)

    def launch_python(self, code: str, name: str = 'script') -> RosProcess:
        """Start ``python -c code`` as a process of this graph (for ad-hoc peers)."""
        return self.start([sys.executable, '-c', code], name=f'python-{name}')

    @property
    def probe(self) -> Probe:
        if self._probe is None:
            self._probe = Probe(self.domain_id)
        return self._probe

    def close(self) -> None:
        """Stop every process, then close the probe and release the domain."""
        try:
            self.stop_all()
        finally:
            try:
                if self._probe is not None:
                    self._probe.close()
            finally:
                self.release()
