"""The driver nodes on their serial backends, against the fake board on real ptys.

This is the real-bench configuration (a microcontroller board on two serial
links) with the board replaced by ``deap_driver.fake_board`` in the test
process: the nodes are separate processes that open the pty by its path.
"""

import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from std_msgs.msg import Float64

from deap_common import rosutil
from deap_driver.fake_board import FakeAmplifier, FakeLoadCell
from deap_driver.protocol import EnableCommand, VoltageCommand
from deap_testing.benchgraph import HV_TEST_DEFAULTS, command_until_held, diagnostic_status

#: the fake board's threads share this process: no full collection may stop them (conftest)
pytestmark = pytest.mark.usefixtures('frozen_heap')

FORCE_N = 3.25


@pytest.fixture
def load_cell_board(tmp_path):
    board = FakeLoadCell(str(tmp_path / 'ttyLOADCELL'))
    board.start_streaming(1000.0, lambda t: FORCE_N, noise_counts=0.0,
                          fault_every={'garbage': 50, 'truncated': 170, 'out_of_order': 230})
    yield board
    board.close()


@pytest.fixture
def amplifier_board(tmp_path):
    board = FakeAmplifier(str(tmp_path / 'ttyAMPLIFIER'), monitor_rate_hz=100.0)
    yield board
    board.close()


def test_serial_load_cell_publishes_clean_forces_and_counts_garbage(ros_graph, load_cell_board):
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    ros_graph.launch('deap_driver', 'load_cell', params={
        'backend': 'serial', 'serial.port': load_cell_board.port.link_path,
        'diagnostics_period_s': 0.2})
    messages = wrench.wait_count(2000, timeout=30.0)
    forces = [m.wrench.force.y for m in messages[-1500:]]
    assert all(f == f for f in forces)                       # never a NaN
    assert max(abs(f - FORCE_N) for f in forces) < 1e-3      # counts quantise at ~nN
    assert all(m.header.frame_id == 'load_cell' for m in messages[-10:])
    # the injected faults were counted and skipped
    diagnostics.wait_for(lambda _m: int(diagnostic_status(diagnostics, 'load_cell')[1].get('rejected', 0)) >= 10,
                         10.0, 'rejected lines counted')
    _, values = diagnostic_status(diagnostics, 'load_cell')
    # a reason that never occurred has no key: garbage is counted as one or the other
    assert int(values.get('rejected_malformed', 0)) + int(values.get('rejected_non_ascii', 0)) > 0
    assert int(values['rejected_out_of_order']) > 0

    # unplugged: the stream stops, diagnostics say so, the node lives on
    load_cell_board.stop_streaming()
    load_cell_board.port.unplug()
    diagnostics.wait_for(
        lambda _m: diagnostic_status(diagnostics, 'load_cell')[0] is not None
        and diagnostic_status(diagnostics, 'load_cell')[0].message in ('device disconnected', 'no samples'),
        10.0, 'the unplug reported')
    assert ros_graph.processes[0].alive()


def test_serial_amplifier_needs_explicit_activation_and_ramps_down(
        ros_graph, load_cell_board, amplifier_board):
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    ros_graph.launch('deap_driver', 'load_cell', params={
        'backend': 'serial', 'serial.port': load_cell_board.port.link_path})
    hv = ros_graph.launch('deap_driver', 'hv_amplifier', params={
        'backend': 'serial', 'serial.port': amplifier_board.port.link_path,
        'auto_activate': True, 'command_timeout_s': 1.0,
        # the fake board streams from this test's process, which a busy machine can
        # hold up for 0.1-0.2 s; the sensor watchdog is tested elsewhere, the ramp here
        **HV_TEST_DEFAULTS})
    wrench.wait_count(500, timeout=30.0)
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=15.0)
    # auto_activate is refused with the serial backend: still unconfigured, board disabled
    state = probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
    assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    assert 'auto_activate refused' in hv.output()
    pub.publish(Float64(data=2.0))
    assert not amplifier_board.state.enabled and amplifier_board.state.millivolts == 0

    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=Transition(id=transition)))
        assert reply.success
    command_until_held(pub, amplifier_board, 2.0)
    # held for a while: the driver's keep-alive is V alone, the E 1 went once (arming)
    held = len(amplifier_board.commands())
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        pub.publish(Float64(data=2.0))
        amplifier_board.wait_for(lambda: len(amplifier_board.commands()) > held + 20, 0.05)
    commands = amplifier_board.commands()
    assert commands.count(EnableCommand(True)) == 1, commands
    assert len([c for c in commands[held:] if isinstance(c, VoltageCommand)]) >= 5
    count = len(amplifier_board.commands())

    hv.signal(signal.SIGINT)
    assert hv.wait(10.0) == 0
    after = amplifier_board.commands()[count:]
    volts = [c.millivolts for c in after if isinstance(c, VoltageCommand)]
    assert volts and volts[-1] == 0
    assert len([v for v in volts if 0 < v < 2000]) >= 10      # a ramp, not a jump
    assert EnableCommand(False) in after
    assert not amplifier_board.state.enabled


