"""The force controller node: one control step per load-cell sample.

``ros2 run deap_control force_controller`` closes the loop between
``/load_cell/wrench`` (force.y, N) and ``/hv_amplifier/command`` (V_sig, V),
tracking ``/force_setpoint`` (N), with the law ``controller_type`` names:
``pid`` (the paper's Eqs. 10-11), ``nonlinear`` (Eqs. 16-19), ``feedforward``,
``creep_compensated``, or any law another package installs in the entry-point
group ``deap_control.laws`` (:mod:`deap_control.laws.registry`); each law's
parameters are declared under its name. It computes on each load-cell message
(event-driven, dt from the stamps) and publishes every term on
``/controller/state`` (deap_msgs/ControllerState).

Gains, limits and the law are parameters, changed live and bumplessly with
``ros2 param set``; refused values leave the running controller untouched.
Choosing a law that is unknown, could not be imported or refuses its values is
refused with the reason. A law that raises or returns a non-finite command
while it runs is dropped: the law that ran before it takes over, bumplessly,
from the last command (``controller_type`` is set back), or, if there was
none, the node commands 0 and reports a fault until a new set point. Whatever
a law returns, the command stays within ``[command_min_v, command_max_v]``.
Set points are refused (with a logged reason; the last accepted one stays)
when not finite, outside ``[setpoint_min_n, setpoint_max_n]``, or when the
film model says they cannot be held below breakdown. If the load cell is silent for ``sensor_timeout_s``
the node commands 0 and reports a fault until data returns *and* a new set
point arrives. Until its first set point it commands nothing (it publishes its
state only): the amplifier's input is free then, for an open-loop run beside
a controller that waits (the HV driver's output is 0 without commands).

It follows the HV driver's ``/hv_amplifier/status`` (deap_msgs/AmplifierStatus).
The law's output limits are the driver's: its V_sig clamp and its slew rate
(:func:`deap_control.settings.limits`), so the law's anti-windup tracks what the
amplifier really applies. While the amplifier is not live (no status, a status
older than ``settings.AMPLIFIER_STATUS_TIMEOUT_S``, not ACTIVE, faulted) the node
commands 0, its law does not run (nothing integrates), ``/controller/state``
says ``actuator_live: false`` with the reason, and a set point that arrives then
is kept with a WARN; once live, the law starts from the driver's applied output
(bumpless: 0 after arming or a reset).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from deap_common import rosutil
from deap_common.cdr import Wrench
from deap_common.params import ParamSpec
from deap_common.scheduling import THREAD_PRIORITY_PARAM
from deap_control import settings
from deap_control.laws import ControlLaw, ControlOutput
from deap_control.laws.film_model import thickness_table
from deap_control.laws.filters import FirstOrderLowPass
from deap_model import DEFAULT_PARAMETERS, load_parameters_yaml
from deap_msgs.msg import AmplifierStatus, ControllerState

NODE_PARAMS = (
    ParamSpec('film_params_file', '', 'Plant parameter file (deap_sim config/plant.yaml format) '
              'whose film model the laws (thickness table, feedforward, creep kernel) and the '
              'set-point check use; empty = defaults', read_only=True),
    THREAD_PRIORITY_PARAM,
)

#: The node's own settings that every law shares (a change re-configures the running law).
_SHARED = frozenset(spec.name for spec in settings.NODE_LAW_PARAMS if spec.name in (
    'amplifier_gain_c10', 'amplifier_offset_c11_v', 'command_min_v', 'command_max_v',
    'command_rate_limit_v_per_s', 'max_dt_s'))


class ForceControllerNode(Node):
    """Wires the control laws of ``deap_control.laws`` to the bench's topics."""

    def __init__(self) -> None:
        super().__init__('force_controller')
        self._laws = settings.LAWS
        self._film = DEFAULT_PARAMETERS
        self._thickness = None
        self.params = rosutil.ParameterBinding(
            self, NODE_PARAMS + settings.controller_params(self._laws),
            validator=self._validate, on_change=self._on_change)
        self._safety_values = {k: self.params[k] for k in settings.SAFETY_PARAMS_SAFER}
        for name, reason in self._laws.errors.items():
            self.get_logger().warning(f'control law {name!r} unavailable: {reason}')
        path = self.params['film_params_file']
        self._film = load_parameters_yaml(Path(path)) if path else DEFAULT_PARAMETERS
        self._thickness = thickness_table(self._film)
        self._amplifier: settings.AmplifierLimits | None = None   # the HV driver's, once known
        self._law_context = self._law_context_of(self.params.values)
        self._law: ControlLaw = self._laws.build(self.params['controller_type'], self.params.values,
                                                 self._law_context)
        self._previous_law: ControlLaw | None = None   # who takes over if the new law fails
        self._reachable_n = settings.reachable_range_n(self.params.values, self._film)
        self._lowpass = FirstOrderLowPass(self.params['measurement_lowpass_hz'])
        self._setpoint_n: float | None = None
        self._last_wrench_s: float | None = None
        self._fault_reason = ''
        self._waiting_for_setpoint = False
        self._last_command_v = 0.0
        self._amp_status: AmplifierStatus | None = None
        self._amp_status_s = -math.inf        # monotonic time of the last status
        self._actuator_was_live = False        # the law ran on the last sample

        self._command_pub = self.create_publisher(Float64, 'hv_amplifier/command',
                                                  rosutil.RELIABLE_QOS)
        self._state_pub = self.create_publisher(ControllerState, 'controller/state',
                                                rosutil.RELIABLE_QOS)
        self._command, self._state = Float64(), ControllerState()  # re-used by _publish
        self._clock_ns = rosutil.clock_ns(self)
        rosutil.subscribe_decoded(self, WrenchStamped, 'load_cell/wrench', self._on_wrench,
                                  rosutil.SENSOR_SUB_QOS)  # 1 kHz: taken raw (deap_common.cdr)
        self.create_subscription(Float64, 'force_setpoint', self._on_setpoint,
                                 rosutil.RELIABLE_QOS)
        self.create_subscription(AmplifierStatus, 'hv_amplifier/status', self._on_amplifier_status,
                                 rosutil.LATCHED_QOS)
        self.create_timer(0.01, self._watch_sensor)
        low, high = self._reachable_n
        self.get_logger().info(
            f'{self._law.controller_type} controller ready; the film model can hold '
            f'{low:.3f}-{high:.3f} N below breakdown')

    # ------------------------------------------------------------ parameters
    def _validate(self, values: dict) -> str | None:
        binding = getattr(self, 'params', None)   # None while the binding declares them
        current = binding.values if binding is not None else None
        if current is None:   # start-up: the law that will run
            laws = [values['controller_type']]
        else:                 # the law chosen, and every law whose values change
            laws = [values['controller_type'], *{
                k.split('.', 1)[0] for k, v in values.items() if '.' in k and current.get(k) != v}]
        if current is not None:
            refusal = settings.live_refusal(current, values,
                                            self._actuator_live(time.monotonic())[0])
            if refusal is not None:
                return refusal
        return settings.check(values, self._film, thickness=self._thickness, registry=self._laws,
                              laws=[n for n in laws if n in self._laws.names])

    def _on_change(self, changed: dict) -> None:
        values = self.params.values
        if _SHARED.intersection(changed):
            self._law_context = self._law_context_of(values)
        name = values['controller_type']
        if 'controller_type' in changed and name != self._law.controller_type:
            try:
                new = self._laws.build(name, values, self._law_context)   # validated: it builds
            except ValueError as exc:  # ... unless a third-party law is not deterministic
                old = self._law.controller_type
                self.get_logger().error(f'{exc}: keeping the {old} controller')
                self.set_parameters([Parameter('controller_type', Parameter.Type.STRING, old)])
                return
            last = self._law.last_output
            new.reset(command_v=last.command_v if last is not None else None)  # bumpless
            self._previous_law, self._law = self._law, new
            self.get_logger().info(f'switched to the {name} controller '
                                   f'(bumpless, from {self._last_command_v:.4f} V)')
        elif _SHARED.intersection(changed) or any(k.startswith(name + '.') for k in changed):
            try:
                self._law.configure(self._laws.params_of(name, values), self._law_context)
            except Exception as exc:  # validated, so only a faulty third-party law gets here
                self._drop_law(f'configure failed: {type(exc).__name__}: {exc}')
        if 'measurement_lowpass_hz' in changed:
            self._lowpass.cutoff_hz = changed['measurement_lowpass_hz']
        if 'breakdown_margin' in changed:
            self._reachable_n = settings.reachable_range_n(values, self._film)
        safety = [f'{k} {self._safety_values[k]:g} -> {v:g}' for k, v in changed.items()
                  if k in self._safety_values]
        if safety:   # rclpy's set_parameters service does not say who called it
            live, _reason = self._actuator_live(time.monotonic())
            self.get_logger().warning(
                f'safety limits changed while the amplifier is {"live" if live else "not live"}: '
                + '; '.join(safety))
            self._safety_values.update({k: v for k, v in changed.items() if k in self._safety_values})
        self.get_logger().info('parameters changed: ' + ', '.join(
            f'{k}={v}' for k, v in changed.items()))

    def _law_context_of(self, values: dict):
        return settings.law_context(values, self._film, self._thickness, self._amplifier)

    # ------------------------------------------------------------ the amplifier
    def _on_amplifier_status(self, msg: AmplifierStatus) -> None:
        self._amp_status, self._amp_status_s = msg, time.monotonic()
        amplifier = settings.AmplifierLimits(msg.v_sig_limit_v, msg.slew_rate_v_per_s)
        if amplifier != self._amplifier and math.isfinite(msg.v_sig_limit_v) \
                and msg.v_sig_limit_v > 0.0 and math.isfinite(msg.slew_rate_v_per_s):
            self._amplifier = amplifier
            self._law_context = self._law_context_of(self.params.values)
            name = self._law.controller_type
            try:
                self._law.configure(self._laws.params_of(name, self.params.values), self._law_context)
            except Exception as exc:  # validated, so only a faulty third-party law gets here
                self._drop_law(f'configure failed: {type(exc).__name__}: {exc}')
            limits = self._law_context.limits
            self.get_logger().info(
                f'HV driver limits: V_sig clamp {msg.v_sig_limit_v:.4f} V, slew '
                f'{msg.slew_rate_v_per_s:g} V/s; the law\'s command range is '
                f'{limits.min_v:g}-{limits.max_v:.4f} V at {limits.max_rate_v_per_s:g} V/s')

    def _actuator_live(self, now_s: float) -> tuple[bool, str]:
        """Whether commands reach the amplifier, and why not."""
        msg = self._amp_status
        if msg is None:
            return False, 'no /hv_amplifier/status yet (is the HV driver running?)'
        age_s = now_s - self._amp_status_s
        if msg.live:
            if age_s <= settings.AMPLIFIER_STATUS_TIMEOUT_S:
                return True, ''
            return False, f'no /hv_amplifier/status for {age_s:.2f} s'
        if msg.fault_code:
            return False, f'hv_amplifier is faulted ({msg.fault_name}: {msg.fault_reason})'
        if msg.lifecycle_state == 'active':
            return False, 'hv_amplifier is active but disarmed'
        return False, f'hv_amplifier is {msg.lifecycle_state}'

    # ------------------------------------------------------------ inputs
    def _on_setpoint(self, msg: Float64) -> None:
        value = msg.data
        if not math.isfinite(value):
            self.get_logger().error(f'set point {value} refused: not a finite number')
            return
        low_cfg, high_cfg = self.params['setpoint_min_n'], self.params['setpoint_max_n']
        if not low_cfg <= value <= high_cfg:
            # refused, not clamped: a typo (40 for 4.0) must not drive the film to a limit
            self.get_logger().error(
                f'set point {value:.4f} N refused: outside the safe range {low_cfg:g}-{high_cfg:g} N '
                '(setpoint_min_n, setpoint_max_n)')
            return
        low, high = self._reachable_n
        if not low <= value <= high:
            self.get_logger().error(
                f'set point {value:.4f} N refused: the film model can hold only '
                f'{low:.3f}-{high:.3f} N below breakdown (margin '
                f'{self.params["breakdown_margin"]:.0%})')
            return
        if self._waiting_for_setpoint and self._sensor_fresh():
            self._waiting_for_setpoint = False
            self._fault_reason = ''
            self._law.reset(command_v=0.0)
            self._lowpass.reset()
            self.get_logger().info('load cell back and a new set point: control resumes')
        self._setpoint_n = value
        live, reason = self._actuator_live(time.monotonic())
        if not live:
            self.get_logger().warning(
                f'set point {value:.4f} N kept, commanding 0 V: {reason}; control starts when '
                'the amplifier is live')

    def _sensor_fresh(self) -> bool:
        return (self._last_wrench_s is not None
                and time.monotonic() - self._last_wrench_s <= self.params['sensor_timeout_s'])

    def _on_wrench(self, msg: Wrench) -> None:
        self._last_wrench_s = time.monotonic()
        force_n = msg.force_y_n
        stamp_s = msg.stamp_s
        if not math.isfinite(force_n):
            return  # the driver never sends one; refuse it anyway
        force_n = self._lowpass.update(force_n, stamp_s)
        if self._setpoint_n is None or self._waiting_for_setpoint:
            self._publish(0.0, None, msg, force_n)
            return
        live, _reason = self._actuator_live(self._last_wrench_s)
        if not live:   # held: command 0, the law does not run (nothing integrates)
            if self._actuator_was_live:
                self.get_logger().warning(f'amplifier not live ({_reason}): commanding 0 V, '
                                          'the law held')
            self._actuator_was_live = False
            self._publish(0.0, None, msg, force_n)
            return
        if not self._actuator_was_live:   # bumpless start from what the driver applies
            applied_v = self._amp_status.output_v_sig_v
            self._law.reset(command_v=applied_v)
            self._actuator_was_live = True
            self.get_logger().info(f'amplifier live: the {self._law.controller_type} law starts '
                                   f'from the applied {applied_v:.4f} V')
        try:
            out = self._law.update(self._setpoint_n, force_n, stamp_s)
            command_v = out.command_v
            if not math.isfinite(command_v):
                raise ValueError(f'it returned the command {command_v!r} V')
        except Exception as exc:  # a law must not take the HV command with it
            self._drop_law(f'{type(exc).__name__}: {exc}' if not isinstance(exc, ValueError)
                           else str(exc))
            self._publish(self._last_command_v if not self._waiting_for_setpoint else 0.0,
                          None, msg, force_n)
            return
        low, high = self.params['command_min_v'], self.params['command_max_v']
        self._publish(min(max(command_v, low), high), out, msg, force_n)

    def _drop_law(self, reason: str) -> None:
        """The running law failed: the previous one takes over, or the output goes to 0."""
        failed = self._law.controller_type
        previous, self._previous_law = self._previous_law, None
        if previous is None:
            self._fault_reason = (f'control law {failed!r} failed ({reason}): commanding 0 until '
                                  'a new set point')
            self._waiting_for_setpoint = True
            self.get_logger().error(self._fault_reason)
            return
        name = previous.controller_type
        try:
            previous.configure(self._laws.params_of(name, self.params.values), self._law_context)
        except Exception:
            pass  # it ran before with these values
        previous.reset(command_v=self._last_command_v)   # bumpless, from the last good command
        self._law = previous
        self.get_logger().error(f'control law {failed!r} failed ({reason}): back to {name!r} '
                                f'from {self._last_command_v:.4f} V')
        result, = self.set_parameters([Parameter('controller_type', Parameter.Type.STRING, name)])
        if not result.successful:
            self.get_logger().error(f'controller_type could not be set back to {name!r}: {result.reason}')

    def _watch_sensor(self) -> None:
        if self._last_wrench_s is None or self._waiting_for_setpoint:
            if self._waiting_for_setpoint:
                self._publish(0.0, None, None, math.nan)  # keep the amplifier fed with 0
            return
        if not self._sensor_fresh():
            silent_s = time.monotonic() - self._last_wrench_s
            self._fault_reason = (f'load cell silent for {silent_s:.3f} s (timeout '
                                  f'{self.params["sensor_timeout_s"]} s): commanding 0 until data '
                                  'returns and a new set point arrives')
            self._waiting_for_setpoint = True
            self.get_logger().error(self._fault_reason)
            self._publish(0.0, None, None, math.nan)

    # ------------------------------------------------------------ output
    def _publish(self, command_v: float, out: ControlOutput | None, wrench: Wrench | None,
                 force_n: float) -> None:
        self._last_command_v = command_v
        if self._setpoint_n is not None:  # no command before the first set point (module docstring)
            self._command.data = command_v
            self._command_pub.publish(self._command)
        # re-used (publish() copies it): a new ControllerState costs ~16 us at 1 kHz
        state = self._state
        if wrench is not None:
            state.header.stamp.sec = wrench.sec
            state.header.stamp.nanosec = wrench.nanosec
            state.header.frame_id = wrench.frame_id
        else:
            state.header.stamp.sec, state.header.stamp.nanosec = divmod(self._clock_ns(), 1_000_000_000)
        state.controller_type = self._law.controller_type
        state.command_v = command_v
        state.measured_force_n = force_n
        state.fault = self._waiting_for_setpoint
        state.fault_reason = self._fault_reason
        live, reason = self._actuator_live(time.monotonic())
        state.actuator_live = live
        state.actuator_reason = reason
        status = self._amp_status
        state.applied_v_sig_v = status.output_v_sig_v if status is not None else math.nan
        if out is None:
            state.setpoint_n = self._setpoint_n if self._setpoint_n is not None else math.nan
            state.error_n = math.nan
            state.gain_factor = math.nan
            state.raw_gain_factor = math.nan
            state.thickness_estimate_m = math.nan
            state.electrostatic_force_estimate_n = math.nan
            state.p_term_v = state.i_term_v = state.d_term_v = 0.0
            state.saturated = False
        else:
            state.setpoint_n = out.setpoint_n
            state.error_n = out.error_n
            state.p_term_v, state.i_term_v, state.d_term_v = out.p_term_v, out.i_term_v, out.d_term_v
            state.gain_factor = out.gain_factor
            state.raw_gain_factor = out.raw_gain_factor
            state.thickness_estimate_m = out.thickness_estimate_m
            state.electrostatic_force_estimate_n = out.electrostatic_force_estimate_n
            state.saturated = out.saturated
        self._state_pub.publish(state)


def main(args: list[str] | None = None) -> int:
    return rosutil.run(ForceControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
