"""ROS plumbing shared by every deap-bench node: parameters, QoS and spinning.

Kept out of the pure modules (``deap_model``, the control laws, the
driver logic): only node modules import this.

* :class:`ParameterBinding` declares a node's parameters from
  :class:`deap_common.params.ParamSpec` tuples, each with a
  ``ParameterDescriptor`` (description with unit, range, read-only), and
  refuses NaN, infinite, out-of-range, wrongly typed and otherwise invalid
  values with a reason that ``ros2 param set`` prints. Accepted changes reach
  the node through one callback after they are set.
* QoS profiles, named for what they carry (docs/topics-and-parameters.md lists them per topic).
* :func:`spin` runs a node -- or several, the composed bench -- with one
  EventsExecutor, spun with timeouts (its ``spin()`` ignores SIGINT), handles
  SIGINT, SIGTERM, SIGHUP and SIGQUIT itself so that a node can still publish
  while it shuts down (the HV driver ramps to 0), and always destroys the
  nodes and the context. A callback that raises (a bug) still gets the
  shutdown hooks run -- the HV ramps to 0 -- before the exception ends the
  process. :func:`run` and :func:`run_nodes` are a node process's whole life.
  The process runs on SCHED_FIFO when a node asks for it (``thread_priority``,
  :mod:`deap_common.scheduling`).
* :func:`guard_services` makes every service of a node answer a request it
  cannot serve with a failure and the reason (in the response where the type
  has a field for it, in the node's log always) instead of raising out of the
  executor, which would end the process; a lifecycle ``change_state`` for a
  transition the current state does not have is refused before rclpy's state
  machine raises "Transition is not registered". :func:`spin` guards every
  node it runs.
* :func:`subscribe_decoded` takes a 1 kHz stream raw and decodes the few
  numbers a loop reads (:mod:`deap_common.cdr`).
"""

from __future__ import annotations

import gc
import math
import signal
import struct
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions

from deap_common.params import ParamSpec

#: History kept by the publishers of streams and commands: 1 s of a 1 kHz stream. A
#: subscriber that takes every sample (the recorder, a test's observer) at the normal
#: priority may fall that far behind on a busy machine before a sample is dropped; the
#: publisher never waits for it (keep-last).
STREAM_HISTORY_DEPTH = 1000
#: What a sensor stream is published with: reliable, so that a recorder can
#: ask for every sample, while best-effort subscribers still match.
SENSOR_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY_DEPTH,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
#: What a control loop subscribes to a sensor with: the newest sample matters.
SENSOR_SUB_QOS = qos_profile_sensor_data
#: Commands and states that must not be lost.
RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: Latched values a late subscriber must still get (run configuration).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=spec.full_description, read_only=spec.read_only)
    kind = spec.value_type
    if kind is float and (spec.min is not None or spec.max is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min if spec.min is not None else -math.inf),
            to_value=float(spec.max if spec.max is not None else math.inf),
            step=0.0)]
    elif kind is int and (spec.min is not None or spec.max is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.min if spec.min is not None else -2**63),
            to_value=int(spec.max if spec.max is not None else 2**63 - 1),
            step=1)]
    if spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return descriptor


