"""A dead HV driver leaves no high voltage; every shutdown signal ramps it down.

* The board's amplifier watchdog (no V_sig write for 500 ms while enabled: output 0 and
  disabled until enabled again) as the simulated bench runs it
  (:class:`deap_sim.watchdog.AmplifierWatchdog`), rule by rule.
* The HV driver SIGKILLed while energised: on the simulated bench the plant's HV
  (``/sim/actuator_state`` voltage_v) falls from within the watchdog period of the kill;
  with the serial backend the fake board's watchdog zeroes and disables its output.
* SIGHUP and SIGQUIT ramp the output to 0 before the driver exits, as SIGINT and SIGTERM do.
* Bad start-up input ends a node with one line and exit status 1, no traceback; a bad value
  set at run time is refused with its reason.
* A callback that raises in the HV driver's process ramps the output down before the
  process ends (status 1).
"""

from __future__ import annotations

import math
import re
import signal
import sys
import time

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64
from test_service_fuzz import Commander

from deap_common import rosutil, wires
from deap_model import DEFAULT_PARAMETERS
from deap_sim.watchdog import MAX_TICK_GAP_S, WATCHDOG_TIMEOUT_S, AmplifierWatchdog
from deap_testing.benchgraph import HV_TEST_DEFAULTS, start_sim_bench

HOLD_V = 3.45  # ~3.9 kV


# ------------------------------------------------------------------ the rule
def _run(watchdog: AmplifierWatchdog, start_s: float, seconds: float, dt_s: float = 0.001) -> float | None:
    """Tick at ``dt_s`` for ``seconds``; the time it tripped, or None."""
    t = start_s
    tripped = None
    while t < start_s + seconds - 1e-12:
        t += dt_s
        if watchdog.tick(t) and tripped is None:
            tripped = t
    return tripped


def test_the_watchdog_trips_after_500_ms_without_a_v_write_while_enabled():
    assert WATCHDOG_TIMEOUT_S == 0.5
    watchdog = AmplifierWatchdog()
    watchdog.tick(0.0)
    assert _run(watchdog, 0.0, 2.0) is None          # disabled: nothing to trip
    watchdog.enable(True)                             # the edge: a full period from here
    for k in range(20):                               # fed every 50 ms: holds
        assert _run(watchdog, 2.0 + 0.05 * k, 0.05) is None
        watchdog.command()
    assert watchdog.enabled
    tripped = _run(watchdog, 3.0, 1.0)
    assert tripped == pytest.approx(3.5, abs=0.0015) and not watchdog.enabled
    assert watchdog.trips == 1
    watchdog.command()                                # a V write alone does not re-enable
    assert _run(watchdog, 4.0, 0.1) is None and not watchdog.enabled
    watchdog.enable(True)                             # an enable edge does, for a full period
    assert _run(watchdog, 4.1, 0.49) is None and watchdog.enabled
    watchdog.enable(True)                             # a repeated enable is no edge: no feed
    assert _run(watchdog, 4.59, 0.1) == pytest.approx(4.6, abs=0.0015)
    watchdog.enable(False)
    assert not watchdog.enabled


def test_a_stalled_plant_does_not_blame_the_driver():
    """A gap between two plant ticks counts at most MAX_TICK_GAP_S: the writes sent meanwhile
    had not been taken in yet (the composed bench stalled as a whole)."""
    watchdog = AmplifierWatchdog()
    watchdog.enable(True)
    watchdog.tick(0.0)
    assert not watchdog.tick(2.0)                     # a 2 s stall of the plant itself
    assert watchdog.silent_s == pytest.approx(MAX_TICK_GAP_S)
    watchdog.command()                                # the backlog arrives
    assert _run(watchdog, 2.0, 0.4) is None and watchdog.enabled
    with pytest.raises(ValueError):
        watchdog.tick(float('nan'))
    with pytest.raises(ValueError):
        AmplifierWatchdog(timeout_s=0.0)


# ------------------------------------------------------------------ a driver killed
def _ramp_up(bench, pub, value_v=HOLD_V):
    bench.ramp_to(pub, value_v)


