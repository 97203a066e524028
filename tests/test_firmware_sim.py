"""The real firmware image in simavr against the real driver nodes.

The harness (firmware/sim/deap_sim.c) runs build/deap_board.elf on a
simulated 16 MHz ATmega2560, bridges its UART0 (load-cell link) and UART1
(amplifier link) to ptys, emulates the ADS1220 and the MCP4921 on SPI and
reports DAC codes and the enable line with their simulated time. The
``load_cell`` and ``hv_amplifier`` nodes open the ptys with
``backend:=serial``, exactly as they would open /dev/ttyACM0 on the bench.

simavr is paced to wall time but cannot always keep up on a loaded 2-core
machine: rates are therefore checked against the simulated clock the
harness reports (``SimBoard.stats``), not assumed to be real time.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_common import rosutil
from deap_driver.fake_board import LoadCellCalibration
from deap_testing.benchgraph import diagnostic_status
from deap_testing.firmware_build import build_firmware
from deap_testing.rosgraph import RosProcess
from deap_testing.sim_board import SimBoard, dac_code

FORCE_N = 2.5



@pytest.fixture
def board(tmp_path: Path) -> Iterator[SimBoard]:
    build = build_firmware()
    sim = SimBoard(build.sim, build.elf, tmp_path / 'dev')
    yield sim
    sim.close()


def _activate(probe, wrench) -> None:
    """Configure and activate the HV driver.

    Activation is refused while the load cell is stale (no sample for 0.2 s of
    wall time); simavr on a loaded machine can stall that long, so activation
    is retried once fresh samples flow again (at most 5 times)."""
    reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                       ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE)))
    assert reply.success
    for _ in range(5):
        wrench.wait_count(len(wrench) + 100, timeout=10.0)
        reply = probe.call(ChangeState, '/hv_amplifier/change_state',
                           ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
        if reply.success:
            return
    raise AssertionError('activation refused 5 times (see the hv_amplifier log)')


def _start_both(ros_graph, board: SimBoard) -> RosProcess:
    board.set_counts(LoadCellCalibration().counts_for_force(FORCE_N))
    ros_graph.launch('deap_driver', 'load_cell', params={
        'backend': 'serial', 'serial.port': board.load_cell_port})
    hv = ros_graph.launch('deap_driver', 'hv_amplifier', params={
        'backend': 'serial', 'serial.port': board.amplifier_port, 'command_timeout_s': 1.0})
    return hv


def _enable_at(ros_graph, board: SimBoard, wrench, v_sig_v: float) -> tuple[Any, int]:
    """Activate the HV driver and command v_sig_v until the board's DAC holds it.

    Returns the command publisher and the index of the first board event after it.
    """
    probe = ros_graph.probe
    _activate(probe, wrench)
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=15.0)
    start = len(board.events)
    deadline = time.monotonic() + 20.0
    code = str(dac_code(v_sig_v))
    while True:
        pub.publish(Float64(data=v_sig_v))      # the driver's command topic, at ~20 Hz
        if board.event_within(lambda e: e.kind == 'dac' and e.value == code, 0.05, after=start):
            return pub, start
        assert time.monotonic() < deadline, board.events[-10:]


def _load_cell_samples_at(diagnostics, board: SimBoard) -> tuple[int, float]:
    """The driver's sample count from its next diagnostics message, and the board's
    simulated time right then (the count lags it by the pipeline's few ms)."""
    count = len(diagnostics)
    diagnostics.wait_for(lambda m: len(m) > count and diagnostic_status(diagnostics, 'load_cell')[0],
                         10.0, 'load_cell diagnostics')
    sim_s = board.stats().sim_s
    _, values = diagnostic_status(diagnostics, 'load_cell')
    return int(values['samples']), sim_s


def test_stream_at_1khz_with_increasing_stamps(ros_graph, board: SimBoard) -> None:
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    board.set_counts(LoadCellCalibration().counts_for_force(FORCE_N))
    config = board.wait_event(lambda e: e.kind == 'ads1220', 10.0, 'the ADS1220 set-up')
    assert config.value == 'config 0e d4 40 00'   # AIN0/AIN1, gain 128, 2000 SPS turbo, ext. ref
    ros_graph.launch('deap_driver', 'load_cell', params={
        'backend': 'serial', 'serial.port': board.load_cell_port, 'diagnostics_period_s': 0.2})
    wrench.wait_count(200, timeout=30.0)
    before = board.stats()
    samples_0, sim_0 = _load_cell_samples_at(diagnostics, board)
    count_0 = len(wrench)
    while board.stats().sim_s < sim_0 + 3.0:                # 3 s of board time
        diagnostics.wait_for(lambda m, n=len(diagnostics): len(m) > n, 10.0, 'diagnostics')
    samples_1, sim_1 = _load_cell_samples_at(diagnostics, board)
    after = board.stats()
    # the rate on the board's own clock: the wrench stamps are the board's t_us (the driver's
    # counts and the harness's clock are read at different moments, up to a diagnostics
    # period apart)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in wrench.snapshot()[0][count_0:]]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    speed = (after.sim_s - before.sim_s) / (after.wall_s - before.wall_s)
    wall_rate = (len(wrench) - count_0) / (after.wall_s - before.wall_s)
    print(f'simavr at {speed:.2f}x real time; the driver took {samples_1 - samples_0} samples '
          f'in about {sim_1 - sim_0:.3f} s of board time; {len(stamps)} wrenches at {rate:.0f} Hz '
          f'of board time; the probe got {wall_rate:.0f} wrench messages per wall second')
    assert rate == pytest.approx(1000.0, rel=0.02)
    _, values = diagnostic_status(diagnostics, 'load_cell')
    # nothing rejected but the partial line at the connection
    assert int(values['rejected']) == int(values.get('rejected_partial_at_connect', 0)) <= 1
    messages = wrench.snapshot()[0][-1000:]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in messages]
    assert len(stamps) >= 500
    assert all(b > a for a, b in zip(stamps, stamps[1:]))           # strictly increasing
    forces = [m.wrench.force.y for m in messages]
    assert max(abs(f - FORCE_N) for f in forces) < 1e-3              # ADS1220 counts -> Eq. 14
    assert after.load_cell_dropped == before.load_cell_dropped     # the driver kept up