class ParameterBinding:
    """A node's declared parameters, validated against their specs.

    ``validator(values)`` may refuse a consistent-looking change for a reason
    only the node knows (a set point range with min above max, a controller
    type that cannot start now) by returning a reason string; it sees the
    full set of values as they would be after the change. ``on_change``
    gets the new values after rclpy has stored them.
    """

    def __init__(self, node: Node, specs: Iterable[ParamSpec], *,
                 validator: Callable[[dict[str, Any]], str | None] | None = None,
                 on_change: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._node = node
        self.specs = {spec.name: spec for spec in specs}
        self._validator = validator
        self._on_change = on_change
        self._lock = threading.Lock()
        # Refuse before declaring too, so that a bad --params-file value is
        # reported by name instead of half-configuring the node.
        node.add_on_set_parameters_callback(self._check)
        for spec in self.specs.values():
            node.declare_parameter(spec.name, spec.default, _descriptor(spec))
        self.values = {name: spec.check(node.get_parameter(name).value)
                       for name, spec in self.specs.items()}
        reason = self._validator(dict(self.values)) if self._validator else None
        if reason:
            raise ValueError(f'invalid start-up parameters: {reason}')
        node.add_post_set_parameters_callback(self._applied)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _check(self, parameters: list[Parameter]) -> SetParametersResult:
        proposed = dict(getattr(self, 'values', {}))
        for parameter in parameters:
            if not parameter.name:
                # rclpy would declare it: a set of an undeclared name is refused, but not of ''
                return SetParametersResult(successful=False,
                                           reason='a parameter name must not be empty')
            spec = self.specs.get(parameter.name)
            if spec is None:
                continue  # use_sim_time and other rclpy-owned parameters
            if parameter.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} cannot be undeclared')
            try:
                proposed[parameter.name] = spec.check(parameter.value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if self._validator is not None and len(proposed) == len(self.specs):
            reason = self._validator(proposed)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter]) -> None:
        changed = {}
        for parameter in parameters:
            spec = self.specs.get(parameter.name)
            if spec is not None:
                changed[parameter.name] = spec.check(parameter.value)
        if not changed:
            return
        with self._lock:
            self.values.update(changed)
        if self._on_change is not None:
            self._on_change(changed)


#: What a guarded service answers at most in its ``message``/``reason`` [characters]: the
#: reason of a failure, not a dump of a huge request.
MAX_REASON_CHARS = 500


def _short(text: str) -> str:
    return text if len(text) <= MAX_REASON_CHARS else text[:MAX_REASON_CHARS - 3] + '...'


def failure_response(srv_type: type, request: Any, reason: str) -> Any:
    """A response of ``srv_type`` that says the request failed and why.

    Fills the fields that services of this project and of ROS use for it:
    ``success``/``message`` (std_srvs/Trigger, lifecycle ChangeState has only
    ``success``), ``successful``/``reason`` of a ``result`` (SetParametersAtomically)
    or of one ``results`` entry per requested parameter (SetParameters). Other
    types (the parameter queries) answer empty, which their clients read as
    "nothing of that name".
    """
    response = srv_type.Response()
    fields = response.get_fields_and_field_types()
    reason = _short(reason)
    if 'success' in fields:
        response.success = False
    if 'message' in fields and fields['message'] == 'string':
        response.message = reason
    if 'result' in fields and fields['result'] == 'rcl_interfaces/SetParametersResult':
        response.result = SetParametersResult(successful=False, reason=reason)
    if 'results' in fields and fields['results'] == 'sequence<rcl_interfaces/SetParametersResult>':
        count = len(getattr(request, 'parameters', ()) or ()) or 1
        response.results = [SetParametersResult(successful=False, reason=reason)
                            for _ in range(count)]
    return response


def _guard_callback(node: Node, service: Any, callback: Callable[[Any, Any], Any]) -> Callable:
    logger = node.get_logger()
    try:
        name = service.service_name  # resolved: /hv_amplifier/reset, not ~/reset
    except Exception:
        name = service.srv_name
    srv_type = service.srv_type

    def guarded(request: Any, response: Any) -> Any:
        try:
            return callback(request, response)
        except Exception as exc:
            reason = f'{type(exc).__name__}: {exc}'
            logger.error(f'{name}: request failed: {_short(reason)}')
            return failure_response(srv_type, request, reason)

    guarded.__wrapped__ = callback
    if srv_type is not SetParameters:
        return guarded

    def each(request: Any, response: Any) -> Any:
        # one item at a time, as rclpy sets them: a bad item (a type code that does not exist
        # raises in rclpy) is refused alone, and the others get their own results
        for parameter in request.parameters:
            single = SetParameters.Request(parameters=[parameter])
            response.results.extend(guarded(single, SetParameters.Response()).results)
        return response

    each.__wrapped__ = callback
    return each