def _discharge_s(v0_v: float, below_v: float) -> float:
    """How long the simulated amplifier takes from ``v0_v`` to ``below_v`` once disabled:
    slew-limited while the lag asks for more than the slew, then the first-order lag."""
    p = DEFAULT_PARAMETERS
    knee_v = p.amplifier_slew_v_per_s * p.amplifier_tau_s   # where the lag takes over
    slew_s = max(v0_v - knee_v, 0.0) / p.amplifier_slew_v_per_s
    return slew_s + p.amplifier_tau_s * math.log(max(min(v0_v, knee_v), below_v) / below_v)


def test_a_killed_driver_leaves_no_high_voltage_on_the_simulated_bench(ros_graph):
    bench = start_sim_bench(ros_graph, hv_params={'command_timeout_s': 1.0}, composed=False)
    pub = bench.command_publisher()
    _ramp_up(bench, pub)
    commander = Commander(pub, HOLD_V)   # the commands go on until the kill
    try:
        held = bench.actuator.wait_for(lambda m: m and m[-1].voltage_v > 3850.0, 10.0, 'HV held')
    finally:
        commander.close()
    hv_v = held[-1].voltage_v
    count = len(bench.actuator)
    bench.hv.signal(signal.SIGKILL)
    killed = time.monotonic()
    assert bench.hv.wait(5.0) == -signal.SIGKILL
    below_v = 1.0
    bound_s = WATCHDOG_TIMEOUT_S + _discharge_s(hv_v, below_v) + 0.15
    bench.actuator.wait_for(lambda m: len(m) > count and m[-1].voltage_v < below_v,
                            bound_s + 2.0, f'the plant HV below {below_v} V')
    messages, times = bench.actuator.snapshot()
    after = list(zip(times[count:], messages[count:]))
    falling = next(t for t, m in after if m.voltage_v < hv_v - 50.0)
    low = next(t for t, m in after if m.voltage_v < below_v)
    bench.plant.wait_output('amplifier watchdog: no input-wire write for')
    silent_s = float(re.search(r'amplifier watchdog: no input-wire write for (\d+\.\d+) s',
                               bench.plant.output()).group(1))
    print(f'HV driver SIGKILLed at {hv_v:.0f} V: the plant watchdog tripped after '
          f'{silent_s * 1e3:.0f} ms without a V_sig write; HV falling {(falling - killed) * 1e3:.0f} ms '
          f'and below {below_v:g} V {(low - killed) * 1e3:.0f} ms after the kill '
          f'(bound {bound_s * 1e3:.0f} ms)')
    assert WATCHDOG_TIMEOUT_S <= silent_s < WATCHDOG_TIMEOUT_S + 0.01
    assert falling - killed < WATCHDOG_TIMEOUT_S + 0.15
    assert low - killed < bound_s
    assert bench.plant.alive()


