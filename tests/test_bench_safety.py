"""HV safety through the real graph: every rule with its time to zero output, measured.

The output is what the HV driver writes to the amplifier (the DAC wire and
the enable line), watched from the test process.
"""

import math
import re
import signal
import time

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_driver.hv_safety import RISE_INTERVAL_MAX_S, HvSafetySettings
from deap_testing.benchgraph import start_sim_bench

HOLD_V = 2.0


def _drive(bench, pub, value, seconds):
    """Publish ``value`` at 100 Hz for ``seconds`` (a command stream, as a controller sends)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(Float64(data=value))
        time.sleep(0.01)


def _ramp_up(bench, pub):
    start = time.monotonic()
    while bench.output_v() < HOLD_V - 1e-6:
        pub.publish(Float64(data=HOLD_V))
        time.sleep(0.01)
        assert time.monotonic() - start < 10.0, 'output never reached the command'


def test_nothing_energised_until_activated(ros_graph):
    bench = start_sim_bench(ros_graph, auto_activate=False)
    probe = bench.probe
    pub = bench.command_publisher()
    state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    _drive(bench, pub, HOLD_V, 0.5)
    assert bench.output_v() == 0.0
    # dropped, and said so with the way out: the command asks for a voltage
    bench.hv.wait_output('command 2.000 V dropped: /hv_amplifier is unconfigured; '
                         'ros2 lifecycle set /hv_amplifier configure', timeout=10.0)
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        result = probe.call(ChangeState, '/hv_amplifier/change_state',
                            ChangeState.Request(transition=Transition(id=transition)))
        assert result.success
    # a command sent before activation does not energise: only new ones do
    assert bench.output_v() == 0.0
    _ramp_up(bench, pub)
    result = probe.call(ChangeState, '/hv_amplifier/change_state',
                        ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
    assert result.success
    assert bench.output_v() == 0.0  # deactivate returns after the ramp to 0
    _drive(bench, pub, HOLD_V, 0.3)
    assert bench.output_v() == 0.0


def test_command_timeout_zeroes_output(ros_graph):
    bench = start_sim_bench(ros_graph, hv_params={'command_timeout_s': 0.2})
    pub = bench.command_publisher()
    _ramp_up(bench, pub)
    last_command = time.monotonic()
    zero_at = bench.wait_output(lambda v: v == 0.0, 2.0, 'to fall to 0')
    latency = zero_at - last_command
    bench.wait_fault('COMMAND_TIMEOUT')
    # the driver's own measure of the silence it latched on (its clock, not the probe's)
    silent_s = float(re.search(r'no command for ([0-9.]+) s', bench.hv_fault_reason()).group(1))
    print(f'command timeout 0.2 s: latched after {silent_s * 1e3:.0f} ms of silence, '
          f'output 0 seen by the probe {latency * 1e3:.0f} ms after the last command')
    assert 0.2 <= silent_s < 0.2 + 0.05       # within a diagnostics tick of the timeout
    # the probe's view adds its own delivery delay (tens of ms on a busy 2-core machine)
    assert 0.15 < latency < 0.2 + 0.3
    _drive(bench, pub, HOLD_V, 0.3)  # latched: new commands do nothing
    assert bench.output_v() == 0.0
    reply = bench.probe.call(Trigger, '/hv_amplifier/reset', Trigger.Request())
    assert reply.success and 'COMMAND_TIMEOUT' in reply.message
    _ramp_up(bench, pub)  # after the reset, commands apply again


def test_invalid_commands_are_rejected(ros_graph):
    """NaN, infinite, negative, and above the amplifier's 0-10 V input range (huge ones too)."""
    bench = start_sim_bench(ros_graph)
    pub = bench.command_publisher()
    limit_v = HvSafetySettings().v_sig_limit_v
    for bad in (math.nan, -1.0, math.inf, -math.inf, 10.5, 1e300):
        _ramp_up(bench, pub)
        sent = time.monotonic()
        pub.publish(Float64(data=bad))
        zero_at = bench.wait_output(lambda v: v == 0.0, 1.0, f'0 after {bad}')
        print(f'command {bad}: output 0 after {(zero_at - sent) * 1e3:.1f} ms')
        assert zero_at - sent < 0.1
        bench.wait_fault('INVALID_COMMAND')
        assert max(m.data for m in bench.dac.snapshot()[0]) <= limit_v + 1e-9
        assert bench.probe.call(Trigger, '/hv_amplifier/reset', Trigger.Request()).success
        bench.diagnostics.wait_for(lambda _m: bench.hv_fault() is None, 5.0, 'fault cleared')


