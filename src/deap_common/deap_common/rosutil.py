"""ROS plumbing shared by every deap-bench node: parameters, QoS and spinning.

Kept out of the pure modules (``deap_sim.model``, the control laws, the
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
  SIGINT/SIGTERM itself so that a node can still publish while it shuts down
  (the HV driver ramps to 0), and always destroys the nodes and the context.
  :func:`run` and :func:`run_nodes` are a node process's whole life. The
  process runs on SCHED_FIFO when a node asks for it (``thread_priority``,
  :mod:`deap_common.scheduling`).
* :func:`subscribe_decoded` takes a 1 kHz stream raw and decodes the few
  numbers a loop reads (:mod:`deap_common.cdr`).
"""

from __future__ import annotations

import gc
import math
import signal
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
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


#: What a node does on SIGINT/SIGTERM before it is destroyed: ``hook(node, spin_for)``;
#: ``spin_for(seconds)`` keeps every node of the process running meanwhile.
ShutdownHook = Callable[[Node, Callable[[float], None]], None]


def spin(nodes: Node | Sequence[Node], *,
         on_shutdown: Callable[[Callable[[float], None]], None] | None = None,
         period_s: float = 0.1) -> None:
    """Spin ``nodes`` on one executor until SIGINT/SIGTERM or context shutdown, then clean up.

    ``nodes`` is one node or several of one context (the composed bench:
    one process, one EventsExecutor, each node with its own name, parameters
    and services). ``on_shutdown(spin_for)`` runs before anything is
    destroyed; it may call ``spin_for(seconds)`` to keep callbacks (timers,
    publishers) of every node working while it brings hardware to a safe state.
    """
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    if not nodes:
        raise ValueError('nothing to spin: no nodes')
    context = nodes[0].context
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    stop = threading.Event()
    # spun until this completes, period_s at a time: the executor then runs its event loop
    # in C++ between checks, instead of returning to Python after every event
    stopped = Future()
    logger = nodes[0].get_logger()
    _schedule_process(nodes)
    # What start-up built (modules, tables, the nodes) lives as long as the process. Frozen,
    # the collector no longer walks it: a collection of the older generations over it took
    # 30-120 ms here, a gap in a 1 kHz loop; the loop's own garbage is young and cheap.
    gc.collect()
    gc.freeze()

    def request_stop(signum: int, _frame: Any) -> None:
        logger.info(f'{signal.Signals(signum).name} received, shutting down')
        stop.set()
        if not stopped.done():
            stopped.set_result(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        never = Future()
        while context.ok() and (left := end - time.monotonic()) > 0:
            executor.spin_until_future_complete(never, timeout_sec=min(period_s, left))

    try:
        while not stop.is_set() and context.ok():
            executor.spin_until_future_complete(stopped, timeout_sec=period_s)
        if on_shutdown is not None and context.ok():
            on_shutdown(spin_for)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        executor.shutdown(timeout_sec=1.0)
        for node in reversed(nodes):
            node.destroy_node()
        context.try_shutdown()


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
        node.get_logger().info(f'process on SCHED_FIFO priority {priority} (thread_priority)')


def init(args: list[str] | None = None) -> None:
    """``rclpy.init`` without rclpy's own signal handlers (:func:`spin` has its own)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def run(node_factory: Callable[[], Node], args: list[str] | None = None, *,
        on_shutdown: ShutdownHook | None = None) -> int:
    """The whole life of a node process: init, build, spin, clean up; return an exit code.

    A node that cannot start (a parameter refused at declaration, a serial
    port that does not exist) prints why and exits with 1 instead of a
    traceback.
    """
    return run_nodes([(node_factory, on_shutdown)], args)


def run_nodes(factories: Sequence[tuple[Callable[[], Node], ShutdownHook | None]],
              args: list[str] | None = None) -> int:
    """:func:`run` for several nodes in one process, on one executor (the composed bench).

    The nodes are built in order; at SIGINT/SIGTERM their shutdown hooks run in
    that order too, each while every node still spins (the HV driver ramps to 0
    while the plant still steps, then the recorder closes its bag). When one
    cannot be built, those already built are destroyed and the process exits 1.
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
    except (ValueError, ParameterException, OSError) as exc:
        import sys
        print(f'error: {exc}', file=sys.stderr)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        return 1

    def shutdown(spin_for: Callable[[float], None]) -> None:
        for node, hook in hooks:
            hook(node, spin_for)

    spin(nodes, on_shutdown=shutdown if hooks else None)
    return 0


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
           'STREAM_HISTORY_DEPTH',
           'ParameterType', 'ShutdownHook', 'clock_ns', 'init', 'parameter_overrides', 'run', 'run_nodes', 'spin',
           'subscribe_decoded']
