"""Watch a running bench: one rclpy node of its own that subscribes, publishes, calls and waits.

:class:`Observer` is the one observer of the demo (:mod:`deap_bench.bench_client`),
the integration tests (``tests/rosgraph.py``) and the benchmarks (``bench/``):
a node in an rclpy context of its own on the bench's ``ROS_DOMAIN_ID``, with no
signal handlers (Ctrl-C and SIGTERM stay the caller's), spun with timeouts
only -- by a background thread (``spin_in_thread=True``: the demo and the
tests, which wait on conditions) or from the calling thread
(``spin_in_thread=False``: the benchmarks, which spin between measurements
and keep every callback in one thread). Every wait ends on an event or a
timeout, never on a bare sleep, and raises :attr:`Observer.timeout_error`
(:class:`TimeoutError` unless a subclass says otherwise) naming what was
missing.

What it keeps of a topic:

* :class:`Inbox` (:meth:`Observer.subscribe`): the messages and their arrival
  times (monotonic s), with a condition to wait on;
* :class:`Recording` (:meth:`Observer.record`): only the arrival time
  (``time.time_ns``) and the CDR bytes of each message, a callback as short as
  it gets, deserialised after the run.

Services and parameters are called as the ROS 2 CLI calls them:
:meth:`Observer.set_parameters` sends what ``ros2 param set`` sends
(:func:`parameter_value` for text), :meth:`Observer.get_parameters` what
``ros2 param get`` does.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import yaml

#: A parameter request without a reply this long is sent again (idempotent requests only):
#: a reply the server sent before the client's reply reader had matched the server's reply
#: writer is lost (rmw_fastrtps waits only for the writer's side of that match). Long
#: enough that a slow reply is not doubled (a recorder records each set it sees).
RESEND_AFTER_S = 5.0
#: How often a wait re-checks its condition when no message woke it [s].
POLL_S = 0.05
#: How often a service call checks its future [s] (rclpy hands a future's done callbacks
#: to the executor as tasks, and the EventsExecutor does not run them: the future is polled).
CALL_POLL_S = 0.005


def parameter_value(text: str) -> Any:
    """The ``rcl_interfaces/ParameterValue`` that ``ros2 param set NODE NAME TEXT`` sends.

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

    #: What :meth:`wait_for` raises when its time is up.
    timeout_error: ClassVar[type[Exception]] = TimeoutError

    topic: str
    messages: list = field(default_factory=list)
    times: list = field(default_factory=list)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def _add(self, msg: Any) -> None:
        with self.cond:
            self.messages.append(msg)
            self.times.append(time.monotonic())
            self.cond.notify_all()

    def __len__(self) -> int:
        with self.cond:
            return len(self.messages)

    def last(self) -> Any:
        with self.cond:
            return self.messages[-1] if self.messages else None

    def snapshot(self) -> tuple[list, list]:
        with self.cond:
            return list(self.messages), list(self.times)

    def wait_for(self, predicate: Callable[[list], bool], timeout_s: float, what: str) -> list:
        """Wait until ``predicate(messages)`` holds; return the messages."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not predicate(self.messages):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise self.timeout_error(
                        f'timed out after {timeout_s:g} s waiting for {what} on {self.topic} '
                        f'({len(self.messages)} messages received)')
                self.cond.wait(left)
            return list(self.messages)

    def wait_count(self, count: int, timeout_s: float) -> list:
        return self.wait_for(lambda m: len(m) >= count, timeout_s, f'{count} messages')


@dataclass
class Recording:
    """What :meth:`Observer.record` keeps of one topic: arrival ns and CDR bytes per message."""

    topic: str
    msg_type: Any
    arrival_ns: list[int] = field(default_factory=list)
    raw: list[bytes] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.raw)

    def callback(self, data: bytes) -> None:
        self.arrival_ns.append(time.time_ns())  # first: the arrival time of the message
        self.raw.append(data)

    def clear(self) -> None:
        self.arrival_ns.clear()
        self.raw.clear()

    def messages(self) -> list[Any]:
        """Deserialise everything received (after the run; costs ~10 us per message)."""
        from rclpy.serialization import deserialize_message
        return [deserialize_message(data, self.msg_type) for data in self.raw]


class Observer:
    """A node of its own on ``domain_id`` (see the module docstring). Use as a context manager.

    ``executor``: ``'events'`` (rclpy's EventsExecutor, a quarter of the
    SingleThreadedExecutor's CPU at 1 kHz) or ``'single'`` (the
    SingleThreadedExecutor, which runs tasks: :meth:`in_spin_thread`).
    ``start=False`` leaves the spin thread to :meth:`start`, for a subclass
    that creates its entities before anything spins.
    """

    #: What a wait of this observer raises when its time is up.
    timeout_error: ClassVar[type[Exception]] = TimeoutError
    #: The inbox class of :meth:`subscribe`.
    inbox_type: ClassVar[type[Inbox]] = Inbox

    def __init__(self, domain_id: int, name: str = 'observer', *,
                 executor: Literal['events', 'single'] = 'events', spin_in_thread: bool = True,
                 start: bool = True) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        if executor == 'events':
            from rclpy.experimental import EventsExecutor
            self.executor: Any = EventsExecutor(context=self.context)
        elif executor == 'single':
            from rclpy.executors import SingleThreadedExecutor
            self.executor = SingleThreadedExecutor(context=self.context)
        else:
            raise ValueError(f"executor must be 'events' or 'single', got {executor!r}")
        self._runs_tasks = executor == 'single'
        self.executor.add_node(self.node)
        #: notified on every message of :meth:`watch` (and of the inboxes' own conditions)
        self.cond = threading.Condition()
        self.spin_in_thread = spin_in_thread
        self._clients: dict[tuple[Any, str], Any] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if start:
            self.start()

    # ------------------------------------------------------------ spinning
    def start(self) -> None:
        """Start the spin thread (``spin_in_thread``; nothing otherwise)."""
        if self.spin_in_thread and self._thread is None:
            self._thread = threading.Thread(target=self._spin, name=f'{self.node.get_name()}-spin', daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=POLL_S)
            except Exception:  # the context went down under us while closing
                if self._stop.is_set() or not self.context.ok():
                    return
                raise

    def spin_once(self, timeout_s: float) -> None:
        """Run the next callback, or wait ``timeout_s`` for one (``spin_in_thread=False`` only).

        Raises:
            RuntimeError: the observer is spun by its own thread.
        """
        if self.spin_in_thread:
            raise RuntimeError('spin_once: this observer is spun by its own thread')
        self.executor.spin_once(timeout_sec=timeout_s)

    def _pause(self, seconds: float) -> None:
        """Let ``seconds`` pass while callbacks run: spin them here, or wait for the spin thread."""
        if self.spin_in_thread:
            self._stop.wait(seconds)
        else:
            self.executor.spin_once(timeout_sec=seconds)

    def spin_for(self, seconds: float, every: Callable[[], None] | None = None, every_s: float = 1.0) -> None:
        """Process callbacks for ``seconds``; call ``every()`` about every ``every_s``."""
        end = time.monotonic() + seconds
        next_every = time.monotonic() + every_s
        while (left := end - time.monotonic()) > 0:
            self._pause(min(POLL_S, left))
            if every is not None and time.monotonic() >= next_every:
                every()
                next_every += every_s

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str, *,
                   alive: Callable[[], None] | None = None, poll_s: float = POLL_S) -> float:
        """Wait until ``predicate()`` holds; return the seconds it took.

        Checked on every message of :meth:`watch` and at least every ``poll_s``
        (graph conditions such as a subscriber count have no event in rclpy).
        ``alive()`` is called between checks and may raise (a node that exited).

        Raises:
            timeout_error: not within ``timeout_s``.
        """
        start = time.monotonic()
        deadline = start + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                raise self.timeout_error(f'timed out after {timeout_s:g} s waiting for {what}')
            if self.spin_in_thread:
                with self.cond:
                    if not predicate():
                        self.cond.wait(min(left, poll_s))
            else:
                self.executor.spin_once(timeout_sec=min(left, poll_s))
            if alive is not None:
                alive()
        return time.monotonic() - start

    def in_spin_thread(self, fn: Callable[[], Any], timeout_s: float = 5.0) -> Any:
        """Run ``fn`` where the executor runs and return its result.

        With the SingleThreadedExecutor spun by the thread, entities are created
        and destroyed in that thread (a task): destroying one while the executor
        waits on it in another thread breaks the executor. Otherwise ``fn`` runs here.
        """
        thread = self._thread
        if not self._runs_tasks or thread is None or threading.current_thread() is thread:
            return fn()
        done = threading.Event()
        box: dict[str, Any] = {}

        def run() -> None:
            try:
                box['value'] = fn()
            except BaseException as exc:  # handed to the caller
                box['error'] = exc
            finally:
                done.set()
        self.executor.create_task(run)
        if not done.wait(timeout_s):
            raise self.timeout_error(f'the executor of {self.node.get_name()} did not run a task '
                                     f'within {timeout_s:g} s')
        if 'error' in box:
            raise box['error']
        return box.get('value')

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
        finally:
            try:
                self.node.destroy_node()
            finally:
                self.context.try_shutdown()

    def __enter__(self) -> Observer:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ topics
    def notify(self, apply: Callable[[], None]) -> None:
        """Run ``apply`` (store what a message says) under :attr:`cond` and wake the waits."""
        with self.cond:
            apply()
            self.cond.notify_all()

    def watch(self, msg_type: Any, topic: str, callback: Callable[[Any], None], qos: Any) -> Any:
        """Subscribe ``callback`` to ``topic``; it runs under :attr:`cond` and wakes the waits."""
        return self.in_spin_thread(lambda: self.node.create_subscription(
            msg_type, topic, lambda msg: self.notify(lambda: callback(msg)), qos))

    def unwatch(self, subscription: Any) -> None:
        self.in_spin_thread(lambda: self.node.destroy_subscription(subscription))

    def subscribe(self, msg_type: Any, topic: str, qos: Any = 10) -> Inbox:
        """Keep every message of ``topic`` in an :class:`Inbox`."""
        inbox = self.inbox_type(topic)
        self.node.create_subscription(msg_type, topic, inbox._add, qos)
        return inbox

    def subscribe_decoded(self, msg_type: Any, topic: str, qos: Any = 10) -> Inbox:
        """Like :meth:`subscribe`, taken raw and decoded (deap_common.cdr tuples): a light observer."""
        from deap_common import rosutil
        inbox = self.inbox_type(topic)
        rosutil.subscribe_decoded(self.node, msg_type, topic, inbox._add, qos)
        return inbox

    def record(self, msg_type: Any, topic: str, qos: Any) -> Recording:
        """Subscribe ``topic`` raw; every message's arrival time and bytes go to a :class:`Recording`."""
        rec = Recording(topic, msg_type)
        self.node.create_subscription(msg_type, topic, rec.callback, qos, raw=True)
        return rec

    def publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def subscriber_count(self, topic: str) -> int:
        """Subscriptions on ``topic`` in the graph (this node's own included)."""
        return self.node.count_subscribers(topic)

    def wait_subscribers(self, topic: str, count: int = 1, timeout_s: float = 20.0) -> None:
        """Wait until ``topic`` has at least ``count`` subscriptions (e.g. a recorder's)."""
        self.wait_until(lambda: self.node.count_subscribers(topic) >= count, timeout_s,
                        f'{count} subscriber(s) on {topic}', poll_s=0.02)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout_s: float = 10.0) -> None:
        """Wait until ``publisher`` has matched at least ``count`` subscriptions."""
        self.wait_until(lambda: publisher.get_subscription_count() >= count, timeout_s,
                        f'{count} subscriber(s) on {publisher.topic_name}', poll_s=0.02)

    def wait_for_publishers(self, topic: str, count: int = 1, timeout_s: float = 10.0) -> None:
        self.wait_until(lambda: self.node.count_publishers(topic) >= count, timeout_s,
                        f'{count} publisher(s) on {topic}', poll_s=0.02)

    # ------------------------------------------------------------ services and parameters
    def _client(self, srv_type: Any, service: str) -> Any:
        key = (srv_type, service)
        client = self._clients.get(key)
        if client is None:  # kept for the next call: no entity is destroyed while spinning
            client = self._clients[key] = self.in_spin_thread(lambda: self.node.create_client(srv_type, service))
        return client

    def call(self, srv_type: Any, service: str, request: Any, timeout_s: float = 10.0, *,
             resend_after_s: float | None = None, until: Callable[[], bool] | None = None) -> Any:
        """Call a service and return its response.

        Clients are kept per service, as a CLI session would, so repeated calls
        cost one round trip. ``resend_after_s``: send the request again when no
        answer came in that long, for idempotent requests only (get and set
        parameters): a response sent before the client's reply reader has matched
        the server's reply writer is lost (DDS discovery, slow on a busy machine). ``until``:
        stop waiting and return None once it holds (the server shows by other
        means that it got the request, and its reply may be lost).

        Raises:
            timeout_error: the service is not there, or no answer within ``timeout_s``.
        """
        client = self._client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise self.timeout_error(f'service {service} not available after {timeout_s:g} s')
        deadline = time.monotonic() + timeout_s
        futures = []
        while True:
            futures.append(client.call_async(request))
            left = deadline - time.monotonic()
            resend_at = time.monotonic() + (min(left, resend_after_s) if resend_after_s else left)
            while time.monotonic() < resend_at:
                done = next((f for f in futures if f.done()), None)
                if done is not None:
                    return done.result()
                if until is not None and until():
                    return None
                self._pause(CALL_POLL_S)
            done = next((f for f in futures if f.done()), None)
            if done is not None:
                return done.result()
            if time.monotonic() >= deadline:
                raise self.timeout_error(f'service {service} did not answer within {timeout_s:g} s '
                                         f'({len(futures)} request(s) sent)')

    def set_parameters(self, node: str, values: Mapping[str, Any] | Sequence[tuple[str, Any]],
                       timeout_s: float = 10.0) -> list[Any]:
        """Set parameters as ``ros2 param set`` does; return the SetParametersResults.

        A str value is sent exactly as the CLI would send that text
        (:func:`parameter_value`); other values are sent with their own type.
        One request (``values`` as pairs may name a parameter twice): the node
        sets (or refuses) each on its own.
        """
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter as RclpyParameter
        request = SetParameters.Request()
        items = list(values.items()) if isinstance(values, Mapping) else list(values)
        for name, value in items:
            if isinstance(value, str):
                request.parameters.append(Parameter(name=name, value=parameter_value(value)))
            else:
                request.parameters.append(RclpyParameter(name, value=value).to_parameter_msg())
        response = self.call(SetParameters, f'{node}/set_parameters', request, timeout_s,
                             resend_after_s=RESEND_AFTER_S)
        return list(response.results)

    def activate(self, node: str, timeout_s: float = 10.0, attempts: int = 5, wait_s: float = 0.5) -> bool:
        """``ros2 lifecycle set NODE activate``, tried up to ``attempts`` times ``wait_s`` apart.

        For a node that may refuse for a while (the HV driver refuses while the load cell is
        stale: a start-up burst on a busy machine). True once it accepted, False if it
        refused every time (its log says why).

        Raises:
            timeout_error: the node's change_state service is not there or did not answer.
        """
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        request = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
        for attempt in range(attempts):
            if self.call(ChangeState, f'{node}/change_state', request, timeout_s).success:
                return True
            if attempt + 1 < attempts:
                self.spin_for(wait_s)
        return False

    def get_parameters(self, node: str, names: Sequence[str], timeout_s: float = 10.0) -> dict[str, Any]:
        """Current values of parameters of a running node, as ``ros2 param get`` reads them."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        request = GetParameters.Request(names=list(names))
        response = self.call(GetParameters, f'{node}/get_parameters', request, timeout_s,
                             resend_after_s=RESEND_AFTER_S)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}


__all__ = ['CALL_POLL_S', 'Inbox', 'Observer', 'POLL_S', 'RESEND_AFTER_S', 'Recording', 'parameter_value']
