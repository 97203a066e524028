"""The experiment node: plays one profile on the bench, then exits.

``ros2 run deap_bench experiment --ros-args -p profile:=staircase`` (a built-in
profile of ``config/experiments/``) or ``-p profile_file:=PATH`` (a YAML file of
the same form, see :mod:`deap_bench.profiles`):

* a **set-point** profile (staircase, step, ramp; the closed loop of the paper's
  Sec. 5.3, Figs. 8-11) is published on ``/force_setpoint`` (std_msgs/Float64,
  N, reliable) at ``rate_hz``; at the end the last set point stays (the
  controller holds it);
* a **voltage** profile (``voltage_ramp``; the open loop of Sec. 5.2, Fig. 7)
  is published on ``/hv_amplifier/command`` (V_sig, V, reliable) at ``rate_hz``
  -- fast enough for the HV driver's command watchdog -- until the profile ends
  or, with ``stop_on_breakdown``, the film breaks down: ``/sim/actuator_state``
  reports ``breakdown``, the HV driver reports a latched fault on
  ``/diagnostics``, or the monitored ``/hv_amplifier/voltage`` collapses below
  ``collapse_fraction`` of its peak. It then publishes 0 V before exiting.

The profile is published once, as YAML text, on ``/experiment/profile``
(std_msgs/String, latched: transient local), so that a recorder started at any
time stores it; the text loads again with
:func:`deap_bench.profiles.profile_from_yaml`.

Before the profile starts the node **waits until the bench is up**: the load
cell streaming on ``/load_cell/wrench``; for a set-point profile a subscriber on
``/force_setpoint`` and the controller publishing ``/controller/state``; for a
voltage profile ``/hv_amplifier/voltage`` publishing and a subscriber on
``/hv_amplifier/command``; with ``require_armed`` the HV driver reporting
``armed`` on ``/diagnostics``; with ``wait_for_recorder`` a subscriber on
``/experiment/profile``. After ``bench_timeout_s`` it says which of these is
missing and exits. With ``wait_for_start`` it first waits for a call of
``/experiment/start`` (std_srvs/Trigger), so that a script can start the node
(a burst of CPU) while it still prepares the bench, and start the profile at
once when ready; the bench checks and ``bench_timeout_s`` count from the call.
Progress goes to the log (every level change of a staircase, every
``progress_period_s`` of a ramp).

Once the profile runs, only the low-rate topics are watched (``/diagnostics``,
``/hv_amplifier/voltage`` and ``/sim/actuator_state`` at 100 Hz), not the 1 kHz
load-cell and controller streams.

Exit codes: 0 the profile played to its end (or a voltage ramp stopped at the
breakdown it was looking for); 1 bad parameters or profile; 2 the bench did not
come up (or had a latched fault / a broken film before the start); 3 the
profile was aborted by a bench fault (e.g. the film broke down under a set-point
profile); 130 interrupted by SIGINT/SIGTERM (publishing stops; a voltage
profile publishes 0 V first).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from deap_bench.profiles import VOLTAGE, Profile, builtin_profile_names, load_builtin_profile, load_profile
from deap_common import rosutil
from deap_common.params import ParamSpec
from deap_msgs.msg import ActuatorState, ControllerState

PROFILE_TOPIC = '/experiment/profile'

EXIT_DONE = 0
EXIT_BAD_CONFIG = 1
EXIT_BENCH_NOT_UP = 2
EXIT_ABORTED = 3
EXIT_INTERRUPTED = 130

#: A monitored voltage below this never counts as a collapse (noise at 0 V) [V].
COLLAPSE_MIN_PEAK_V = 1000.0
#: The load cell counts as streaming after this many samples, the last one this recent.
STREAMING_MIN_SAMPLES = 10
STREAMING_MAX_AGE_S = 0.5
#: HV driver fault codes that mean the film broke down.
BREAKDOWN_FAULTS = ('BREAKDOWN', 'OVER_CURRENT')
#: HV driver fault codes that are a run's outcome, not the machine's: the film broke down, or
#: the law made the force oscillate (the output ramped down).
OUTCOME_FAULTS = BREAKDOWN_FAULTS + ('OSCILLATION',)

NODE_PARAMS = (
    ParamSpec('profile', '', 'Built-in profile to play: a name from config/experiments/ '
              '(staircase, step, ramp, voltage_ramp, ...); or give profile_file', read_only=True),
    ParamSpec('profile_file', '', 'YAML profile file to play (deap_bench.profiles format); '
              'or give profile', read_only=True),
    ParamSpec('time_scale', 1.0, 'Every duration of the profile is multiplied by this', '',
              min=0.01, max=100.0, read_only=True),
    ParamSpec('rate_hz', 50.0, 'Rate at which the profile value is published', 'Hz',
              min=1.0, max=1000.0, read_only=True),
    ParamSpec('bench_timeout_s', 30.0, 'Longest wait for the bench to come up before giving up',
              's', min=0.1, max=3600.0, read_only=True),
    ParamSpec('require_armed', True, 'Wait for the HV driver to report "armed" on /diagnostics '
              '(and refuse to start on a latched fault)', read_only=True),
    ParamSpec('wait_for_start', False, 'Start only when ~/start (std_srvs/Trigger) is called '
              '(and the bench is up then): lets a script prepare the bench with the node already '
              'running', read_only=True),
    ParamSpec('wait_for_recorder', False, 'Also wait for a subscriber on /experiment/profile '
              '(a recorder) before starting', read_only=True),
    ParamSpec('collapse_fraction', 0.5, 'Voltage profile: the monitored HV falling below this '
              'fraction of its peak (above 1 kV) counts as a breakdown', '', min=0.01, max=0.99,
              read_only=True),
    ParamSpec('progress_period_s', 5.0, 'Period of the progress lines of a ramp', 's',
              min=0.1, max=3600.0),
)


@dataclass(frozen=True)
class HvStatus:
    """What the HV driver last said on ``/diagnostics``."""

    state: str  #: ``disarmed``, ``armed`` or ``fault``
    fault_code: str  #: ``NONE`` or a FaultCode name
    fault_reason: str

    @property
    def faulted(self) -> bool:
        return self.fault_code != 'NONE'


def hv_status(array: DiagnosticArray, name: str = 'hv_amplifier') -> HvStatus | None:
    """The HV driver's status in one ``/diagnostics`` message, or None if it has none."""
    for status in array.status:
        if status.name == name:
            values = {kv.key: kv.value for kv in status.values}
            return HvStatus(values.get('state', ''), values.get('fault_code', 'NONE'),
                            values.get('fault_reason', ''))
    return None