def test_a_killed_serial_driver_leaves_no_high_voltage_on_the_board(ros_graph, tmp_path):
    import gc

    from deap_driver.fake_board import FakeAmplifier, FakeLoadCell
    gc.collect()
    gc.freeze()  # the fake board's threads share this process (conftest.frozen_heap)
    load_cell_board = FakeLoadCell(str(tmp_path / 'ttyLOADCELL'))
    load_cell_board.start_streaming(1000.0, lambda t: 3.0, noise_counts=0.0)
    board = FakeAmplifier(str(tmp_path / 'ttyAMPLIFIER'), monitor_rate_hz=100.0)
    try:
        assert board.watchdog_s == WATCHDOG_TIMEOUT_S
        probe = ros_graph.probe
        ros_graph.launch('deap_driver', 'load_cell', params={
            'backend': 'serial', 'serial.port': load_cell_board.port.link_path})
        hv = ros_graph.launch('deap_driver', 'hv_amplifier', params={
            'backend': 'serial', 'serial.port': board.port.link_path, 'command_timeout_s': 1.0,
            **HV_TEST_DEFAULTS})
        pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
        probe.wait_for_subscribers(pub, 1, timeout=30.0)
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            deadline = time.monotonic() + 20.0
            while not probe.call(ChangeState, '/hv_amplifier/change_state',
                                 ChangeState.Request(transition=Transition(id=transition))).success:
                assert time.monotonic() < deadline, f'transition {transition} refused'
                time.sleep(0.2)  # activation waits for a fresh load cell
        target_mv = int(round(HOLD_V * 1000))
        deadline = time.monotonic() + 20.0
        while not (board.state.enabled and board.state.millivolts == target_mv):
            pub.publish(Float64(data=HOLD_V))
            board.wait_for(lambda: board.state.millivolts == target_mv, 0.02)
            assert time.monotonic() < deadline, board.state
        hv_v = board.state.hv_v
        hv.signal(signal.SIGKILL)
        killed = time.monotonic()
        assert board.wait_for(lambda: not board.state.enabled and board.state.hv_v == 0.0,
                              WATCHDOG_TIMEOUT_S + 2.0), board.state
        zero_s = time.monotonic() - killed
        print(f'serial HV driver SIGKILLed at {hv_v:.0f} V: the board watchdog zeroed and '
              f'disabled the output {zero_s * 1e3:.0f} ms after the kill (faults sent '
              f'{board.faults_sent})')
        assert 'WD' in board.faults_sent
        assert zero_s < WATCHDOG_TIMEOUT_S + 0.1
    finally:
        board.close()
        load_cell_board.close()
        gc.unfreeze()


# ------------------------------------------------------------------ shutdown signals
@pytest.mark.parametrize('sig', [signal.SIGHUP, signal.SIGQUIT], ids=['SIGHUP', 'SIGQUIT'])
def test_sighup_and_sigquit_ramp_to_zero_before_exit(ros_graph, sig):
    bench = start_sim_bench(ros_graph, hv_params={'slew_rate_v_per_s': 10.0,
                                                  'command_timeout_s': 1.0}, composed=False)
    pub = bench.command_publisher()
    _ramp_up(bench, pub, 2.0)
    count = len(bench.dac)
    bench.hv.signal(sig)
    assert bench.hv.wait(10.0) == 0
    ramp = [m.data for m in bench.dac.snapshot()[0][count:]]
    assert ramp and ramp[-1] == 0.0
    assert bench.enable.last().data == 0.0
    assert len([v for v in ramp if 0.0 < v < 2.0]) >= 10   # a ramp, not a jump
    assert max(ramp) <= 2.0
    assert f'{signal.Signals(sig).name} received, shutting down' in bench.hv.output()


# ------------------------------------------------------------------ bad start-up input
def _one_line_exit(process) -> str:
    assert process.wait(30.0) == 1
    out = process.output()
    assert 'Traceback' not in out, out
    errors = [line for line in out.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1, out
    return errors[0]


# (a denormal such as 1e-320 reaches a node only through ``ros2 param set``: rcl's YAML
# parser takes the text of one, on the command line or in a parameter file, for a string)
@pytest.mark.parametrize('package, executable, params, expected', [
    ('deap_driver', 'load_cell', {'c2_v_per_n': 1e-12}, "c2_v_per_n = 1e-12 V/N is not a load cell's"),
    ('deap_driver', 'load_cell', {'backend': 'serial', 'serial.port': '/dev/no-such-port'},
     'cannot open /dev/no-such-port'),
    ('deap_sim', 'plant', {'film_thickness_m': 1e-9}, 'film_thickness_m'),
    ('deap_sim', 'plant', {'load_cell_sensitivity_v_per_n': 1e-12}, 'load_cell_sensitivity_v_per_n'),
    ('deap_sim', 'plant', {'amplifier_gain_c10': 1e-12}, 'amplifier_gain_c10'),
])
def test_bad_start_up_input_is_one_line_and_exit_1(ros_graph, package, executable, params, expected):
    line = _one_line_exit(ros_graph.launch(package, executable, params=params))
    print(line)
    assert expected in line


def test_an_implausible_sensitivity_set_at_run_time_is_refused_with_its_reason(ros_graph):
    load_cell = ros_graph.launch('deap_driver', 'load_cell')
    result, = ros_graph.probe.set_parameters('/load_cell', {'c2_v_per_n': 1e-320}, timeout=30.0)
    assert not result.successful
    assert 'must be at least 1e-09 V/N' in result.reason
    assert ros_graph.probe.get_parameters('/load_cell', ['c2_v_per_n'])['c2_v_per_n'] > 1e-4
    assert load_cell.alive()


def test_a_missing_amplifier_port_fails_configure_with_its_reason(ros_graph):
    hv = ros_graph.launch('deap_driver', 'hv_amplifier', params={
        'backend': 'serial', 'serial.port': '/dev/no-such-amplifier'})
    reply = ros_graph.probe.call(ChangeState, '/hv_amplifier/change_state', ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_CONFIGURE)), timeout=30.0)
    assert reply.success is False
    hv.wait_output('configure failed')
    assert '/dev/no-such-amplifier' in hv.output() and 'Traceback' not in hv.output()
    assert hv.alive()


