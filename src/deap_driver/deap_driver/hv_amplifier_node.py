"""High-voltage amplifier driver: a managed (lifecycle) node around the safety core.

``ros2 run deap_driver hv_amplifier`` passes ``/hv_amplifier/command``
(std_msgs/Float64, V_sig in V at the amplifier input, 0-10 V) to its backend
**only in the ACTIVE state**, through ``deap_driver.hv_safety.HvSafety``:
absolute V_sig and kV limits, a slew-rate limit, the command and load-cell
watchdogs, NaN/negative rejection, breakdown (a persistent force step, an HV
collapse, over-current) and oscillation detection with a latched fault that
only ``~/reset`` (std_srvs/Trigger) clears. Its safety limits loosen only while
it is disarmed (``HvSafety.change_refusal``); every change is logged at WARN. It publishes the monitored
high voltage on ``/hv_amplifier/voltage``
(V), its state on ``/diagnostics`` and on ``/hv_amplifier/status``
(deap_msgs/AmplifierStatus: live or not, lifecycle and fault, the applied V_sig,
the clamp and slew it applies; reliable, transient local), on every change and
at ``STATUS_RATE_HZ`` while live. A command that arrives while the output cannot
follow it (unconfigured, inactive, faulted) is dropped: counted
(``dropped_commands``) and reported with a WARN at most once a second that names
the state and what makes the amplifier live.

Lifecycle: ``configure`` opens the backend (output 0, amplifier disabled),
``activate`` arms (refused while a fault is latched or the load cell is
stale), ``deactivate`` and ``shutdown`` -- SIGINT, SIGTERM, SIGHUP and SIGQUIT
included -- ramp the output to 0 at the slew limit before anything is closed.
A transition the current state does not have is refused (``success: false``,
the reason in the log; ``deap_common.rosutil.guard_services``).
``auto_activate`` brings the *sim* bench up by itself once the load cell
streams; with the serial backend it is refused: real high voltage needs an
explicit ``ros2 lifecycle set /hv_amplifier activate``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import State
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_common import rosutil
from deap_common.cdr import Wrench
from deap_common.params import ParamSpec, settings_from_mapping, with_prefix
from deap_common.scheduling import THREAD_PRIORITY_PARAM
from deap_common.wire_bus import WireBus
from deap_driver import diagnostics
from deap_driver.backends.base import AmplifierBackend
from deap_driver.hv_safety import (
    HV_SAFETY_PARAMS,
    FaultCode,
    HvSafety,
    HvSafetySettings,
    changed_settings,
    limits_in_force,
)
from deap_driver.protocol import OutputSchedule
from deap_msgs.msg import AmplifierStatus

NODE_PARAMS = (
    diagnostics.BACKEND_PARAM,
    ParamSpec('auto_activate', False, 'Configure and activate at start once the load cell streams '
              '(sim backend only; refused with serial)', read_only=True),
    ParamSpec('auto_activate_settle_s', 1.0, 'auto_activate waits for the load cell to stream '
              'this long without a gap', 's', min=0.0, max=60.0, read_only=True),
    ParamSpec('update_rate_hz', 200.0, 'Rate of the safety update, slew limiting and output '
              'between commands (watchdogs, ramps); every command is also applied when it arrives',
              'Hz', min=10.0, max=10000.0, read_only=True),
    diagnostics.DIAGNOSTICS_PERIOD_PARAM,
    THREAD_PRIORITY_PARAM,
)


STATUS_RATE_HZ = 50.0
"""Rate of ``/hv_amplifier/status`` while live (and of the check for a change)."""
STATUS_KEEPALIVE_S = 1.0
"""While not live, the status is sent again after this long without a change."""
DROP_WARN_PERIOD_S = 1.0
"""At most one WARN about dropped commands per this period. A dropped command of 0 V, which
asks for the output the driver holds anyway (a controller that knows the amplifier is not live
sends it), is warned about once per reason: the first after the driver stopped being live, or
after the reason changed."""
BANNER_WAIT_S = 3.0
"""After configure on the serial backend, how long the driver waits for the board's banner
before it says there was none (an Arduino Mega restarts when its port opens: ~1.5 s)."""


def _serial_specs() -> tuple[ParamSpec, ...]:
    from deap_driver.backends.serial_amplifier import SERIAL_AMPLIFIER_PARAMS
    return with_prefix(SERIAL_AMPLIFIER_PARAMS, 'serial.')


class HvAmplifierNode(LifecycleNode):
    """The only node that can put high voltage on the film."""

    def __init__(self, wire_bus: WireBus | None = None, **node_options: Any) -> None:
        """``wire_bus``: the ``sim`` backend's wires as direct calls with the plant in this
        process (:mod:`deap_common.wire_bus`); None: the wire topics."""
        super().__init__('hv_amplifier', **node_options)
        self._wire_bus = wire_bus
        self.params = rosutil.ParameterBinding(
            self, NODE_PARAMS + HV_SAFETY_PARAMS + _serial_specs(),
            validator=self._validate, on_change=self._on_change)
        self.safety = HvSafety(self._settings(self.params.values), now_s=time.monotonic())
        self._backend: AmplifierBackend | None = None
        self._update_timer = None
        self._writes = OutputSchedule()  # when V, E and R go to the backend (the host rules)
        self._reported_fault = None
        self._last_monitor_s = None
        self._hv_pub = self.create_publisher(Float64, 'hv_amplifier/voltage',
                                             rosutil.SENSOR_PUB_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self._status_pub = self.create_publisher(AmplifierStatus, 'hv_amplifier/status',
                                                 rosutil.LATCHED_QOS)
        self._status = AmplifierStatus()   # re-used by _publish_status
        self._status_key: tuple | None = None   # what a change of status means
        self._status_sent_s = -math.inf
        self.dropped_commands = 0
        self._drop_warned_s = -math.inf
        self._drops_since_warn = 0
        self._drop_warned_reason = ''
        # the two 1 kHz streams are taken raw and decoded (deap_common.cdr)
        rosutil.subscribe_decoded(self, Float64, 'hv_amplifier/command', self._on_command,
                                  rosutil.RELIABLE_QOS)
        rosutil.subscribe_decoded(self, WrenchStamped, 'load_cell/wrench', self._on_wrench,
                                  rosutil.SENSOR_SUB_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._diag_timer = self.create_timer(self.params['diagnostics_period_s'], self._diagnose)
        self._status_timer = self.create_timer(1.0 / STATUS_RATE_HZ, self._publish_status)
        self._auto_timer = None
        self._banner_due_s: float | None = None   # until when configure waits for the board's banner
        self._stream_since_s: float | None = None
        self._last_wrench_s: float | None = None
        if self.params['auto_activate']:
            if self.params['backend'] == 'serial':
                self.get_logger().error(
                    'auto_activate refused with the serial backend: real high voltage needs an '
                    f'explicit `ros2 lifecycle set {self.get_fully_qualified_name()} activate`')
            else:
                self.trigger_configure()
                self._auto_timer = self.create_timer(0.1, self._try_auto_activate)

    # ------------------------------------------------------------ parameters
    @staticmethod
    def _settings(values: dict) -> HvSafetySettings:
        return settings_from_mapping(
            HvSafetySettings, {s.name: values[s.name] for s in HV_SAFETY_PARAMS})

    def _validate(self, values: dict) -> str | None:
        """Ranges and consistency of the settings, then the safety core's live rule."""
        try:
            settings = self._settings(values)
        except ValueError as exc:
            return str(exc)
        safety = getattr(self, 'safety', None)  # None while the parameters are declared
        return safety.change_refusal(settings) if safety is not None else None

    def _on_change(self, changed: dict) -> None:
        old = self.safety.settings
        new = self._settings(self.params.values)
        changes = changed_settings(old, new)
        if changes:
            # rclpy's set_parameters service does not say who called it: the log says when
            self.get_logger().warning(
                f'safety limits changed while {self.safety.state.value} '
                f'({self._state_machine.current_state[1]}): {"; ".join(changes)}; in force: '
                f'{limits_in_force(new)}')
        self.safety.reconfigure(new)
        if 'diagnostics_period_s' in changed:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(changed['diagnostics_period_s'], self._diagnose)

    # ------------------------------------------------------------ lifecycle
    def _state_id(self) -> int:
        return self._state_machine.current_state[0]

    def _try_auto_activate(self) -> None:
        state = self._state_id()
        if state == State.PRIMARY_STATE_ACTIVE or self.safety.fault is not None:
            self._auto_timer.cancel()
            return
        now = time.monotonic()
        settled = (self._stream_since_s is not None and self.safety.sensor_fresh(now)
                   and now - self._stream_since_s >= self.params['auto_activate_settle_s'])
        if state == State.PRIMARY_STATE_INACTIVE and settled:
            self._auto_timer.cancel()
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._backend = self._make_backend()
        except Exception as exc:  # a missing port must not kill the node
            self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self._backend.write(0.0)
        self._backend.set_enabled(False)
        self._update_timer = self.create_timer(1.0 / self.params['update_rate_hz'], self._update)
        limits = self.safety.settings
        where = f' on {self.params["serial.port"]}' if self.params['backend'] == 'serial' else ''
        self.get_logger().info(
            f'configured with backend {self.params["backend"]}{where}: output 0, amplifier disabled; '
            f'HV limit {limits.v_kv_of(limits.v_sig_limit_v):.0f} V (V_sig {limits.v_sig_limit_v:.3f} V, '
            f'v_kv_max_v {limits.v_kv_max_v:.0f} V), slew {limits.slew_rate_v_per_s:g} V/s; '
            f'arm with: ros2 lifecycle set {self.get_fully_qualified_name()} activate')
        self._banner_due_s = time.monotonic() + BANNER_WAIT_S
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ok, reason = self.safety.arm(time.monotonic())
        if not ok:
            self.get_logger().error(f'activation refused: {reason}')
            return TransitionCallbackReturn.FAILURE
        self._apply_output(force=True)
        self.get_logger().warning(
            f'ARMED: high voltage follows {self.resolve_topic_name("hv_amplifier/command")} (limit '
            f'{self.safety.settings.v_sig_limit_v:.3f} V = '
            f'{self.safety.settings.v_kv_of(self.safety.settings.v_sig_limit_v):.0f} V HV)')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._ramp_down('deactivate')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_backend()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._ramp_down('shutdown')
        self._close_backend()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition callback raised (logged by rosutil's guard): latch a fault, put 0 V and
        "disabled" on the amplifier and close it; the node goes to UNCONFIGURED and may be
        configured again."""
        self.safety.raise_fault(FaultCode.EXTERNAL, f'lifecycle error in {state.label}',
                                time.monotonic())
        try:
            self._apply_output(force=True)
        finally:
            self._close_backend()
        return TransitionCallbackReturn.SUCCESS

    def _make_backend(self) -> AmplifierBackend:
        if self.params['backend'] == 'sim':
            from deap_driver.backends.sim import SimAmplifier
            return SimAmplifier(self, wire_bus=self._wire_bus)
        from deap_driver.backends.serial_amplifier import SerialAmplifier, SerialAmplifierSettings
        return SerialAmplifier(settings_from_mapping(SerialAmplifierSettings, self.params.values,
                                                     prefix='serial.'))

    def _ramp_down(self, why: str) -> None:
        """Bring the output to 0 at the slew limit, now, blocking (the safe path)."""
        now = time.monotonic()
        self.safety.update(now)
        self.safety.disarm(now)
        if self._backend is None:
            return
        period_s = 1.0 / self.params['update_rate_hz']
        steps = self.safety.ramp_down_steps(period_s)
        start = time.monotonic()
        for k, value in enumerate(steps, start=1):
            self._backend.write(value)
            delay = start + k * period_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        self.safety.update(time.monotonic())  # the core sees the ramp done
        self._apply_output(force=True)
        self.get_logger().info(f'{why}: output ramped to 0 V in {time.monotonic() - start:.3f} s')

    def _close_backend(self) -> None:
        if self._update_timer is not None:
            self._update_timer.cancel()
            self.destroy_timer(self._update_timer)
            self._update_timer = None
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def shutdown_hook(self, spin_for: Callable[[float], None]) -> None:
        """A shutdown signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT; rosutil.SHUTDOWN_SIGNALS), or a
        callback that raised: ramp to 0 and close while the node can still publish.

        The ramp runs on the update timer while ``spin_for`` keeps every node
        of the process running -- in the composed bench the plant steps
        through it, as the real film does -- for at most the ramp's time and a
        margin; what is left (a stalled timer) is ramped down blocking.
        """
        if self._state_id() == State.PRIMARY_STATE_ACTIVE:
            now = time.monotonic()
            self.safety.update(now)
            self.safety.disarm(now)
            deadline = now + self.safety.ramp_down_time_s + 0.2
            while (self.safety.output_v > 0.0 and self._update_timer is not None
                   and time.monotonic() < deadline):
                spin_for(0.005)
            if self.safety.output_v == 0.0:
                self.get_logger().info(
                    f'signal: output ramped to 0 V in {time.monotonic() - now:.3f} s')
            if self._state_id() == State.PRIMARY_STATE_ACTIVE:  # a request may have deactivated it
                self.trigger_deactivate()
        if self.safety.output_v > 0.0:
            self._ramp_down('signal')
        else:
            self._apply_output(force=True)
        self._close_backend()
        spin_for(0.05)  # let the last messages go out

    # ------------------------------------------------------------ inputs
    def _on_command(self, command_v: float) -> None:
        if not self._live():
            self._count_dropped(command_v)
        elif self._drop_warned_reason:
            self._drop_warned_reason = ''   # live again: the next reason is warned about anew
        fault = self.safety.command(command_v, time.monotonic())
        if fault is not None:
            self._on_fault()
        else:
            # applied at once (slew-limited), not at the next timer tick: the loop's delay and
            # the process's load (a 1 kHz timer costs as much as a 1 kHz subscription) are
            # both lower; the timer keeps the watchdogs and ramps going between commands
            self._update()

    def _on_wrench(self, msg: Wrench) -> None:
        now = time.monotonic()
        gap_s = self.safety.settings.sensor_timeout_s / 2.0
        if self._last_wrench_s is None or now - self._last_wrench_s > gap_s:
            self._stream_since_s = now  # a new unbroken stream starts
        self._last_wrench_s = now
        fault = self.safety.force_sample(msg.force_y_n, now, msg.stamp_s)
        if fault is not None:
            self._on_fault()

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.safety.reset(time.monotonic())
        self._reported_fault = None
        self.get_logger().info(f'reset: {response.message}')
        self._apply_output(force=True)
        self._diagnose()
        return response

    # ------------------------------------------------------------ output
    def _report_board(self, backend: AmplifierBackend, now: float) -> None:
        """Once after configure: what the board said it is, or that it said nothing."""
        banner = backend.board_banner
        if banner is not None:
            self.get_logger().info(f'board: {banner}')
        elif now >= self._banner_due_s:
            self.get_logger().info(
                f'board: no banner within {BANNER_WAIT_S:g} s of opening the port (a board that '
                'does not restart when its port opens announces itself only at power-up)')
        else:
            return
        self._banner_due_s = None

    def _update(self) -> None:
        now = time.monotonic()
        backend = self._backend
        if backend is None:
            return
        if self._banner_due_s is not None and self.params['backend'] == 'serial':
            self._report_board(backend, now)
        monitor = backend.read_monitor()
        if monitor is not None and monitor.stamp_s != self._last_monitor_s:
            self._last_monitor_s = monitor.stamp_s
            self._hv_pub.publish(Float64(data=monitor.hv_v))
            self.safety.monitor(now, current_a=monitor.current_a,
                                over_current=monitor.over_current, hv_v=monitor.hv_v)
        for fault in backend.take_faults():
            self.safety.board_fault(fault.code, fault.text, now)
        # the board's own state against the host's (the serial board says it in every
        # monitor line): a board enabled, disabled or silent against the host's wish is BACKEND
        take_mismatches = getattr(backend, 'take_state_mismatches', None)
        if take_mismatches is not None:
            for reason in take_mismatches():
                self.safety.raise_fault(FaultCode.BACKEND, f'amplifier board state: {reason}', now)
        # (cheapest test first: ``connected`` asks the graph on the sim backend)
        if self.params['backend'] == 'serial' and self.safety.armed and not backend.connected:
            self.safety.raise_fault(FaultCode.BACKEND, 'amplifier link lost', now)
        self.safety.update(now)
        self._apply_output()
        if self.safety.fault is not None and self._reported_fault is not self.safety.fault:
            self._on_fault()

    def _apply_output(self, force: bool = False) -> None:
        backend = self._backend
        if backend is None:
            return
        s = self.safety
        enabled = s.amplifier_enabled and self._state_id() in (
            State.PRIMARY_STATE_ACTIVE, State.TRANSITION_STATE_ACTIVATING,
            State.TRANSITION_STATE_DEACTIVATING)
        # V when it changes, before an E 1 and again every 50 ms (the board watchdog's only
        # feed); E only when it changes -- E 1 when arming or after a reset, never as a
        # keep-alive -- and E 0 again when forced; R first after each fault the safety core
        # cleared (only ~/reset clears one), as the board latches its faults until R (the
        # sim backend's enable wire is latched, so a late subscriber reads its level)
        for kind, arg in self._writes.due(s.output_v, enabled, faulted=s.fault is not None,
                                          fault_count=s.fault_count, now_s=time.monotonic(),
                                          force=force):
            if kind == 'V':
                backend.write(arg)
            elif kind == 'E':
                backend.set_enabled(arg)
            else:
                reset_board = getattr(backend, 'reset_board', None)   # the serial board's R
                if reset_board is not None:
                    reset_board()

    def _on_fault(self) -> None:
        self._apply_output(force=True)
        fault = self.safety.fault
        if fault is None or fault is self._reported_fault:
            return
        self._reported_fault = fault
        self.get_logger().error(f'FAULT {fault.code.name}: {fault.reason}; output 0, '
                                'call ~/reset to clear')
        self._diagnose()

    def _live(self) -> bool:
        """Commands reach the amplifier: ACTIVE, armed, no fault latched."""
        s = self.safety
        return (s.fault is None and s.armed
                and self._state_machine.current_state[0] == State.PRIMARY_STATE_ACTIVE)

    def _not_live_reason(self) -> str:
        """Why commands do not reach the amplifier, and the command that makes it live."""
        name = self.get_fully_qualified_name()
        fault = self.safety.fault
        state_id, label = self._state_machine.current_state
        if fault is not None:
            return (f'{name} is faulted ({fault.code.name}: {fault.reason}); '
                    f'ros2 service call {name}/reset std_srvs/srv/Trigger')
        if state_id == State.PRIMARY_STATE_UNCONFIGURED:
            return (f'{name} is unconfigured; ros2 lifecycle set {name} configure, '
                    f'then ros2 lifecycle set {name} activate')
        if state_id == State.PRIMARY_STATE_INACTIVE:
            return f'{name} is inactive; ros2 lifecycle set {name} activate'
        if state_id == State.PRIMARY_STATE_ACTIVE:   # active, disarmed (a ramp down on the way)
            return (f'{name} is active but disarmed; ros2 lifecycle set {name} deactivate, '
                    f'then ros2 lifecycle set {name} activate')
        return f'{name} is {label}'

    def _count_dropped(self, command_v: float) -> None:
        """A command the output will not follow: count it, WARN at most once a period."""
        self.dropped_commands += 1
        self._drops_since_warn += 1
        now = time.monotonic()
        if now - self._drop_warned_s < DROP_WARN_PERIOD_S:
            return
        reason = self._not_live_reason()
        if command_v == 0.0 and reason == self._drop_warned_reason:
            return   # 0 V asks for nothing the driver does not hold already: said once
        more = (f' ({self._drops_since_warn} dropped since the last warning, '
                f'{self.dropped_commands} in all)' if self._drops_since_warn > 1 else '')
        self.get_logger().warning(f'command {command_v:.3f} V dropped: {reason}{more}')
        self._drop_warned_s = now
        self._drops_since_warn = 0
        self._drop_warned_reason = reason

    def _publish_status(self, force: bool = False) -> None:
        """``/hv_amplifier/status``: on a change, at STATUS_RATE_HZ while live or the output is
        not 0, else every STATUS_KEEPALIVE_S."""
        s = self.safety
        live = self._live()
        fault = s.fault
        state_id, label = self._state_machine.current_state
        settings = s.settings
        key = (live, s.armed, state_id, fault, settings.v_sig_limit_v, settings.slew_rate_v_per_s)
        now = time.monotonic()
        if not (force or live or s.output_v > 0.0 or key != self._status_key   # (or ramping down)
                or now - self._status_sent_s >= STATUS_KEEPALIVE_S):
            return
        self._status_key, self._status_sent_s = key, now
        msg = self._status
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.live, msg.armed = live, s.armed
        msg.lifecycle_state, msg.safety_state = label, s.state.value
        msg.fault_code = int(fault.code) if fault else 0
        msg.fault_name = fault.code.name if fault else 'NONE'
        msg.fault_reason = fault.reason if fault else ''
        msg.output_v_sig_v = s.output_v
        msg.target_v_sig_v = s.target_v
        msg.v_sig_limit_v = settings.v_sig_limit_v
        msg.slew_rate_v_per_s = settings.slew_rate_v_per_s
        msg.dropped_commands = self.dropped_commands
        self._status_pub.publish(msg)

    def _diagnose(self) -> None:
        s = self.safety
        fault = s.fault
        values = {
            'state': s.state.value, 'lifecycle': self._state_machine.current_state[1],
            'output_v_sig_v': f'{s.output_v:.4f}', 'target_v_sig_v': f'{s.target_v:.4f}',
            'limit_v_sig_v': f'{s.settings.v_sig_limit_v:.4f}', 'clamped': s.clamped,
            'fault_code': fault.code.name if fault else 'NONE',
            'fault_reason': fault.reason if fault else '',
            'rejected_commands': s.rejected_commands, 'faults': s.fault_count,
            'limits': limits_in_force(s.settings),
            'dropped_commands': self.dropped_commands,
        }
        if self._backend is not None:
            values.update(self._backend.stats())
        level = diagnostics.ERROR if fault else diagnostics.OK
        message = f'FAULT {fault.code.name}: {fault.reason}' if fault else s.state.value
        self._diag_pub.publish(diagnostics.status_array(
            self, 'hv_amplifier', level, message, values, self.params['backend']))
        self._publish_status()   # a fault or a reset (both report here) goes out at once


def main(args: list[str] | None = None) -> int:
    return rosutil.run(HvAmplifierNode, args, on_shutdown=lambda node, spin_for:
                       node.shutdown_hook(spin_for))


if __name__ == '__main__':
    raise SystemExit(main())