def test_enable_and_v_give_the_expected_dac_code(ros_graph, board: SimBoard) -> None:
    hv = _start_both(ros_graph, board)
    probe = ros_graph.probe
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    wrench.wait_count(200, timeout=30.0)
    # the driver's connection sends E 0 / V 0: still disabled
    assert board.wait_event(lambda e: e.kind == 'enable', 10.0, 'enable line').value == '0'
    _, start = _enable_at(ros_graph, board, wrench, 2.0)
    # the driver may send E 1 before its first V (then the DAC still holds 0): search all
    enabled = board.wait_event(lambda e: e.kind == 'enable' and e.value == '1', 5.0,
                               'enable line high')
    dac = board.wait_event(lambda e: e.kind == 'dac' and e.value == str(dac_code(2.0)), 5.0,
                           'DAC at 2 V', after=start)
    assert dac_code(2.0) == 800
    # never a non-zero code before the enable line, never above the command
    codes = [int(e.value) for e in board.events[start:] if e.kind == 'dac']
    assert max(codes) == 800
    assert enabled.sim_s <= dac.sim_s + 1e-3
    count = len(board.events)
    hv.signal(signal.SIGINT)
    assert hv.wait(10.0) == 0
    board.wait_event(lambda e: e.kind == 'enable' and e.value == '0', 5.0, 'disabled', after=count)
    board.wait_event(lambda e: e.kind == 'dac' and e.value == '0', 5.0, 'DAC at 0', after=count)