def test_absolute_limit_and_slew_whatever_is_asked(ros_graph):
    slew = 5.0
    bench = start_sim_bench(ros_graph, hv_params={'v_kv_max_v': 3000.0,
                                                  'slew_rate_v_per_s': slew})
    pub = bench.command_publisher()
    limit = (3000.0 - 210.0) / 1071.0
    start = time.monotonic()
    _drive(bench, pub, 9.5, 1.2)
    values, times = bench.dac.snapshot()
    live = [(t, m.data) for t, m in zip(times, values) if t >= start]
    assert max(v for _t, v in live) <= limit + 1e-9
    assert abs(live[-1][1] - limit) < 1e-9
    # every write of the DAC wire rises by at most slew * RISE_INTERVAL_MAX_S (one update of
    # the driver, even one after a stall of its process): judged write by write, so neither
    # the driver's nor the probe's scheduling enters (the wire keeps 1000 samples, 5 s at
    # 200 Hz, so none is lost); a jump to the limit (2.6 V) is 26x over it
    step_max = slew * RISE_INTERVAL_MAX_S
    for (t0, v0), (t1, v1) in zip(live, live[1:]):
        assert v1 - v0 <= step_max + 1e-9, (t0, v0, t1, v1)
    # and the rise as a whole takes limit / slew (~0.52 s), less the probe's delivery jitter
    slack_s = 0.15
    rising = [t for t, v in live if 0.0 < v < limit - 1e-9]
    assert rising and rising[-1] - rising[0] >= limit / slew - slack_s - 0.05   # a ramp, ~0.52 s


def test_stale_load_cell_zeroes_output(ros_graph):
    bench = start_sim_bench(ros_graph, hv_params={'sensor_timeout_s': 0.1,
                                                  'command_timeout_s': 1.0}, composed=False)
    pub = bench.command_publisher()
    _ramp_up(bench, pub)
    bench.load_cell.signal(signal.SIGKILL)
    killed, killed_wall = time.monotonic(), time.time()
    pub.publish(Float64(data=HOLD_V))
    zero_at = bench.wait_output(lambda v: v == 0.0, 5.0, '0 after the load cell died')
    bench.wait_fault('SENSOR_STALE')
    # the HV driver's own account: when it latched, and how old its last sample was then
    bench.hv.wait_output('FAULT SENSOR_STALE')
    stamp, age = re.search(r'\[(\d+\.\d+)\] \[hv_amplifier\]: FAULT SENSOR_STALE: load cell stale: '
                           r'last force sample (\d+\.\d+) s ago', bench.hv.output()).groups()
    # samples the driver took after the kill were a backlog it was too busy to take in time
    # (a machine stall); the bound counts from its last sample
    backlog_s = max(0.0, float(stamp) - float(age) - killed_wall)
    print(f'load cell killed: output 0 after {(zero_at - killed) * 1e3:.0f} ms '
          f'(the driver took samples until {backlog_s * 1e3:.0f} ms after the kill)')
    assert float(age) < 0.1 + 0.01                 # detected within one update of the timeout
    assert zero_at - killed < backlog_s + 0.1 + 0.1


def test_a_stalled_driver_reports_its_own_stall(ros_graph):
    """The HV driver's process stopped for 0.5 s (SIGSTOP) while the load cell and the commands
    go on: it latches DRIVER_STALL, not SENSOR_STALE or COMMAND_TIMEOUT, whatever it takes in
    first after the stall (the backlog of forces and commands, or its update)."""
    bench = start_sim_bench(ros_graph, hv_params={'sensor_timeout_s': 0.3,
                                                  'command_timeout_s': 1.0}, composed=False)
    pub = bench.command_publisher()
    _ramp_up(bench, pub)
    bench.hv.signal(signal.SIGSTOP)
    _drive(bench, pub, HOLD_V, 0.5)
    bench.hv.signal(signal.SIGCONT)
    resumed = time.monotonic()
    zero_at = bench.wait_output(lambda v: v == 0.0, 5.0, '0 after the stall')
    bench.wait_fault('DRIVER_STALL')
    bench.hv.wait_output('FAULT DRIVER_STALL')
    stall_s = float(re.search(r'FAULT DRIVER_STALL: driver not run for (\d+\.\d+) s',
                              bench.hv.output()).group(1))
    print(f'driver stopped 0.5 s: DRIVER_STALL after a gap of {stall_s:.3f} s between updates, '
          f'output 0 {(zero_at - resumed) * 1e3:.0f} ms after it was resumed')
    assert 0.45 < stall_s < 0.5 + 0.5
    assert zero_at - resumed < 0.2


def test_sigint_and_sigterm_ramp_to_zero_before_exit(ros_graph):
    for sig in (signal.SIGINT, signal.SIGTERM):
        bench = start_sim_bench(ros_graph, hv_params={'slew_rate_v_per_s': 10.0,
                                                      'command_timeout_s': 1.0}, composed=False)
        pub = bench.command_publisher()
        _ramp_up(bench, pub)
        count = len(bench.dac)
        bench.hv.signal(sig)
        assert bench.hv.wait(10.0) == 0
        ramp = [m.data for m in bench.dac.snapshot()[0][count:]]
        assert ramp and ramp[-1] == 0.0
        assert bench.enable.last().data == 0.0
        # it ramped (several intermediate values), never above the hold value
        assert len([v for v in ramp if 0.0 < v < HOLD_V]) >= 10
        assert max(ramp) <= HOLD_V
        for process in (bench.plant, bench.load_cell):
            process.stop()
