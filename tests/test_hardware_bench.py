"""The real bench in one command: ``ros2 run deap_bench bench --hardware --load-cell-port P
--amplifier-port Q``, against the fake board on two ptys (the board on its USB links) and
against the board's firmware in simavr.

No plant runs; the two drivers are on their serial backends; the HV driver is configured at
start (port open, output 0, disabled) and stays so until the operator activates it; the
start-up lines say what was found (the board's banner, the calibration, the HV limit); SIGINT
ramps the output to 0 and disables the board.
"""

from __future__ import annotations

import signal
import time

import pytest
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from std_msgs.msg import Float64

from deap_common import rosutil
from deap_driver.fake_board import FakeAmplifier, FakeLoadCell, LoadCellCalibration
from deap_driver.protocol import EnableCommand, VoltageCommand
from deap_testing.benchgraph import command_until_held
from deap_testing.firmware_build import build_firmware
from deap_testing.sim_board import SimBoard, dac_code

#: the fake board's threads share this process: no full collection may stop them (conftest)
pytestmark = pytest.mark.usefixtures('frozen_heap')

FORCE_N = 3.25


@pytest.fixture(params=[True, False], ids=['restarts-on-open', 'no-restart'])
def boards(tmp_path, request):
    """The two links; the amplifier's board announces itself to the host that opens its port
    (as an Arduino Mega, which restarts when its port opens) or only at power-up."""
    load_cell = FakeLoadCell(str(tmp_path / 'ttyLOADCELL'))
    load_cell.start_streaming(1000.0, lambda t: FORCE_N, noise_counts=0.0)
    amplifier = FakeAmplifier(str(tmp_path / 'ttyAMPLIFIER'), monitor_rate_hz=100.0,
                              announce_on_open=request.param)
    yield load_cell, amplifier
    amplifier.close()
    load_cell.close()


def test_the_hardware_bench_starts_configured_and_arms_only_when_told(ros_graph, boards):
    load_cell, amplifier = boards
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    bench = ros_graph.launch('deap_bench', 'bench', '--hardware', '--load-cell-port', load_cell.port.link_path,
                             '--amplifier-port', amplifier.port.link_path, params={'command_timeout_s': 1.0})
    messages = wrench.wait_count(500, timeout=30.0)
    assert abs(messages[-1].wrench.force.y - FORCE_N) < 1e-3
    # what it found, in its start-up lines
    bench.wait_output('board: ', timeout=10.0)
    out = bench.output()
    if amplifier.announce_on_open:
        assert 'board: deap-board firmware 1.1' in out
    else:
        assert 'board: no banner within 3 s of opening the port' in out
    assert f'load cell on backend serial on {load_cell.port.link_path}' in out and 'calibration C2' in out
    assert f'configured with backend serial on {amplifier.port.link_path}: output 0, amplifier disabled' in out
    assert 'HV limit 7450 V' in out and 'ros2 lifecycle set /hv_amplifier activate' in out
    # no plant; the HV driver configured, not active; the board disabled at 0 V
    assert 'plant' not in probe.node.get_node_names()
    state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_INACTIVE
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=15.0)
    pub.publish(Float64(data=2.0))
    amplifier.wait_for(lambda: False, 0.3)
    assert not amplifier.state.enabled and amplifier.state.millivolts == 0
    assert EnableCommand(True) not in amplifier.commands()

    # the operator arms it
    reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                       ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
    assert reply.success
    command_until_held(pub, amplifier, 2.0)
    count = len(amplifier.commands())
    bench.signal(signal.SIGINT)
    assert bench.wait(15.0) == 0, bench.output()[-3000:]
    after = amplifier.commands()[count:]
    volts = [c.millivolts for c in after if isinstance(c, VoltageCommand)]
    assert volts and volts[-1] == 0 and EnableCommand(False) in after and not amplifier.state.enabled


@pytest.mark.parametrize('args, message', [
    (['--hardware'], '--hardware needs --load-cell-port P and --amplifier-port Q'),
    (['--load-cell-port', '/dev/null'], '--load-cell-port and --amplifier-port go with --hardware'),
])
def test_the_hardware_bench_without_its_ports_is_one_line(ros_graph, args, message):
    bench = ros_graph.launch('deap_bench', 'bench', *args)
    assert bench.wait(30.0) == 2
    assert message in bench.output()


def test_an_amplifier_port_that_does_not_open_stops_the_bench_with_a_reason(ros_graph, tmp_path):
    load_cell = FakeLoadCell(str(tmp_path / 'ttyLOADCELL'))
    load_cell.start_streaming(1000.0, lambda t: FORCE_N, noise_counts=0.0)
    try:
        bench = ros_graph.launch('deap_bench', 'bench', '--hardware', '--load-cell-port', load_cell.port.link_path,
                                 '--amplifier-port', str(tmp_path / 'no-such-port'))
        assert bench.wait(30.0) == 1
    finally:
        load_cell.close()
    out = bench.output()
    assert 'configure failed' in out and 'error: the HV driver could not be configured' in out


def test_the_hardware_bench_drives_the_firmware_in_simavr(ros_graph, tmp_path):
    build = build_firmware()
    board = SimBoard(build.sim, build.elf, tmp_path / 'dev')
    try:
        board.set_counts(LoadCellCalibration().counts_for_force(FORCE_N))
        probe = ros_graph.probe
        wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
        bench = ros_graph.launch('deap_bench', 'bench', '--hardware', '--load-cell-port', board.load_cell_port,
                                 '--amplifier-port', board.amplifier_port, params={'command_timeout_s': 1.0})
        messages = wrench.wait_count(200, timeout=30.0)
        assert abs(messages[-1].wrench.force.y - FORCE_N) < 0.01
        # configured: the driver's connection sent E 0 / V 0, nothing enabled it
        assert board.wait_event(lambda e: e.kind == 'enable', 10.0, 'enable line').value == '0'
        state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
        assert state.current_state.id == State.PRIMARY_STATE_INACTIVE
        for _ in range(5):   # refused while simavr's stream stalls on a busy machine (test_firmware_sim)
            wrench.wait_count(len(wrench) + 100, timeout=10.0)
            reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                               ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
            if reply.success:
                break
        assert reply.success, bench.output()[-2000:]
        pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
        probe.wait_for_subscribers(pub, 1, timeout=15.0)
        code = str(dac_code(2.0))
        deadline = time.monotonic() + 20.0
        while not board.event_within(lambda e: e.kind == 'dac' and e.value == code, 0.05):
            pub.publish(Float64(data=2.0))
            assert time.monotonic() < deadline, board.events[-10:]
        count = len(board.events)
        bench.signal(signal.SIGINT)
        assert bench.wait(15.0) == 0, bench.output()[-3000:]
        board.wait_event(lambda e: e.kind == 'dac' and e.value == '0', 5.0, 'DAC at 0', after=count)
        board.wait_event(lambda e: e.kind == 'enable' and e.value == '0', 5.0, 'disabled', after=count)
    finally:
        board.close()