def test_board_watchdog_fires_when_the_driver_is_killed(ros_graph, board: SimBoard) -> None:
    hv = _start_both(ros_graph, board)
    wrench = ros_graph.probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    wrench.wait_count(200, timeout=30.0)
    pub, _ = _enable_at(ros_graph, board, wrench, 3.0)
    board.wait_event(lambda e: e.kind == 'enable' and e.value == '1', 5.0, 'enabled')
    # keep it commanded for a while, then kill the driver: no E 0, no V 0 can be sent
    pub.publish(Float64(data=3.0))
    killed = board.stats()
    count = len(board.events)
    hv.signal(signal.SIGKILL)
    assert hv.wait(10.0) is not None
    off = board.wait_event(lambda e: e.kind == 'enable' and e.value == '0', 10.0,
                           'the board watchdog', after=count)
    zero = board.wait_event(lambda e: e.kind == 'dac' and e.value == '0', 10.0, 'DAC at 0',
                            after=count)
    delay = off.sim_s - killed.sim_s
    print(f'board watchdog: output off {delay * 1e3:.0f} ms (simulated) after the SIGKILL')
    # the last V came at most one driver period (<= 50 ms) before the kill
    assert 0.5 - 0.06 <= delay <= 0.5 + 0.1
    assert zero.sim_s - off.sim_s < 0.002


def test_fault_line_latches_the_driver(ros_graph, board: SimBoard) -> None:
    _start_both(ros_graph, board)
    probe = ros_graph.probe
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    wrench.wait_count(200, timeout=30.0)
    pub, _ = _enable_at(ros_graph, board, wrench, 1.0)
    # current monitor: 4 V on A1 = 12 V monitor output (3:1) = 1200 uA > the 200 uA limit
    count = len(board.events)
    board.set_adc_mv(1, 4000)
    board.wait_event(lambda e: e.kind == 'enable' and e.value == '0', 5.0, 'OC trip', after=count)
    diagnostics.wait_for(
        lambda _m: diagnostic_status(diagnostics, 'hv_amplifier')[1].get('fault_code') == 'OVER_CURRENT',
        10.0, 'OVER_CURRENT latched')
    board.set_adc_mv(1, 0)
    # the driver stays latched: commands keep coming but it never enables the board again
    latched = len(board.events)
    deadline = time.monotonic() + 1.5
    while time.monotonic() < deadline:
        pub.publish(Float64(data=1.0))
        # paced by waiting for the very thing that must not happen
        reenabled = board.event_within(lambda e: e.kind == 'enable' and e.value == '1', 0.05,
                                       after=latched)
        assert reenabled is None, reenabled
    _, values = diagnostic_status(diagnostics, 'hv_amplifier')
    assert values.get('fault_code') == 'OVER_CURRENT'


#: one bit flipped in the board's F OV line (b'F OV over-voltage*1E\n'), or the F line
#: dropped and one bit flipped in the first monitor line saying "faulted"
#: (b'M 12000.0,0.000 F OV*..\n'): a representative subset of the full sweep
#: (tests/test_firmware_bitflips.py runs every bit against the core on the host)
NOISY_CASES = [
    ('F', 0, 0),      # 'F' -> 'G': not a line of the protocol
    ('F', 3, 1),      # the code 'OV' -> 'OT': the checksum rejects it
    ('F', 17, 0),     # '*' -> '+': no checksum any more, still an F OV line
    ('F', 20, 0),     # the LF -> VT: fused with the next M line, both lost
    ('MF', 0, 2),     # F dropped; 'M' -> 'I': an info line
    ('MF', 16, 0),    # F dropped; the state's 'F' -> 'G'
]