def _transition_refusal(node: Node, request: Any) -> str | None:
    """Why a lifecycle ``change_state`` request cannot be carried out now, or None if it can."""
    machine = node._state_machine
    _state_id, state_label = machine.current_state
    available = machine.available_transitions  # (id, label, start id, start, goal id, goal)
    label = request.transition.label
    if label:
        wanted = f'{label!r}'
        found = any(t[1] == label for t in available)
    else:
        wanted = f'id {request.transition.id}'
        found = any(t[0] == request.transition.id for t in available)
    if found:
        return None
    names = ', '.join(f'{t[1]} (id {t[0]})' for t in available) or 'none'
    return (f'transition {wanted} is not available in state {state_label!r}; '
            f'available: {names}')


def _guard_change_state(node: Node, service: Any) -> None:
    callback = service.callback
    logger = node.get_logger()

    def change_state(request: Any, response: Any) -> Any:
        reason = _transition_refusal(node, request)
        if reason is not None:
            logger.warning(f'change_state refused: {reason}')
            response.success = False
            return response
        return callback(request, response)

    service.callback = change_state


def _guard_transition_callbacks(node: Node) -> None:
    """Log the exception a lifecycle transition callback raises (rclpy swallows it into
    ERROR without a word, then runs ``on_error``)."""
    callbacks = getattr(node, '_callbacks', None)
    if not isinstance(callbacks, dict):
        return
    logger = node.get_logger()
    for state_id, callback in list(callbacks.items()):
        if getattr(callback, '_deap_guarded', False):
            continue

        def logged(state: Any, _callback: Callable = callback) -> Any:
            try:
                return _callback(state)
            except Exception as exc:
                logger.error(f'lifecycle transition from {state.label!r} failed: '
                             f'{type(exc).__name__}: {exc}')
                raise

        logged._deap_guarded = True
        callbacks[state_id] = logged


def guard_services(node: Node) -> None:
    """Make every service of ``node`` answer a failure with its reason instead of raising.

    Covers the node's own services (``~/reset``, ``~/tare``), rclpy's
    parameter services (set_parameters with a parameter type that does not
    exist raises in rclpy, for one) and a lifecycle node's services:
    ``change_state`` refuses a transition the current state does not have
    (logged with the transitions it has) and any exception of a transition
    callback is logged before rclpy turns it into the ERROR transition.
    Idempotent; call it before the node is added to an executor.
    """
    change_state = getattr(node, '_service_change_state', None)
    for service in list(node.services):
        if getattr(service, '_deap_guarded', False):
            continue
        if service is change_state:
            _guard_change_state(node, service)
        service.callback = _guard_callback(node, service, service.callback)
        service._deap_guarded = True
    _guard_transition_callbacks(node)


#: What a node does on a shutdown signal (:data:`SHUTDOWN_SIGNALS`) before it is destroyed:
#: ``hook(node, spin_for)``; ``spin_for(seconds)`` keeps every node of the process running
#: meanwhile.
ShutdownHook = Callable[[Node, Callable[[float], None]], None]

#: The signals that shut a node process down through its shutdown hooks (the HV driver
#: ramps to 0): Ctrl-C, ``kill``, a closed terminal or ssh session, SIGQUIT from the keyboard.
SHUTDOWN_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