def resolve_profile(name: str, path: str, time_scale: float = 1.0) -> Profile:
    """The profile the parameters name: exactly one of ``name`` (built-in) and ``path``.

    Raises:
        ValueError: both or neither given, or the profile is invalid (ProfileError).
    """
    if bool(name) == bool(path):
        raise ValueError('give exactly one of profile:=NAME (built-in: '
                         f'{", ".join(builtin_profile_names()) or "none installed"}) and '
                         f'profile_file:=PATH (got profile={name!r}, profile_file={path!r})')
    profile = load_builtin_profile(name) if name else load_profile(path)
    return profile.scaled(time_scale)


class ExperimentNode(Node):
    """Waits for the bench, plays the profile, reports, and ends the process."""

    def __init__(self) -> None:
        super().__init__('experiment')
        self.params = rosutil.ParameterBinding(self, NODE_PARAMS)
        self.profile = resolve_profile(self.params['profile'], self.params['profile_file'],
                                       self.params['time_scale'])
        self.exit_code = EXIT_DONE
        self._voltage = self.profile.kind == VOLTAGE
        self._phase = 'waiting'
        self._created_s = time.monotonic()
        self._t0_s = math.nan
        self._last_wait_log_s = -math.inf
        self._last_progress_s = -math.inf
        self._published_value = math.nan
        self._level_index = -1
        self._start_requested_s: float | None = None

        # what the bench says
        self._wrench_count = 0
        self._last_wrench_s = -math.inf
        self._force_n = math.nan
        self._controller_seen = False
        self._controller_fault = ''
        self._hv_v = math.nan
        self._hv_peak_v = 0.0
        self._hv_seen = False
        self._hv_status: HvStatus | None = None
        self._hv_status_s = -math.inf  # when it arrived (monotonic)
        self._actuator_breakdown: bool | None = None
        self._actuator_s = -math.inf

        self._pub = self.create_publisher(Float64, self.profile.topic, rosutil.RELIABLE_QOS)
        self._profile_pub = self.create_publisher(String, PROFILE_TOPIC, rosutil.LATCHED_QOS)
        self._profile_pub.publish(String(data=self.profile.to_yaml()))
        # 1 kHz streams, needed only to see the bench come up (dropped then: CPU)
        self._startup_subs = [
            self.create_subscription(WrenchStamped, '/load_cell/wrench', self._on_wrench,
                                     rosutil.SENSOR_SUB_QOS),
            self.create_subscription(ControllerState, '/controller/state', self._on_controller,
                                     rosutil.SENSOR_SUB_QOS),
        ]
        self.create_subscription(Float64, '/hv_amplifier/voltage', self._on_voltage,
                                 rosutil.SENSOR_SUB_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.create_subscription(ActuatorState, '/sim/actuator_state', self._on_actuator,
                                 rosutil.RELIABLE_QOS)
        self.create_service(Trigger, '~/start', self._on_start)
        self._timer = self.create_timer(1.0 / self.params['rate_hz'], self._tick)
        self.get_logger().info(f'profile {self.profile.summary()}; waiting for the bench '
                               f'(up to {self.params["bench_timeout_s"]:g} s)')

    # ------------------------------------------------------------ inputs
    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._wrench_count += 1
        self._last_wrench_s = time.monotonic()
        self._force_n = msg.wrench.force.y

    def _on_controller(self, msg: ControllerState) -> None:
        self._controller_seen = True
        self._controller_fault = msg.fault_reason if msg.fault else ''

    def _on_voltage(self, msg: Float64) -> None:
        self._hv_seen = True
        self._hv_v = msg.data
        if self._phase == 'running' and math.isfinite(msg.data):
            self._hv_peak_v = max(self._hv_peak_v, msg.data)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        status = hv_status(msg)
        if status is not None:
            self._hv_status = status
            self._hv_status_s = time.monotonic()

    def _on_actuator(self, msg: ActuatorState) -> None:
        self._actuator_breakdown = bool(msg.breakdown)
        self._actuator_s = time.monotonic()
        self._force_n = msg.force_n

    # ------------------------------------------------------------ waiting
    def missing(self, now_s: float) -> list[str]:
        """What the bench still lacks before the profile may start (empty: all there)."""
        out = []
        if self._wrench_count < STREAMING_MIN_SAMPLES or now_s - self._last_wrench_s > STREAMING_MAX_AGE_S:
            out.append('the load cell streaming on /load_cell/wrench')
        if self._pub.get_subscription_count() < 1:
            out.append(f'a subscriber on {self.profile.topic}'
                       + (' (the HV driver)' if self._voltage else ' (the controller)'))
        if self._voltage:
            if not self._hv_seen:
                out.append('the HV driver publishing /hv_amplifier/voltage')
        elif not self._controller_seen:
            out.append('the controller publishing /controller/state')
        if self.params['require_armed'] and (self._hv_status is None or self._hv_status.state != 'armed'):
            state = self._hv_status.state if self._hv_status else 'no /diagnostics yet'
            out.append(f'the HV driver armed (it is: {state})')
        if self.params['wait_for_recorder'] and self._profile_pub.get_subscription_count() < 1:
            out.append(f'a recorder subscribed to {PROFILE_TOPIC}')
        return out

    def _wait(self, now_s: float) -> None:
        if self.params['wait_for_start'] and self._start_requested_s is None:
            # before the start call the bench may still be being prepared (a film mounted,
            # a fault cleared): nothing counts against it yet
            if now_s - self._last_wait_log_s >= 10.0:
                self._last_wait_log_s = now_s
                self.get_logger().info(f'waiting for a call of {self.get_fully_qualified_name()}/start')
            return
        since_s = self._created_s if self._start_requested_s is None else self._start_requested_s
        waited_s = now_s - since_s
        # after a start call only what the bench said since counts (a fault just cleared)
        if (self.params['require_armed'] and self._hv_status is not None and self._hv_status.faulted
                and self._hv_status_s >= since_s):
            self._finish(EXIT_BENCH_NOT_UP, f'the HV driver has a latched fault '
                         f'({self._hv_status.fault_code}: {self._hv_status.fault_reason}); '
                         'clear it with the /hv_amplifier/reset service', error=True)
            return
        if self._actuator_breakdown and self._actuator_s >= since_s:
            self._finish(EXIT_BENCH_NOT_UP, 'the film is broken down (/sim/actuator_state); '
                         'mount a new one with the /plant/reset service', error=True)
            return
        missing = self.missing(now_s)
        if not missing:
            self._phase = 'running'
            self._t0_s = now_s
            for sub in self._startup_subs:
                self.destroy_subscription(sub)
            self._startup_subs = []
            self._force_n = math.nan  # from now on the plant's ground truth, if there is one
            self.get_logger().info(f'bench up after {waited_s:.1f} s: playing {self.profile.name} '
                                   f'({self.profile.duration_s:g} s)')
            self._run(now_s)
            return
        if waited_s > self.params['bench_timeout_s']:
            self._finish(EXIT_BENCH_NOT_UP, f'the bench did not come up within '
                         f'{self.params["bench_timeout_s"]:g} s; still missing: ' + '; '.join(missing),
                         error=True)
        elif now_s - self._last_wait_log_s >= 2.0:
            self._last_wait_log_s = now_s
            self.get_logger().info('waiting for: ' + '; '.join(missing))

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._phase != 'waiting':
            response.success, response.message = False, f'already {self._phase}'
        elif self._start_requested_s is not None:
            response.success, response.message = True, 'start already requested'
        else:
            self._start_requested_s = time.monotonic()
            response.success = True
            response.message = (f'{self.profile.name} starts as soon as the bench is up (within '
                                f'{self.params["bench_timeout_s"]:g} s)')
            self.get_logger().info('start requested')
        return response

    # ------------------------------------------------------------ running
    def _tick(self) -> None:
        now_s = time.monotonic()
        if self._phase == 'waiting':
            self._wait(now_s)
        elif self._phase == 'running':
            self._run(now_s)

    def _run(self, now_s: float) -> None:
        t_s = now_s - self._t0_s
        stop = self._fault_check(t_s)
        if stop is not None:
            code, reason = stop
            self._finish(code, reason, error=code != EXIT_DONE)
            return
        if t_s >= self.profile.duration_s:
            end = self.profile.value_at(self.profile.duration_s)
            if self._voltage:
                self._publish(end)
                self._finish(EXIT_DONE, f'profile done after {t_s:.1f} s at V_sig {end:.3f} V '
                             f'(HV peak {self._hv_peak_v:.0f} V, no breakdown); commanding 0 V')
            else:
                self._publish(end)
                self._finish(EXIT_DONE, f'profile done after {t_s:.1f} s; the set point stays at '
                             f'{end:.4g} N')
            return
        value = self.profile.value_at(t_s)
        self._publish(value)
        self._progress(t_s, value, now_s)

    def _fault_check(self, t_s: float) -> tuple[int, str] | None:
        """Why the profile must stop now (exit code, reason), or None."""
        status = self._hv_status
        value = self._published_value
        where = (f'at {t_s:.2f} s (V_sig {value:.3f} V, HV peak {self._hv_peak_v:.0f} V)' if self._voltage
                 else f'at {t_s:.2f} s (set point {value:.4g} N)')
        if self._voltage and self.profile.stop_on_breakdown:
            if self._actuator_breakdown:
                return EXIT_DONE, f'breakdown (/sim/actuator_state) {where}'
            if status is not None and status.fault_code in BREAKDOWN_FAULTS:
                return EXIT_DONE, f'breakdown (HV driver fault {status.fault_code}) {where}'
            if (self._hv_peak_v >= COLLAPSE_MIN_PEAK_V and math.isfinite(self._hv_v)
                    and self._hv_v < self.params['collapse_fraction'] * self._hv_peak_v):
                return EXIT_DONE, (f'breakdown (the monitored HV collapsed to {self._hv_v:.0f} V) '
                                   f'{where}')
        if status is not None and status.faulted:
            return EXIT_ABORTED, (f'aborted {where}: the HV driver latched a fault '
                                  f'({status.fault_code}: {status.fault_reason})')
        if self._actuator_breakdown:
            return EXIT_ABORTED, f'aborted {where}: the film broke down (/sim/actuator_state)'
        return None

    def _progress(self, t_s: float, value: float, now_s: float) -> None:
        levels = self.profile.change_times_s
        if self.profile.type in ('staircase', 'step'):
            index = sum(1 for t in levels if t <= t_s)
            if index != self._level_index:
                self._level_index = index
                self.get_logger().info(f'[{t_s:6.2f} s] set point {value:.4g} N '
                                       f'(level {index + 1}/{len(levels) + 1})')
            return
        if now_s - self._last_progress_s >= self.params['progress_period_s']:
            self._last_progress_s = now_s
            hv = f'{self._hv_v / 1000.0:.2f} kV' if math.isfinite(self._hv_v) else '—'
            force = f', force {self._force_n:.3f} N (plant)' if math.isfinite(self._force_n) else ''
            self.get_logger().info(f'[{t_s:6.1f}/{self.profile.duration_s:g} s] '
                                   f'{"V_sig" if self._voltage else "set point"} {value:.4g} '
                                   f'{self.profile.unit}, HV {hv}{force}')

    def _publish(self, value: float) -> None:
        self._published_value = value
        self._pub.publish(Float64(data=float(value)))

    # ------------------------------------------------------------ ending
    def _flush(self) -> None:
        """Wait (briefly) until the reliable subscribers have every message we sent."""
        for pub in (self._pub, self._profile_pub):
            pub.wait_for_all_acked(Duration(seconds=1.0))

    def _finish(self, code: int, reason: str, *, error: bool = False) -> None:
        self._phase = 'done'
        self._timer.cancel()
        self.exit_code = code
        if self._voltage and math.isfinite(self._published_value):
            self._publish(0.0)
        log = self.get_logger().error if error else self.get_logger().info
        log(reason)
        self._flush()
        self.context.try_shutdown()

    def on_signal(self, spin_for: Callable[[float], None]) -> None:
        """SIGINT/SIGTERM: stop publishing; a voltage profile commands 0 V first."""
        if self._phase == 'done':
            return
        t_s = time.monotonic() - self._t0_s if self._phase == 'running' else math.nan
        self._phase = 'done'
        self._timer.cancel()
        self.exit_code = EXIT_INTERRUPTED
        if self._voltage and math.isfinite(self._published_value):
            self._publish(0.0)
            self.get_logger().warning(f'interrupted at {t_s:.2f} s: commanded 0 V')
        else:
            self.get_logger().warning('interrupted ' + (f'at {t_s:.2f} s' if math.isfinite(t_s)
                                                        else 'before the start'))
        self._flush()
        spin_for(0.05)


def main(args: list[str] | None = None) -> int:
    nodes: list[ExperimentNode] = []

    def build() -> ExperimentNode:
        nodes.append(ExperimentNode())
        return nodes[-1]

    code = rosutil.run(build, args, on_shutdown=lambda node, spin_for: node.on_signal(spin_for))
    if code != 0 or not nodes:
        return code
    return nodes[0].exit_code


if __name__ == '__main__':
    raise SystemExit(main())