def test_noisy_fault_lines_latch_the_driver_until_its_reset(ros_graph, board: SimBoard) -> None:
    """Over-voltage trips on the board (the host itself checks no HV level, so only the
    board's lines can tell it) while its F line, or its first faulted M line with the F
    line dropped, has one bit flipped: the driver latches BACKEND with the board's code,
    the output is at 0, no E 1 reaches the board until ~/reset, which sends R and then
    E 1, and the bench runs again."""
    _start_both(ros_graph, board)
    probe = ros_graph.probe
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    wrench = probe.subscribe(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
    voltage = probe.subscribe(Float64, '/hv_amplifier/voltage', rosutil.SENSOR_PUB_QOS)
    wrench.wait_count(200, timeout=30.0)
    pub, _ = _enable_at(ros_graph, board, wrench, 1.0)
    for kind, byte, bit in NOISY_CASES:
        count = len(board.events)
        if kind == 'MF':
            board.drop('F')
        board.corrupt(kind, byte, bit)
        board.set_adc_mv(0, 4000)       # HV monitor: 4 V at A0 = 12 V monitor = 12 kV > 10.5 kV
        trip = board.wait_event(lambda e: e.kind == 'board' and e.value.startswith('F OV'),
                                10.0, 'the OV trip', after=count)
        board.wait_event(lambda e: e.kind == 'corrupted', 5.0, 'the corruption', after=count)
        diagnostics.wait_for(
            lambda _m: diagnostic_status(diagnostics, 'hv_amplifier')[1].get(
                'fault_code', 'NONE') != 'NONE', 10.0, f'the driver latched ({kind} {byte} {bit})')
        _, values = diagnostic_status(diagnostics, 'hv_amplifier')
        assert values['fault_code'] == 'BACKEND' and 'OV' in values['fault_reason'], \
            ((kind, byte, bit), values)
        # commands keep coming, the board stays at 0 and no E 1 reaches it
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            pub.publish(Float64(data=1.0))
            time.sleep(0.05)            # the controller's rate (20 Hz), not a synchronisation
        after = board.events[board.events.index(trip):]
        assert not [e for e in after if e.kind == 'host' and e.value.split('*')[0] == 'E 1'], \
            (kind, byte, bit)
        assert not [e for e in after if e.kind == 'enable' and e.value == '1']
        assert [e.value for e in after if e.kind == 'dac'][-1:] in ([], ['0'])
        # the HV falls back, then ~/reset: R first, then E 1; the board follows the commands
        # (the board reads its monitors every 10 ms: an E 1 before its next reading would
        # trip on the last one again, so the reset waits for a reading of the fallen HV)
        seen = len(voltage)
        board.set_adc_mv(0, 0)
        voltage.wait_for(lambda m: any(v.data < 100.0 for v in m[seen:]), 10.0,
                         'the monitored HV back at 0')
        reset_at = len(board.events)
        reply = probe.call(Trigger, '/hv_amplifier/reset', Trigger.Request())
        assert reply.success, reply.message
        sent = board.wait_event(lambda e: e.kind == 'host' and e.value.split('*')[0] == 'E 1',
                                10.0, 'E 1 after the reset', after=reset_at)
        host = [e.value.split('*')[0] for e in board.events[reset_at:board.events.index(sent)]
                if e.kind == 'host']
        assert [line for line in host if not line.startswith('V ')] == ['R'], host
        deadline = time.monotonic() + 20.0
        while board.event_within(lambda e: e.kind == 'dac' and e.value == str(dac_code(1.0)),
                                 0.05, after=reset_at) is None:
            pub.publish(Float64(data=1.0))
            assert time.monotonic() < deadline, (
                (kind, byte, bit), diagnostic_status(diagnostics, 'hv_amplifier')[1],
                board.events[-10:])
        _, values = diagnostic_status(diagnostics, 'hv_amplifier')
        assert values.get('fault_code') == 'NONE', values
    print(f'{len(NOISY_CASES)} noisy OV trips: each latched BACKEND with the board\'s code, '
          'no E 1 until the reset, R before the E 1')
