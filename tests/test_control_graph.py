"""The closed loop through the real node graph: plant, both drivers and the controller,
each its own process, and live retuning from another process with set_parameters.
"""

import math
import re
import time

import numpy as np
import pytest
from std_msgs.msg import Float64

from deap_common import rosutil
from deap_control import settings
from deap_testing.benchgraph import start_closed_loop
from deap_testing.rosgraph import Inbox

HIGH_N = 4.0


def start_loop(ros_graph, controller_type='pid', extra=None, composed=None):
    bench, _controller, states, setpoint = start_closed_loop(
        ros_graph, {'controller_type': controller_type, **(extra or {})}, composed=composed)
    return bench, states, setpoint


def hold(setpoint, value_n, states: Inbox, seconds: float) -> list:
    """Send a set point, then collect the controller states of the next ``seconds``."""
    setpoint.publish(Float64(data=value_n))
    start = len(states)
    messages = states.wait_count(start + int(seconds * 1000 * 0.9), timeout=seconds * 3 + 5)
    return messages[start:]


def settled_within(messages, value_n, band):
    """The last second of measured force lies within ``band`` (fraction) of the set point."""
    forces = np.array([m.measured_force_n for m in messages[-1000:]])
    return float(np.max(np.abs(np.convolve(forces, np.ones(50) / 50, 'valid') - value_n))) <= band * value_n


@pytest.mark.parametrize('controller_type', ['pid', 'nonlinear', 'feedforward', 'creep_compensated'])
def test_step_settles_within_one_percent_at_high_force(ros_graph, controller_type):
    bench, states, setpoint = start_loop(ros_graph, 'pid')
    # approach on the PID (the nonlinear law is not made for a start from 0 V), then switch
    hold(setpoint, 4.3, states, 2.0)
    if controller_type != 'pid':
        result, = bench.probe.set_parameters('/force_controller', {'controller_type': controller_type})
        assert result.successful, result.reason
        states.wait_for(lambda m: m[-1].controller_type == controller_type, 5.0, 'the switch')
    # 5 s: on a busy 2-core machine the graph drops samples (the plant's ticks come late) and
    # feedforward's integral then rang for ~2 s, 60 mN at worst, in one run of six; judged
    # on the last second
    messages = hold(setpoint, HIGH_N, states, 5.0)
    assert {m.controller_type for m in messages} == {controller_type}
    assert all(not m.fault for m in messages)
    assert settled_within(messages, HIGH_N, 0.01)
    # the command stayed inside the amplifier input range, and the HV stayed on
    assert all(0.0 <= m.command_v <= 10.0 for m in messages)
    assert bench.hv_fault() is None


def test_gains_retuned_and_law_switched_live(ros_graph):
    bench, states, setpoint = start_loop(ros_graph, 'pid')
    probe = bench.probe
    hold(setpoint, 4.2, states, 2.0)

    # accepted: takes effect on the samples after the reply (P term = kp * error)
    result, = probe.set_parameters('/force_controller', {'pid.kp': '2.5'})
    assert result.successful, result.reason
    replied = time.time()
    after = states.wait_for(lambda m: _stamp(m[-1]) > replied + 0.05, 5.0, 'states after the change')
    fresh = [m for m in after if _stamp(m) > replied + 0.01 and abs(m.error_n) > 1e-4]
    assert fresh and all(m.p_term_v == pytest.approx(2.5 * m.error_n, rel=1e-9) for m in fresh[-200:])

    # refused: reason given, nothing changes
    for name, text in [('pid.kp', '.nan'), ('pid.kp', '-1.0'), ('pid.ti_s', 'fast'),
                       ('controller_type', 'bang_bang'), ('setpoint_min_n', '9.0')]:
        result, = probe.set_parameters('/force_controller', {name: text})
        assert not result.successful and result.reason, (name, text)
    later = states.wait_count(len(states) + 300, timeout=5.0)[-200:]
    assert all(m.p_term_v == pytest.approx(2.5 * m.error_n, rel=1e-9) for m in later
               if abs(m.error_n) > 1e-4)
    assert probe.get_parameters('/force_controller', ['pid.kp', 'controller_type']) == {
        'pid.kp': 2.5, 'controller_type': 'pid'}

    # switching the law is bumpless: no jump of the command at the switch
    before = states.last()
    result, = probe.set_parameters('/force_controller', {'controller_type': 'nonlinear'})
    assert result.successful, result.reason
    switched = states.wait_for(lambda m: m[-1].controller_type == 'nonlinear', 5.0, 'the switch')
    first = next(i for i, m in enumerate(switched) if m.controller_type == 'nonlinear')
    jump = abs(switched[first].command_v - switched[first - 1].command_v)
    assert jump < 0.05, jump
    assert before.controller_type == 'pid'


def test_silent_load_cell_commands_zero_until_data_and_new_setpoint(ros_graph):
    # the controller's default sensor_timeout_s (0.15 s), as declared. Tighter ones were tried: with 0.05 s a
    # 56 ms hiccup of the resumed load cell on a loaded 2-core VM faulted the controller again
    # before the new set point, and with 0.1 s, beside a busy process, a 110 ms silence of the
    # load cell's process (one process per node, normal priority) faulted it during the first hold
    timeout_s = next(s.default for s in settings.CONTROLLER_PARAMS if s.name == 'sensor_timeout_s')
    bench, states, setpoint = start_loop(ros_graph, 'pid', {'sensor_timeout_s': timeout_s}, composed=False)
    commands = bench.probe.subscribe(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    hold(setpoint, 4.2, states, 1.0)
    assert states.last().command_v > 0.5
    bench.load_cell.signal(__import__('signal').SIGSTOP)   # the load cell goes silent
    stopped = time.monotonic()
    commands.wait_for(lambda m: m and m[-1].data == 0.0, 2.0, 'a zero command')
    messages, times = commands.snapshot()
    zero_after = next(t for m, t in zip(messages, times) if t >= stopped and m.data == 0.0) - stopped
    fault = states.wait_for(lambda m: m[-1].fault, 2.0, 'the fault reported')[-1]
    assert 'silent' in fault.fault_reason
    # the controller's own measure of the silence it acted on (its clock, not the probe's)
    silent_s = float(re.search(r'silent for ([0-9.]+) s', fault.fault_reason).group(1))
    print(f'load cell silent: controller commands 0 after {silent_s * 1e3:.0f} ms of silence, '
          f'seen by the probe {zero_after * 1e3:.0f} ms after the SIGSTOP')
    assert timeout_s <= silent_s < timeout_s + 0.05
    assert zero_after < timeout_s + 0.3   # the probe's view adds its own delivery delay
    bench.load_cell.signal(__import__('signal').SIGCONT)   # data returns ...
    states.wait_for(lambda m: not math.isnan(m[-1].measured_force_n), 5.0, 'data back')
    back = states.wait_count(len(states) + 200, timeout=5.0)[-100:]
    assert all(m.command_v == 0.0 and m.fault for m in back)   # ... but no new set point yet
    messages = hold(setpoint, 4.2, states, 1.0)
    assert not messages[-1].fault and messages[-1].command_v > 0.5


def _stamp(state) -> float:
    return state.header.stamp.sec + state.header.stamp.nanosec * 1e-9