def test_unplugged_load_cell_stops_the_loop_and_zeroes_the_amplifier(
        ros_graph, load_cell_board, amplifier_board):
    """The real-bench chain (both drivers on serial, the controller between them): the
    load-cell device unplugged mid-run -> the controller commands 0 and reports, and the
    HV driver latches SENSOR_STALE and puts 0 V on the board, each within its timeout."""
    from deap_msgs.msg import ControllerState
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    states = probe.subscribe(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
    commands = probe.subscribe(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    controller = ros_graph.launch('deap_control', 'force_controller')   # default timeouts
    ros_graph.launch('deap_driver', 'load_cell', params={
        'backend': 'serial', 'serial.port': load_cell_board.port.link_path})
    ros_graph.launch('deap_driver', 'hv_amplifier', params={
        'backend': 'serial', 'serial.port': amplifier_board.port.link_path,
        'command_timeout_s': 1.0})
    wrench.wait_count(500, timeout=30.0)
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=Transition(id=transition)))
        assert reply.success
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=30.0)
    # the board's force stays at 3.25 N whatever the voltage: asking 3.0 N makes the
    # controller raise its command until the board has real volts on it
    setpoint.publish(Float64(data=3.0))
    assert amplifier_board.wait_for(lambda: amplifier_board.state.enabled
                                    and amplifier_board.state.millivolts > 500, 20.0), amplifier_board.state
    count = len(amplifier_board.commands())

    load_cell_board.stop_streaming()
    load_cell_board.port.unplug()
    unplugged = time.monotonic()
    commands.wait_for(lambda m: m and m[-1].data == 0.0, 5.0, 'the controller commanding 0')
    controller_zero_s = commands.times[-1] - unplugged
    fault = states.wait_for(lambda m: m and m[-1].fault, 5.0, 'the controller reporting')[-1]
    assert 'silent' in fault.fault_reason
    assert amplifier_board.wait_for(lambda: amplifier_board.state.millivolts == 0
                                    and not amplifier_board.state.enabled, 5.0), amplifier_board.state
    board_zero_s = time.monotonic() - unplugged
    print(f'load cell unplugged: controller commands 0 after {controller_zero_s * 1e3:.0f} ms, '
          f'the board at 0 V and disabled after {board_zero_s * 1e3:.0f} ms')
    assert controller_zero_s < 0.15 + 0.1           # the controller's sensor_timeout_s (default)
    assert board_zero_s < 0.2 + 0.1                  # the HV driver's sensor_timeout_s (default)
    after = amplifier_board.commands()[count:]
    assert EnableCommand(False) in after
    diagnostics.wait_for(
        lambda _m: diagnostic_status(diagnostics, 'hv_amplifier')[1].get('fault_code') == 'SENSOR_STALE',
        10.0, 'SENSOR_STALE reported')
    assert controller.alive()


def test_a_board_enabled_against_the_driver_is_latched_and_disabled(ros_graph, amplifier_board):
    """The board turns itself on (an E 0 it read as E 1, one bit apart) while the driver
    has it disabled: the state in its monitor lines shows it, the driver latches BACKEND
    within the grace and a monitor period, and the board gets E 0."""
    probe = ros_graph.probe
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    ros_graph.launch('deap_driver', 'hv_amplifier', params={
        'backend': 'serial', 'serial.port': amplifier_board.port.link_path,
        'diagnostics_period_s': 0.1})
    reply = probe.call(ChangeState, '/hv_amplifier/change_state', ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_CONFIGURE)))
    assert reply.success
    # the driver reads the board's monitor lines (past the grace of its E 0 at configure)
    diagnostics.wait_for(lambda _m: int(diagnostic_status(diagnostics, 'hv_amplifier')[1].get(
        'monitor_lines', 0)) >= 20, 10.0, 'monitor lines read')
    count = len(amplifier_board.commands())
    amplifier_board.misread(EnableCommand(True))
    on = time.monotonic()
    diagnostics.wait_for(lambda _m: diagnostic_status(diagnostics, 'hv_amplifier')[1].get(
        'fault_code') == 'BACKEND', 10.0, 'BACKEND latched')
    latched_s = time.monotonic() - on
    _, values = diagnostic_status(diagnostics, 'hv_amplifier')
    assert 'enabled while the host has it disabled' in values['fault_reason'], values
    assert amplifier_board.wait_for(lambda: not amplifier_board.state.enabled, 5.0)
    assert EnableCommand(False) in amplifier_board.commands()[count:]
    assert EnableCommand(True) not in amplifier_board.commands()
    print(f'board enabled against the driver: BACKEND latched and reported within '
          f'{latched_s * 1e3:.0f} ms')