def spin(nodes: Node | Sequence[Node], *,
         on_shutdown: Callable[[Callable[[float], None]], None] | None = None,
         period_s: float = 0.1) -> None:
    """Spin ``nodes`` on one executor until a shutdown signal or context shutdown, then clean up.

    ``nodes`` is one node or several of one context (the composed bench:
    one process, one EventsExecutor, each node with its own name, parameters
    and services). Every service of every node is guarded
    (:func:`guard_services`). ``on_shutdown(spin_for)`` runs before anything is
    destroyed; it may call ``spin_for(seconds)`` to keep callbacks (timers,
    publishers) of every node working while it brings hardware to a safe state.
    It runs on any of :data:`SHUTDOWN_SIGNALS`, and also when a callback raised
    out of the executor: then the exception is logged, ``on_shutdown`` runs and
    the exception is raised again once everything is destroyed.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    if not nodes:
        raise ValueError('nothing to spin: no nodes')
    context = nodes[0].context
    executor = EventsExecutor(context=context)
    for node in nodes:
        guard_services(node)
        executor.add_node(node)
    stop = threading.Event()
    # spun until this completes, period_s at a time: the executor then runs its event loop
    # in C++ between checks, instead of returning to Python after every event
    stopped = Future()
    logger = nodes[0].get_logger()
    _schedule_process(nodes)
    # What start-up built (modules, tables, the nodes) lives as long as the process. Frozen,
    # the collector does not walk it: a collection of the older generations over it takes
    # 30-120 ms here, a gap in a 1 kHz loop; the loop's own garbage is young and cheap.
    gc.collect()
    gc.freeze()

    def request_stop(signum: int, _frame: Any) -> None:
        logger.info(f'{signal.Signals(signum).name} received, shutting down')
        stop.set()
        if not stopped.done():
            stopped.set_result(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in SHUTDOWN_SIGNALS}

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        never = Future()
        while context.ok() and (left := end - time.monotonic()) > 0:
            executor.spin_until_future_complete(never, timeout_sec=min(period_s, left))

    failure: BaseException | None = None
    try:
        try:
            while not stop.is_set() and context.ok():
                executor.spin_until_future_complete(stopped, timeout_sec=period_s)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # a callback raised out of the executor: a bug
            failure = exc
            logger.fatal('a callback raised, shutting down: ' + ''.join(
                traceback.format_exception(exc)).rstrip())
        if on_shutdown is not None and context.ok():
            try:
                on_shutdown(spin_for)
            except Exception as exc:
                if failure is None:
                    raise
                logger.fatal(f'shutdown after the failure failed too: {type(exc).__name__}: {exc}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        executor.shutdown(timeout_sec=1.0)
        for node in reversed(nodes):
            node.destroy_node()
        context.try_shutdown()
    if failure is not None:
        raise failure


def _schedule_process(nodes: Sequence[Node]) -> None:
    """SCHED_FIFO for this process at the highest ``thread_priority`` of ``nodes`` (deap_common.scheduling)."""
    from deap_common import scheduling
    name = scheduling.THREAD_PRIORITY_PARAM.name
    wanted = [(node.get_parameter(name).value, node) for node in nodes if node.has_parameter(name)]
    if not wanted:
        return
    priority, node = max(wanted, key=lambda pair: pair[0])
    reason = scheduling.configure_sched_fifo(priority)
    if reason is not None:
        node.get_logger().warning(f'the process runs at the normal priority: {reason}')
    elif priority > 0:
        locked = scheduling.lock_memory()
        node.get_logger().info(f'process on SCHED_FIFO priority {priority} (thread_priority), '
                               + ('memory locked' if locked is None else f'memory not locked: {locked}'))


def init(args: list[str] | None = None) -> None:
    """``rclpy.init`` without rclpy's own signal handlers (:func:`spin` has its own)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def run(node_factory: Callable[[], Node], args: list[str] | None = None, *,
        on_shutdown: ShutdownHook | None = None) -> int:
    """The whole life of a node process: init, build, spin, clean up; return an exit code.

    A node that cannot start (a parameter refused at declaration, a serial
    port that does not exist) prints why on one line and exits with 1 instead
    of a traceback.
    """
    return run_nodes([(node_factory, on_shutdown)], args)


