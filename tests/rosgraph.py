"""Run deap-bench nodes as separate processes and talk to them over DDS.

The process side is ``deap_bench.processes`` (the demo uses it too):
:class:`DomainLease` hands every test its own ``ROS_DOMAIN_ID`` (a file lock
per id keeps concurrent runs on one machine apart), :func:`resolve_executable`
finds ``<prefix>/lib/<pkg>/<exe>`` through the ament index exactly as
``ros2 run`` does, and :class:`NodeProcess` is one started node whose stop
always ends it (SIGINT, then SIGTERM, then SIGKILL). Discovery stays on
localhost. What this module adds for tests:

* :class:`Probe` is the test's own rclpy node in its own context, spun in a
  background thread with timeouts; tests wait on its conditions, never on
  sleeps.
* :func:`parameter_value` turns a command-line string into the
  ``rcl_interfaces/ParameterValue`` that ``ros2 param set`` sends (a YAML
  guess of the type), and :meth:`Probe.set_parameters` sends it through the
  node's ``set_parameters`` service as ``ros2 param set`` does.
* :class:`RosGraph` is the processes and the probe of one test.
* :func:`process_state` says what a process that stopped answering is doing
  (its state, CPU over a second, and its threads' native stacks where gdb is
  installed), for a failure message.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from deap_bench.processes import DomainLease, NodeProcess, resolve_executable, ros_args, ros_env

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


def parameter_value(text: str):
    """The ``ParameterValue`` that ``ros2 param set NODE NAME TEXT`` sends.

    ros2param guesses the type with a YAML load: ``2`` is an integer, ``2.0``
    a double, ``.nan`` a NaN double, ``true`` a bool, ``[1, 2]`` an array and
    anything else (``nan`` included) a string.
    """
    from rcl_interfaces.msg import ParameterType, ParameterValue
    value = ParameterValue()
    try:
        guess = yaml.safe_load(text)
    except yaml.YAMLError:
        guess = text
    if isinstance(guess, bool):
        value.type, value.bool_value = ParameterType.PARAMETER_BOOL, guess
    elif isinstance(guess, int):
        value.type, value.integer_value = ParameterType.PARAMETER_INTEGER, guess
    elif isinstance(guess, float):
        value.type, value.double_value = ParameterType.PARAMETER_DOUBLE, guess
    elif isinstance(guess, list) and guess and all(isinstance(v, bool) for v in guess):
        value.type, value.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, guess
    elif isinstance(guess, list) and guess and all(
            isinstance(v, int) and not isinstance(v, bool) for v in guess):
        value.type, value.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, guess
    elif isinstance(guess, list) and guess and all(isinstance(v, float) for v in guess):
        value.type, value.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, guess
    elif isinstance(guess, list) and guess and all(isinstance(v, str) for v in guess):
        value.type, value.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, guess
    else:
        value.type, value.string_value = ParameterType.PARAMETER_STRING, text
    return value


@dataclass
class Inbox:
    """Messages received on one topic, with their arrival times (monotonic s)."""

    topic: str
    messages: list = field(default_factory=list)
    times: list = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def _add(self, msg) -> None:
        with self.cond:
            self.messages.append(msg)
            self.times.append(time.monotonic())
            self.cond.notify_all()

    def __len__(self) -> int:
        with self.cond:
            return len(self.messages)

    def last(self):
        with self.cond:
            return self.messages[-1] if self.messages else None

    def snapshot(self) -> tuple[list, list]:
        with self.cond:
            return list(self.messages), list(self.times)

    def wait_for(self, predicate: Callable[[list], bool], timeout: float, what: str) -> list:
        """Wait until ``predicate(messages)`` holds; return the messages."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not predicate(self.messages):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f'timed out after {timeout:g} s waiting for {what} on {self.topic} '
                        f'({len(self.messages)} messages received)')
                self.cond.wait(left)
            return list(self.messages)

    def wait_count(self, count: int, timeout: float) -> list:
        return self.wait_for(lambda m: len(m) >= count, timeout, f'{count} messages')


#: A parameter request without a reply this long is sent again (idempotent requests only):
#: a reply the server sent before it had matched the client's reply reader is lost. Long
#: enough that a slow reply is not doubled (a recorder records each set it sees).
RESEND_AFTER_S = 5.0