# ------------------------------------------------------------------ a crash in the process
CRASHING_DRIVER = '''
import sys
from rclpy.node import Node
from std_msgs.msg import Float64
from deap_common import rosutil
from deap_driver.hv_amplifier_node import HvAmplifierNode


class Bomb(Node):
    """A node whose subscription raises: a bug in a callback of the HV driver's process."""

    def __init__(self):
        super().__init__('bomb')
        self.create_subscription(Float64, '/bomb', self._explode, 10)

    def _explode(self, msg):
        raise RuntimeError(f'bug in a callback ({msg.data})')


hv = (HvAmplifierNode, lambda node, spin_for: node.shutdown_hook(spin_for))
sys.exit(rosutil.run_nodes([hv, (Bomb, None)], ['crash', '--ros-args', *sys.argv[1:]]))
'''


def test_a_callback_that_raises_still_ramps_the_output_down(ros_graph):
    """A bug (an exception out of a callback) ends the process, after the HV driver's
    shutdown hook ramped the output to 0 at its slew limit."""
    from deap_testing.rosgraph import RosProcess
    params = {'auto_activate': True, 'slew_rate_v_per_s': 10.0, 'command_timeout_s': 1.0,
              **HV_TEST_DEFAULTS}
    argv = [arg for name, value in params.items()
            for arg in ('-p', f'hv_amplifier:{name}:={"true" if value is True else value}')]
    ros_graph.launch('deap_sim', 'plant')
    ros_graph.launch('deap_driver', 'load_cell')
    log_path = ros_graph.log_dir / 'crash.log'
    crash = RosProcess([sys.executable, '-c', CRASHING_DRIVER, *argv], ros_graph.env, log_path)
    ros_graph.processes.append(crash)
    probe = ros_graph.probe
    dac = probe.subscribe(Float64, wires.AMPLIFIER_INPUT, rosutil.RELIABLE_QOS)
    enable = probe.subscribe(Float64, wires.AMPLIFIER_ENABLE, rosutil.LATCHED_QOS)
    enable.wait_for(lambda m: m and m[-1].data > wires.ENABLE_THRESHOLD_V, 60.0,
                    'the amplifier enabled (armed)')
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=30.0)
    deadline = time.monotonic() + 20.0
    while not (dac.last() is not None and dac.last().data >= 2.0 - 1e-6):
        pub.publish(Float64(data=2.0))
        time.sleep(0.01)
        assert time.monotonic() < deadline, 'output never reached the command'
    count = len(dac)
    bomb = probe.publisher(Float64, '/bomb', 10)
    probe.wait_for_subscribers(bomb, 1, timeout=30.0)
    bomb.publish(Float64(data=1.0))
    assert crash.wait(15.0) == 1
    ramp = [m.data for m in dac.snapshot()[0][count:]]
    out = crash.output()
    assert 'a callback raised, shutting down' in out and 'bug in a callback (1.0)' in out
    assert ramp and ramp[-1] == 0.0 and enable.last().data == 0.0
    assert len([v for v in ramp if 0.0 < v < 2.0]) >= 10   # a ramp, not a jump