def run_nodes(factories: Sequence[tuple[Callable[[], Node], ShutdownHook | None]],
              args: list[str] | None = None) -> int:
    """:func:`run` for several nodes in one process, on one executor (the composed bench).

    The nodes are built in order; at a shutdown signal their shutdown hooks run in
    that order too, each while every node still spins (the HV driver ramps to 0
    while the plant still steps, then the recorder closes its bag). When one
    cannot be built, those already built are destroyed and the process exits 1
    with one line, ``error: <reason>``: a refused parameter (ValueError,
    ParameterException), a device that cannot be opened (OSError, or a
    RuntimeError such as the drivers' BackendError). Any other exception is a
    bug: its traceback is printed as well.
    """
    from rclpy.exceptions import ParameterException
    init(args)
    nodes: list[Node] = []
    hooks: list[tuple[Node, ShutdownHook]] = []
    try:
        for factory, hook in factories:
            node = factory()
            nodes.append(node)
            if hook is not None:
                hooks.append((node, hook))
    except Exception as exc:
        expected = isinstance(exc, (ValueError, ParameterException, OSError, RuntimeError))
        if not expected:
            traceback.print_exception(exc, file=sys.stderr)
        print(f'error: {_one_line(exc)}', file=sys.stderr)
        for node in reversed(nodes):
            try:
                node.destroy_node()
            except Exception as destroy_exc:
                print(f'error: destroying {node.get_name()}: {_one_line(destroy_exc)}',
                      file=sys.stderr)
        rclpy.try_shutdown()
        return 1

    def shutdown(spin_for: Callable[[float], None]) -> None:
        for node, hook in hooks:
            hook(node, spin_for)

    spin(nodes, on_shutdown=shutdown if hooks else None)
    return 0


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (its type name when it has none)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def clock_ns(node: Node, *, recheck_s: float = 1.0) -> Callable[[], int]:
    """A function reading ``node``'s clock [ns], cheaply.

    A ROS clock with no ``/clock`` time source active (``use_sim_time`` false,
    as on this bench) reads the system clock: then ``time.time_ns()`` gives the
    same reading at a small part of ``Clock.now()``'s cost (0.4 against 10 us
    here, on paths that run at 1 kHz). Whether the time source is active is
    asked again every ``recheck_s``; while it is, ``Clock.now()`` is read.
    """
    from rclpy.clock import ClockType
    clock = node.get_clock()
    if clock.clock_type == ClockType.STEADY_TIME:
        return time.monotonic_ns
    state = {'system': True, 'until_s': 0.0}

    def now_ns() -> int:
        t_s = time.monotonic()
        if t_s >= state['until_s']:
            state['system'] = clock.clock_type == ClockType.SYSTEM_TIME or not clock.ros_time_is_active
            state['until_s'] = t_s + recheck_s
        return time.time_ns() if state['system'] else clock.now().nanoseconds

    return now_ns


def subscribe_decoded(node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                      qos: QoSProfile) -> Any:
    """Subscribe to ``topic`` taking its messages raw and decoding them with :mod:`deap_common.cdr`.

    For the loop's 1 kHz streams: ``callback`` gets the decoded tuple
    (:class:`deap_common.cdr.Wrench`, a float, ...) instead of a generated
    message object, at a fraction of the cost. A message that does not decode
    (a publisher with another definition under the same type name) is
    dropped with an error in the log, as a lost one: a driver's watchdog then
    sees the stream fall silent, where an exception would stop its node.
    """
    from deap_common import cdr
    decode = cdr.decoder_for(msg_type)
    logger = node.get_logger()

    def on_raw(data: bytes) -> None:
        try:
            value = decode(data)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            logger.error(f'{topic}: message dropped, it does not decode as '
                         f'{msg_type.__name__}: {exc}', throttle_duration_sec=5.0)
            return
        callback(value)

    return node.create_subscription(msg_type, topic, on_raw, qos, raw=True)


def parameter_overrides(values: Mapping[str, Any]) -> list[Parameter]:
    """Turn ``{name: value}`` into rclpy Parameters (for tests and launchers)."""
    return [Parameter(name, value=value) for name, value in values.items()]


__all__ = ['LATCHED_QOS', 'ParameterBinding', 'RELIABLE_QOS', 'SENSOR_PUB_QOS', 'SENSOR_SUB_QOS',
           'SHUTDOWN_SIGNALS', 'STREAM_HISTORY_DEPTH',
           'ParameterType', 'ShutdownHook', 'clock_ns', 'failure_response', 'guard_services', 'init',
           'parameter_overrides', 'run', 'run_nodes', 'spin', 'subscribe_decoded']
