"""Fault injection through the real graph (each node its own process): the faults a
lab sees that the other graph tests do not already inject, each with its time to
the safe state asserted against a bound.

Elsewhere: the silent or killed load cell (``test_control_graph.py``,
``test_bench_safety.py``), invalid commands (NaN, inf, negative, above 10 V), the command timeout, the
absolute limit and breakdown (``test_bench_safety.py``, ``test_bench_open_loop.py``),
bad parameters (``test_fault_parameters.py``), serial garbage and unplugging
(``test_bench_serial.py``), the recorder killed (``test_recorder_bench.py``).
"""

from __future__ import annotations

import math
import re
import signal
import time
from pathlib import Path

from std_msgs.msg import Float64

from deap_common import rosutil, wires
from deap_driver.hv_safety import HvSafetySettings
from deap_testing.benchgraph import start_closed_loop, start_sim_bench
from deap_testing.rosgraph import RosGraph

SETPOINT_N = 4.2
COMMAND_TIMEOUT_S = HvSafetySettings().command_timeout_s  # the HV driver's default


def _start_loop(ros_graph):
    bench, controller, states, setpoint = start_closed_loop(ros_graph)
    setpoint.publish(Float64(data=SETPOINT_N))
    # controlling: the set point taken and the output live
    states.wait_for(lambda m: m and m[-1].setpoint_n == SETPOINT_N and m[-1].command_v > 0.5, 30.0,
                    f'the controller holding {SETPOINT_N} N')
    try:
        bench.wait_output(lambda v: v > 0.5, 10.0, 'live')
    except AssertionError as exc:
        raise AssertionError(f'{exc}; HV fault: {bench.hv_fault()}') from None
    return bench, controller, states, setpoint


def test_controller_killed_output_zero_within_command_timeout(ros_graph):
    bench, controller, _states, _setpoint = _start_loop(ros_graph)
    assert bench.hv_fault() is None
    controller.signal(signal.SIGKILL)
    killed = time.monotonic()
    zero_at = bench.wait_output(lambda v: v == 0.0, COMMAND_TIMEOUT_S + 2.0, '0 after the controller died')
    latency = zero_at - killed
    bench.wait_fault('COMMAND_TIMEOUT')
    # the driver's own measure of the silence it latched on (its clock, not the probe's)
    silent_s = float(re.search(r'no command for ([0-9.]+) s', bench.hv_fault_reason()).group(1))
    print(f'controller SIGKILL: latched after {silent_s * 1e3:.0f} ms without a command, output 0 '
          f'seen by the probe {latency * 1e3:.0f} ms after the kill (command timeout {COMMAND_TIMEOUT_S:g} s)')
    assert COMMAND_TIMEOUT_S <= silent_s < COMMAND_TIMEOUT_S + 0.05
    # the probe's view adds its own delivery delay, and the last command may have left up
    # to one controller period before the kill
    assert latency < COMMAND_TIMEOUT_S + 0.5
    assert bench.enable.last().data < wires.ENABLE_THRESHOLD_V  # amplifier disabled too
    # latched: a new controller commanding does not re-energise without a reset
    ros_graph.launch('deap_control', 'force_controller')
    again = bench.probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    bench.probe.wait_for_subscribers(again, 1, timeout=60.0)
    count = len(bench.dac)
    again.publish(Float64(data=SETPOINT_N))
    # the driver writes the DAC on every change and at least every 50 ms: a second's worth
    later = bench.dac.wait_count(count + 20, timeout=10.0)[count:]
    assert all(m.data == 0.0 for m in later)
    assert bench.hv_fault() == 'COMMAND_TIMEOUT'


BAD_SETPOINTS = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1.0, 40.0, 1e300]


def test_bad_setpoints_are_refused_and_the_output_stays_in_the_limit(ros_graph):
    bench, controller, states, setpoint = _start_loop(ros_graph)
    limit_v = HvSafetySettings().v_sig_limit_v
    start = len(states)
    for value in BAD_SETPOINTS:
        setpoint.publish(Float64(data=value))
    # one reliable publisher, in order: once the controller has taken the next good set
    # point it has handled every bad one before it
    marker_n = 4.1
    setpoint.publish(Float64(data=marker_n))
    after = states.wait_for(lambda m: m[-1].setpoint_n == marker_n, 10.0, 'the marker set point')
    seen = {m.setpoint_n for m in after[start:]}
    assert seen <= {SETPOINT_N, marker_n}, seen
    assert all(not m.fault for m in after[start:])
    log = controller.output()
    assert log.count('refused') >= len(BAD_SETPOINTS), log[-3000:]
    # the loop kept controlling, the HV driver stayed armed, the output never above its limit
    bench.wait_output(lambda v: v > 0.5, 5.0, 'still live')
    assert bench.hv_fault() is None
    assert max(m.data for m in bench.dac.snapshot()[0]) <= limit_v + 1e-9


def _environ(pid: int) -> dict[str, str]:
    raw = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
    return dict(item.decode().split('=', 1) for item in raw if b'=' in item)


def _node_names(probe) -> list[str]:
    """The domain's nodes as ``ros2 node list`` shows them: hidden ones (a ``_`` name, such as a
    ros2 daemon a user left on this domain id) left out."""
    return sorted(ns.rstrip('/') + '/' + name for name, ns in probe.node.get_node_names_and_namespaces()
                  if not name.startswith('_'))


def test_two_benches_on_different_domains_do_not_see_each_other(ros_graph, tmp_path):
    (tmp_path / 'b').mkdir()
    other = RosGraph(tmp_path / 'b')
    try:
        assert other.domain_id != ros_graph.domain_id
        # generous sensor watchdogs: six 1 kHz nodes share two cores here
        params = {'sensor_timeout_s': 1.0, 'command_timeout_s': 1.0}
        a = start_sim_bench(ros_graph, hv_params=params)
        b = start_sim_bench(other, hv_params=params)
        for bench in (a, b):
            for process in (bench.plant, bench.load_cell, bench.hv):
                env = _environ(process.pid)
                assert env['ROS_DOMAIN_ID'] == str(bench.graph.domain_id)
                # the project's DDS profile (UDP on 127.0.0.1, no shared memory), as it is
                assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
                assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_localhost.xml')
        # A is driven to 2 V; B, commanded nothing, stays at 0
        pub = a.command_publisher()
        while a.output_v() < 2.0 - 1e-6:
            pub.publish(Float64(data=2.0))
            a.dac.wait_count(len(a.dac) + 5, timeout=5.0)
        count = len(b.dac)
        deadline = time.monotonic() + 10.0
        while len(b.dac) < count + 20:   # >= 1 s (written at least at 20 Hz); A held at 2 V
            assert time.monotonic() < deadline, 'B wrote no DAC value for 10 s'
            pub.publish(Float64(data=2.0))
            time.sleep(0.02)  # the command rate of a controller, not a synchronisation
        later = b.dac.snapshot()[0][count:]
        assert all(m.data == 0.0 for m in later)
        assert b.output_v() == 0.0
        assert a.hv_fault() is None and b.hv_fault() is None
        # by now each side has long discovered its own nodes; it sees one of each, not two
        expected = ['/hv_amplifier', '/load_cell', '/plant', '/test_probe']
        for bench in (a, b):
            assert _node_names(bench.probe) == expected, _node_names(bench.probe)
            # and the other bench's probe's publisher is not seen on this domain
            assert bench.probe.node.count_publishers('/hv_amplifier/command') == (1 if bench is a else 0)
    finally:
        other.close()
