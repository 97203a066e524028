"""Hardware-in-the-loop on the graph: ``ros2 run deap_bench hil``.

The firmware image in simavr closes the loop with the simulated film (the harness steps the
project's plant on the MCU's clock), and the hardware bench (``bench --hardware``) runs the
serial drivers (and the controller) on the board's ptys.

* A first step from rest is what the simulated bench gives (``test_control_actuator_graph.py``):
  no overshoot beyond 5 % of the step, the HV well below the driver's clamp, the force reached,
  no fault.
* The host killed: the board's own watchdog zeroes the output.
* A breakdown of the film: the board trips on the current and the host latches a fault.
* A current surge (film intact) whose fault line the link corrupts: the board's state in its
  monitor lines still leaves the host faulted, and nothing re-enables the board.
* The amplifier's USB link pulled: the host faults with the reason, the board stops on its
  watchdog.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_common import rosutil
from deap_driver.hv_safety import HvSafetySettings
from deap_msgs.msg import ActuatorState, AmplifierStatus
from deap_testing.benchgraph import CONTROLLER_TEST_DEFAULTS, HV_TEST_DEFAULTS
from deap_testing.firmware_build import build_firmware

TARGET_N = 4.0            # the PID's step of the safety tests
STEP_S = 3.0              # judged over this much of the film's time after the step
MAX_OVERSHOOT = 0.05      # of the step
MIN_CLAMP_MARGIN_V = 100.0


def _activate(probe, status, truth) -> None:
    """Activate the HV driver. It refuses while the load cell is stale (no sample for 0.2 s
    of wall time), which simavr on a loaded machine can be: retried on fresh samples, 5 times."""
    for _ in range(5):
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
        if reply.success:
            status.wait_for(lambda m: m and m[-1].live, 10.0, 'the driver live')
            return
        truth.wait_count(len(truth) + 50, timeout=10.0)
    raise AssertionError('activation refused 5 times (see the hil log)')


def _start(ros_graph, tmp_path, *args: str, params: dict | None = None):
    """``hil`` with ``args``, the film's ground truth and the HV driver's status subscribed."""
    build_firmware()    # once per session; hil's own make then finds it up to date
    probe = ros_graph.probe
    truth = probe.subscribe(ActuatorState, '/sim/actuator_state', rosutil.RELIABLE_QOS)
    status = probe.subscribe(AmplifierStatus, '/hv_amplifier/status', rosutil.LATCHED_QOS)
    hil = ros_graph.run('deap_bench', 'hil', *args, '--link-dir', str(tmp_path / 'dev'),
                        params={**HV_TEST_DEFAULTS, **(params or {})})
    truth.wait_count(100, timeout=60.0)
    status.wait_for(lambda m: m and m[-1].lifecycle_state == 'inactive', 60.0, 'the driver configured')
    return hil, probe, truth, status


def _hold(probe, status, truth, v_sig_v: float, until, timeout_s: float, what: str) -> None:
    """Command ``v_sig_v`` on /hv_amplifier/command at 20 Hz until ``until()``."""
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=30.0)
    deadline = time.monotonic() + timeout_s
    while not until():
        assert time.monotonic() < deadline, \
            f'timed out waiting for {what}; the driver: {status.last()}; the film: {truth.last()}'
        pub.publish(Float64(data=v_sig_v))
        time.sleep(0.05)    # the command rate, not a synchronisation


def test_a_first_step_through_the_firmware(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path, '--controller', params=CONTROLLER_TEST_DEFAULTS)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    rest = truth.snapshot()[0][-20:]
    assert all(m.voltage_v < 300.0 for m in rest), 'the film is not at rest'
    rest_n = math.fsum(m.force_n for m in rest) / len(rest)
    _activate(probe, status, truth)
    start = len(truth)
    setpoint.publish(Float64(data=TARGET_N))
    truth.wait_count(start + int(STEP_S * 100), timeout=STEP_S * 10 + 20)
    step = truth.snapshot()[0][start:start + int(STEP_S * 100)]
    lowest_n = min(m.force_n for m in step)
    overshoot = max(0.0, TARGET_N - lowest_n) / (rest_n - TARGET_N)
    peak_v = max(m.voltage_v for m in step)
    end_n = math.fsum(m.force_n for m in step[-20:]) / 20
    clamp_v = HvSafetySettings().v_kv_max_v
    print(f'hil: step {rest_n:.3f} -> {TARGET_N} N through the firmware: overshoot {overshoot:.2%} '
          f'of the step (lowest {lowest_n:.4f} N), HV peak {peak_v:.0f} V (clamp {clamp_v:.0f} V), '
          f'force after {STEP_S:g} s {end_n:.4f} N')
    assert not any(m.breakdown for m in step)
    assert overshoot <= MAX_OVERSHOOT
    assert peak_v <= clamp_v - MIN_CLAMP_MARGIN_V
    assert abs(end_n - TARGET_N) < 0.05 * (rest_n - TARGET_N)
    assert status.last().live and status.last().fault_code == 0, status.last()
    assert hil.stop() == 0
    assert 'output ramped to 0 V' in hil.output(), hil.tail(30)


def test_the_board_s_watchdog_zeroes_the_output_when_the_host_is_killed(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path)
    _activate(probe, status, truth)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    bench_pid = int(re.search(r'the bench runs as process (\d+)', hil.output()).group(1))
    os.kill(bench_pid, signal.SIGKILL)       # no ramp, no E 0 can reach the board now
    killed = time.monotonic()
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 10.0, 'the output at 0')
    off_s = time.monotonic() - killed
    hil.wait_output('F WD', timeout=5.0)
    print(f'hil: host killed at 3 kV; the board sent F WD and the film was at 0 V after {off_s:.3f} s '
          'of wall time')
    assert off_s > 0.3        # the board's 500 ms, not the host, stopped it
    assert 'the bench was killed (SIGKILL)' in hil.output()
    assert hil.alive()        # the board runs on until Ctrl-C
    assert hil.stop() == 1


def test_a_breakdown_trips_the_board_on_its_current_and_latches_the_host(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path, params={'v_kv_max_v': 10000.0})
    _activate(probe, status, truth)
    _hold(probe, status, truth, 7.2, lambda: any(m.breakdown for m in truth.snapshot()[0]), 20.0, 'the breakdown')
    broke = next(m for m in truth.snapshot()[0] if m.breakdown)
    hil.wait_output('F OC', timeout=5.0)
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v == 0.0, 5.0, 'the output at 0')
    print(f'hil: breakdown; the board sent F OC, the host latched {latched.fault_name}: '
          f'{latched.fault_reason!r}; the film broke at {broke.header.stamp.sec}.{broke.header.stamp.nanosec:09d}')
    assert latched.fault_name in ('BREAKDOWN', 'OVER_CURRENT', 'BACKEND'), latched
    assert not status.last().live
    assert hil.stop() == 0


def test_a_corrupted_fault_line_still_leaves_the_host_faulted(ros_graph, tmp_path) -> None:
    # bit 1 of the F: the board's "F OC" line reaches the host as "D OC", which it rejects
    hil, probe, truth, status = _start(ros_graph, tmp_path, '--noisy-link', 'F:0:1')
    _activate(probe, status, truth)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    reply = probe.call(Trigger, '/board/surge', Trigger.Request())
    assert reply.success, reply.message
    hil.wait_output('the amplifier link corrupted F 0 1', timeout=5.0)
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 5.0, 'the output at 0')
    print(f'hil: surge with its F line corrupted; the host latched {latched.fault_name}: {latched.fault_reason!r}')
    assert not any(m.breakdown for m in truth.snapshot()[0])
    assert latched.fault_name in ('OVER_CURRENT', 'BACKEND'), latched
    # the set point keeps coming: still 0 V, the board was not re-enabled
    until = time.monotonic() + 1.0
    _hold(probe, status, truth, 3.0, lambda: time.monotonic() > until, 5.0, 'a second of commands')
    assert truth.last().voltage_v < 300.0
    assert hil.stop() == 0


def test_the_amplifier_link_pulled_faults_the_host_and_the_board_stops(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path)
    _activate(probe, status, truth)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    reply = probe.call(Trigger, '/board/unplug_amplifier', Trigger.Request())
    assert reply.success, reply.message
    pulled = time.monotonic()
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 10.0, 'the output at 0')
    off_s = time.monotonic() - pulled
    hil.wait_output('F WD', timeout=5.0)
    print(f'hil: amplifier link pulled at 3 kV; the host latched {latched.fault_name}: {latched.fault_reason!r}; '
          f'the board stopped on its watchdog, the film at 0 V after {off_s:.3f} s of wall time')
    assert latched.fault_name == 'BACKEND', latched
    assert off_s > 0.3        # the board's watchdog, not the host (which cannot reach it)
    assert hil.stop() == 0