class Probe:
    """The test's own node, in its own context on the test's domain."""

    def __init__(self, domain_id: int, name: str = 'test_probe') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        # the EventsExecutor takes a quarter of the SingleThreadedExecutor's CPU
        # at 1 kHz, which the nodes under test need; spun with timeouts only
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='probe-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us at close
                if self._stop.is_set():
                    return
                raise

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    # --- topics ---------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, qos: Any = 10) -> Inbox:
        inbox = Inbox(topic)
        self.node.create_subscription(msg_type, topic, inbox._add, qos)
        return inbox

    def subscribe_decoded(self, msg_type, topic: str, qos: Any = 10) -> Inbox:
        """Like :meth:`subscribe`, taken raw and decoded (deap_common.cdr tuples): a light observer."""
        from deap_common import rosutil
        inbox = Inbox(topic)
        rosutil.subscribe_decoded(self.node, msg_type, topic, inbox._add, qos)
        return inbox

    def publisher(self, msg_type, topic: str, qos: Any = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_until(self, predicate: Callable[[], bool], timeout: float, what: str,
                   poll_s: float = 0.02) -> None:
        """Wait for a graph condition (no event exists for those in rclpy)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')
            time.sleep(poll_s)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 10.0) -> None:
        self.wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                        f'{count} subscriber(s) on {publisher.topic_name}')

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 10.0) -> None:
        self.wait_until(lambda: self.node.count_publishers(topic) >= count, timeout,
                        f'{count} publisher(s) on {topic}')

    # --- services ---------------------------------------------------------------
    def call(self, srv_type, service: str, request, timeout: float = 10.0, *,
             resend_after_s: float | None = None):
        """Call a service and return its response (raise AssertionError on timeout).

        Clients are kept per service, as a CLI session would, so repeated
        calls cost one round trip. ``resend_after_s``: send the request again
        when no answer came in that long, for idempotent requests only (get
        and set parameters). ``wait_for_service`` returns once the request
        path is matched; a response sent before the server has matched the
        client's reply reader is lost (DDS discovery, slow on a busy machine).
        """
        key = (srv_type, service)
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self.node.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f'service {service} not available after {timeout:g} s')
        deadline = time.monotonic() + timeout
        done = threading.Event()
        futures = []
        while True:
            future = client.call_async(request)
            futures.append(future)
            future.add_done_callback(lambda _f: done.set())
            left = deadline - time.monotonic()
            until = time.monotonic() + (min(left, resend_after_s) if resend_after_s else left)
            # polled as well: rclpy hands a future's done callbacks to its executor as tasks
            # when it has one, and the EventsExecutor was seen not to run them (BenchClient._call)
            while not done.wait(0.01) and time.monotonic() < until:
                if any(f.done() for f in futures):
                    done.set()
            if done.is_set():
                return next(f for f in futures if f.done()).result()
            if time.monotonic() >= deadline:
                raise AssertionError(f'service {service} did not answer within {timeout:g} s '
                                     f'({len(futures)} request(s) sent)')

    def set_parameters(self, node: str, values: Mapping[str, Any], timeout: float = 10.0):
        """Set parameters as ``ros2 param set`` does; return the SetParametersResults.

        A str value is sent exactly as the CLI would send that text (see
        :func:`parameter_value`); other values are sent with their own type.
        """
        return self.set_parameters_each(node, list(values.items()), timeout)

    def set_parameters_each(self, node: str, items: list[tuple[str, Any]],
                            timeout: float = 10.0):
        """One SetParameters request; the node sets (or refuses) each item on its own."""
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter as RclpyParameter
        request = SetParameters.Request()
        for name, value in items:
            if isinstance(value, str):
                request.parameters.append(Parameter(name=name, value=parameter_value(value)))
            else:
                request.parameters.append(RclpyParameter(name, value=value).to_parameter_msg())
        response = self.call(SetParameters, f'{node}/set_parameters', request, timeout,
                             resend_after_s=RESEND_AFTER_S)
        return list(response.results)

    def get_parameters(self, node: str, names: list[str], timeout: float = 10.0) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        request = GetParameters.Request(names=names)
        response = self.call(GetParameters, f'{node}/get_parameters', request, timeout,
                             resend_after_s=RESEND_AFTER_S)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}


class RosGraph:
    """The processes and the probe of one test, on one leased domain."""

    def __init__(self, log_dir: Path) -> None:
        self._lease = DomainLease()
        self.domain_id = self._lease.domain_id
        self.log_dir = log_dir
        self.processes: list[RosProcess] = []
        self._probe: Probe | None = None

    @property
    def env(self) -> dict[str, str]:
        return ros_env(self.domain_id)

    def launch(self, package: str, executable: str, *args: str,
               params: Mapping[str, Any] | None = None, params_file: str | Path | None = None,
               remap: Mapping[str, str] | None = None, name: str | None = None,
               env: Mapping[str, str] | None = None) -> RosProcess:
        """Start ``ros2 run package executable args --ros-args ...`` as a process."""
        argv = [resolve_executable(package, executable), *args,
                *ros_args(params=params, params_file=params_file, remap=remap, node_name=name)]
        tag = name or executable
        log_path = self.log_dir / f'{len(self.processes):02d}-{package}-{tag}.log'
        process = NodeProcess(argv, {**self.env, **(env or {})}, log_path)
        self.processes.append(process)
        return process

    def launch_python(self, code: str, name: str = 'script') -> RosProcess:
        """Start ``python -c code`` as a process of this graph (for ad-hoc peers)."""
        log_path = self.log_dir / f'{len(self.processes):02d}-python-{name}.log'
        process = NodeProcess([sys.executable, '-c', code], self.env, log_path)
        self.processes.append(process)
        return process

    @property
    def probe(self) -> Probe:
        if self._probe is None:
            self._probe = Probe(self.domain_id)
        return self._probe

    def close(self) -> None:
        errors = []
        for process in reversed(self.processes):
            try:
                process.stop()
            except Exception as exc:  # keep ending the others
                errors.append(exc)
        if self._probe is not None:
            self._probe.close()
        self._lease.release()
        if errors:
            raise errors[0]
