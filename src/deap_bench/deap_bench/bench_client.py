"""The demo's own view of the bench: what an operator does between two runs.

:class:`BenchClient` is the demo's :class:`~deap_bench.observer.Observer` (a node
in a context of its own on the demo's domain, spun by a SingleThreadedExecutor
in a background thread with timeouts), and offers what an operator does
between two runs: wait until the HV driver is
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
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_bench.experiment_node import HvStatus, hv_status
from deap_bench.observer import Observer
from deap_common import rosutil
from deap_msgs.msg import ActuatorState, ControllerState

#: Rate at which :meth:`BenchClient.hold_setpoint` repeats the held set point [Hz].
HOLD_RATE_HZ = 20.0


class BenchError(RuntimeError):
    """The bench did not do what was asked in time."""


class BenchClient(Observer):
    """The demo's node (see the module docstring). Use as a context manager."""

    timeout_error = BenchError

    def __init__(self, domain_id: int, name: str = 'demo') -> None:
        # the SingleThreadedExecutor: it runs the tasks that create and destroy the
        # /controller/state subscription in its own thread (Observer.in_spin_thread)
        super().__init__(domain_id, name, executor='single', spin_in_thread=True, start=False)
        self.hv: HvStatus | None = None
        self.hv_seq = 0  #: HV statuses received so far
        self.actuator: ActuatorState | None = None
        self.actuator_seq = 0  #: /sim/actuator_state messages received so far
        self.controller: ControllerState | None = None
        self.hv_voltage_v = math.nan  #: the HV driver's monitor, /hv_amplifier/voltage (100 Hz)
        self.watch(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.watch(ActuatorState, '/sim/actuator_state', self._on_actuator, rosutil.RELIABLE_QOS)
        self.watch(Float64, '/hv_amplifier/voltage', self._on_hv_voltage, rosutil.SENSOR_SUB_QOS)
        self._setpoint_pub = self.node.create_publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
        # the held set point (hold_setpoint), or None: one timer for the client's life,
        # created before the executor spins, so holding and releasing touch no entity
        self._hold_msg: Float64 | None = None
        self.node.create_timer(1.0 / HOLD_RATE_HZ, self._publish_held)
        self.watch(Float64, '/force_setpoint', self._on_setpoint, rosutil.RELIABLE_QOS)
        self.start()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        status = hv_status(msg)
        if status is not None:
            self.hv = status
            self.hv_seq += 1

    def _on_actuator(self, msg: ActuatorState) -> None:
        self.actuator = msg
        self.actuator_seq += 1

    def _on_controller(self, msg: ControllerState) -> None:
        self.controller = msg

    def _on_hv_voltage(self, msg: Float64) -> None:
        self.hv_voltage_v = msg.data

    @contextlib.contextmanager
    def _watching_controller(self) -> Iterator[None]:
        """Subscribe to /controller/state (1 kHz) only while needed."""
        self.controller = None
        sub = self.watch(ControllerState, '/controller/state', self._on_controller, rosutil.SENSOR_SUB_QOS)
        try:
            yield
        finally:
            self.unwatch(sub)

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

    def activate_hv(self, timeout_s: float = 30.0, attempts: int = 5) -> None:
        """``ros2 lifecycle set /hv_amplifier activate``, as the operator arms a serial amplifier.

        The driver refuses while the load cell is stale (a start-up burst on a busy machine):
        tried ``attempts`` times, half a second apart (:meth:`Observer.activate`).

        Raises:
            BenchError: every attempt refused.
        """
        if not self.activate('/hv_amplifier', timeout_s, attempts):
            raise BenchError(f'/hv_amplifier refused activation {attempts} times (its log says why)')

    def call_trigger(self, service: str, timeout_s: float = 10.0) -> str:
        """Call a std_srvs/Trigger service; return its message.

        Raises:
            BenchError: not available, no answer in time, or ``success`` false.
        """
        response = self.call(Trigger, service, Trigger.Request(), timeout_s)
        if not response.success:
            raise BenchError(f'{service} refused: {response.message}')
        return response.message

    def trigger_until(self, service: str, timeout_s: float, attempt_s: float, received: Callable[[], bool]) -> None:
        """Call a std_srvs/Trigger service in attempts of ``attempt_s`` until one answers or
        ``received()`` says the server got a request whose reply was lost (rclpy may fail to
        send one on a loaded machine: "failed to send response (timeout)"); ``received()``
        is asked while each answer is awaited, so a lost reply costs no attempt's time.

        Raises:
            BenchError: neither within ``timeout_s``, or the service refused.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                response = self.call(Trigger, service, Trigger.Request(), attempt_s, until=received)
            except BenchError:
                if received():
                    return
                if time.monotonic() > deadline:
                    raise
                continue
            if response is not None and not response.success:
                raise BenchError(f'{service} refused: {response.message}')
            return        # answered, or received() said so while the answer was awaited

    def set_parameters(self, node: str, values: Mapping[str, Any], timeout_s: float = 10.0) -> list[Any]:
        """Set parameters on a running node, as ``ros2 param set`` does; the SetParametersResults.

        Raises:
            BenchError: the service is not there, or the node refused a value (with its reason).
        """
        results = super().set_parameters(node, values, timeout_s)
        for (name, value), result in zip(values.items(), results):
            if not result.successful:
                raise BenchError(f'{node} refused {name} = {value!r}: {result.reason}')
        return results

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

    def _on_setpoint(self, msg: Float64) -> None:
        """Another publisher's set point ends the hold at once (in the spin thread, which
        also runs the hold's timer): an experiment that moved on from the held level is not
        interleaved with it, however late :meth:`release_setpoint` comes."""
        held = self._hold_msg
        if held is not None and msg.data != held.data:
            self._hold_msg = None

    def _publish_held(self) -> None:
        msg = self._hold_msg
        if msg is not None:
            self._setpoint_pub.publish(msg)

    def release_setpoint(self) -> None:
        """Stop publishing the set point of :meth:`hold_setpoint`, at once.

        An experiment publishes its own set points from now on and must not see the
        held one interleaved with them: the client's one timer publishes nothing
        from now on (no entity is created or destroyed per hold).
        """
        self._hold_msg = None


__all__ = ['BenchClient', 'BenchError']
