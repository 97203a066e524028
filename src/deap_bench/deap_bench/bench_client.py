"""The demo's own view of the bench: one rclpy node that watches, calls services and sets parameters.

:class:`BenchClient` runs its node in a context of its own on the demo's domain,
spun by a single-threaded executor in a background thread with timeouts, and
offers what an operator does between two runs: wait until the HV driver is
armed, mount a new film (``/plant/reset``), clear a latched HV fault
(``/hv_amplifier/reset``), switch the controller with a parameter set
(``rcl_interfaces/srv/SetParameters``, what ``ros2 param set`` sends), hold a
set point until the experiment node takes over. Every wait is on received
messages with a timeout and ends with a :class:`BenchError` that says what was
missing.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from deap_msgs.msg import ActuatorState, ControllerState
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_bench.experiment_node import HvStatus, hv_status
from deap_common import rosutil


#: Rate at which :meth:`BenchClient.hold_setpoint` repeats the held set point [Hz].
HOLD_RATE_HZ = 20.0


class BenchError(RuntimeError):
    """The bench did not do what was asked in time."""


class BenchClient:
    """The demo's node (see the module docstring). Use as a context manager."""

    def __init__(self, domain_id: int, name: str = 'demo') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        # Ctrl-C and SIGTERM are the demo's to handle (stop every process, then exit)
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self._cond = threading.Condition()
        self.hv: HvStatus | None = None
        self.hv_seq = 0  #: HV statuses received so far
        self.actuator: ActuatorState | None = None
        self.actuator_seq = 0  #: /sim/actuator_state messages received so far
        self.controller: ControllerState | None = None
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.node.create_subscription(ActuatorState, '/sim/actuator_state', self._on_actuator,
                                      rosutil.RELIABLE_QOS)
        self.hv_voltage_v = math.nan  #: the HV driver's monitor, /hv_amplifier/voltage (100 Hz)
        self.node.create_subscription(Float64, '/hv_amplifier/voltage', self._on_hv_voltage,
                                      rosutil.SENSOR_SUB_QOS)
        self._setpoint_pub = self.node.create_publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
        # the held set point (hold_setpoint), or None: one timer for the client's life,
        # created before the executor spins, so holding and releasing touch no entity
        self._hold_msg: Float64 | None = None
        self.node.create_timer(1.0 / HOLD_RATE_HZ, self._publish_held)
        self._clients: dict[str, Any] = {}
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='bench-client', daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ plumbing
    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context went down under us while closing
                if self._stop.is_set() or not self.context.ok():
                    return
                raise

    def _in_spin_thread(self, fn: Callable[[], Any], timeout_s: float = 5.0) -> Any:
        """Run ``fn`` in the executor's thread and return its result.

        Entities (subscriptions, timers, clients) are created and destroyed
        there: destroying one while the executor waits on it in another thread
        breaks the executor.
        """
        if threading.current_thread() is self._thread:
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
        self._executor.create_task(run)
        if not done.wait(timeout_s):
            raise BenchError(f'the demo\'s executor did not run a task within {timeout_s:g} s')
        if 'error' in box:
            raise box['error']
        return box.get('value')

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> BenchClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _update(self, apply: Callable[[], None]) -> None:
        with self._cond:
            apply()
            self._cond.notify_all()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        status = hv_status(msg)
        if status is not None:
            def store() -> None:
                self.hv = status
                self.hv_seq += 1
            self._update(store)

    def _on_actuator(self, msg: ActuatorState) -> None:
        def store() -> None:
            self.actuator = msg
            self.actuator_seq += 1
        self._update(store)

    def _on_controller(self, msg: ControllerState) -> None:
        self._update(lambda: setattr(self, 'controller', msg))

    def _on_hv_voltage(self, msg: Float64) -> None:
        self._update(lambda: setattr(self, 'hv_voltage_v', msg.data))

    @contextlib.contextmanager
    def _watching_controller(self) -> Iterator[None]:
        """Subscribe to /controller/state (1 kHz) only while needed."""
        self.controller = None
        sub = self._in_spin_thread(lambda: self.node.create_subscription(
            ControllerState, '/controller/state', self._on_controller, rosutil.SENSOR_SUB_QOS))
        try:
            yield
        finally:
            self._in_spin_thread(lambda: self.node.destroy_subscription(sub))

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Wait until ``predicate()`` holds (checked on every message, at least every 50 ms).

        Raises:
            BenchError: not within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise BenchError(f'timed out after {timeout_s:g} s waiting for {what}')
                self._cond.wait(min(left, 0.05))

    # ------------------------------------------------------------ the bench
    @property
    def broken_down(self) -> bool:
        """The film is broken (ground truth of the simulated bench)."""
        return bool(self.actuator is not None and self.actuator.breakdown)

    @property
    def hv_faulted(self) -> bool:
        return self.hv is not None and self.hv.faulted

    def wait_armed(self, timeout_s: float = 30.0, *, after_seq: int = 0, stable_s: float = 0.0) -> None:
        """Wait for the HV driver to report ``armed`` without a fault on /diagnostics.

        Only statuses received after the ``after_seq``-th count; with ``stable_s``
        it must then stay free of faults that long.

        Raises:
            BenchError: a fault is reported, or not armed within ``timeout_s``.
        """
        def armed() -> bool:
            if self.hv_seq <= after_seq:
                return False
            if self.hv is not None and self.hv.faulted:
                raise BenchError(f'the HV driver has a latched fault ({self.hv.fault_code}: '
                                 f'{self.hv.fault_reason})')
            return self.hv is not None and self.hv.state == 'armed'
        self.wait_until(armed, timeout_s, 'the HV driver armed (/diagnostics)')
        if stable_s > 0.0:
            try:
                self.wait_until(lambda: self.hv is not None and self.hv.faulted, stable_s, '')
            except BenchError:
                return  # no fault for stable_s: armed and staying so
            raise BenchError(f'the HV driver latched a fault right after arming ({self.hv.fault_code}: '
                             f'{self.hv.fault_reason})')

    def wait_actuator_messages(self, count: int, timeout_s: float = 5.0) -> None:
        """Wait for ``count`` more /sim/actuator_state messages (the plant stepped and published)."""
        start = self.actuator_seq
        self.wait_until(lambda: self.actuator_seq - start >= count, timeout_s,
                        f'{count} messages on /sim/actuator_state')

    def wait_controller(self, timeout_s: float = 30.0) -> None:
        """Wait for a message on /controller/state."""
        with self._watching_controller():
            self.wait_until(lambda: self.controller is not None, timeout_s, '/controller/state')

    def wait_hv_below(self, voltage_v: float, timeout_s: float = 10.0) -> None:
        """Wait until the monitored high voltage is below ``voltage_v``."""
        self.wait_until(lambda: self.hv_voltage_v < voltage_v, timeout_s,
                        f'/hv_amplifier/voltage below {voltage_v:g} V')

    def wait_film_intact(self, timeout_s: float = 10.0) -> None:
        self.wait_until(lambda: self.actuator is not None and not self.actuator.breakdown, timeout_s,
                        'an intact film on /sim/actuator_state')

    def call_trigger(self, service: str, timeout_s: float = 10.0) -> str:
        """Call a std_srvs/Trigger service; return its message.

        Raises:
            BenchError: not available, no answer in time, or ``success`` false.
        """
        response = self._call(Trigger, service, Trigger.Request(), timeout_s)
        if not response.success:
            raise BenchError(f'{service} refused: {response.message}')
        return response.message

    def set_parameters(self, node: str, values: Mapping[str, Any], timeout_s: float = 10.0) -> None:
        """Set parameters on a running node, as ``ros2 param set`` does.

        Raises:
            BenchError: the service is not there, or the node refused a value (with its reason).
        """
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        response = self._call(SetParameters, f'{node}/set_parameters', request, timeout_s)
        for (name, value), result in zip(values.items(), response.results):
            if not result.successful:
                raise BenchError(f'{node} refused {name} = {value!r}: {result.reason}')

    def get_parameters(self, node: str, names: Sequence[str], timeout_s: float = 10.0) -> dict[str, Any]:
        """Current values of parameters of a running node, as ``ros2 param get`` reads them.

        Raises:
            BenchError: the service is not there or did not answer.
        """
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self._call(GetParameters, f'{node}/get_parameters', GetParameters.Request(names=list(names)),
                              timeout_s)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def _call(self, srv_type: Any, service: str, request: Any, timeout_s: float) -> Any:
        client = self._clients.get(service)
        if client is None:  # kept for the next call: no entity is destroyed while spinning
            client = self._in_spin_thread(lambda: self.node.create_client(srv_type, service))
            self._clients[service] = client
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise BenchError(f'service {service} not available after {timeout_s:g} s')
        future = client.call_async(request)
        # polled: rclpy hands a future's done callbacks to its executor as tasks when it has
        # one, and the EventsExecutor was seen not to run them (a reply looked lost)
        deadline = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not future.done():
            raise BenchError(f'service {service} did not answer within {timeout_s:g} s')
        return future.result()

    def hold_setpoint(self, setpoint_n: float, *, max_command_v: float = math.inf,
                      timeout_s: float = 15.0) -> None:
        """Keep publishing ``setpoint_n`` at :data:`HOLD_RATE_HZ` (until :meth:`release_setpoint`).

        Returns once the controller reports that set point and a command of at
        most ``max_command_v``. A steady stream matters: the controller drops its
        set point when the load cell falls silent for a moment (on a busy
        machine) and waits for a new one.

        Raises:
            BenchError: the controller did not get there within ``timeout_s``.
        """
        msg = Float64(data=float(setpoint_n))
        self._setpoint_pub.publish(msg)
        self._hold_msg = msg

        def there() -> bool:
            c = self.controller
            return (c is not None and math.isclose(c.setpoint_n, setpoint_n, abs_tol=1e-9)
                    and c.command_v <= max_command_v)

        with self._watching_controller():
            try:
                self.wait_until(there, timeout_s, '')
            except BenchError:
                c = self.controller
                state = ('no /controller/state' if c is None else
                         f'set point {c.setpoint_n:.4f} N, command {c.command_v:.3f} V')
                raise BenchError(f'the controller did not take {setpoint_n:.4f} N (with at most '
                                 f'{max_command_v:g} V) within {timeout_s:g} s ({state})') from None

    def subscriber_count(self, topic: str) -> int:
        """Subscriptions on ``topic`` in the graph (this node's own included)."""
        return self.node.count_subscribers(topic)

    def wait_subscribers(self, topic: str, count: int, timeout_s: float = 20.0) -> None:
        """Wait until ``topic`` has at least ``count`` subscriptions (e.g. a recorder's)."""
        self.wait_until(lambda: self.node.count_subscribers(topic) >= count, timeout_s,
                        f'{count} subscriber(s) on {topic}')

    def _publish_held(self) -> None:
        msg = self._hold_msg
        if msg is not None:
            self._setpoint_pub.publish(msg)

    def release_setpoint(self) -> None:
        """Stop publishing the set point of :meth:`hold_setpoint`, at once.

        An experiment publishes its own set points from now on and must not see the
        held one interleaved with them. (A timer created and destroyed per hold, by
        tasks on the executor's thread, was once seen publishing the held value
        through a whole staircase after its release.)
        """
        self._hold_msg = None


__all__ = ['BenchClient', 'BenchError']
