"""The serial HV-amplifier backend against the fake board on a real pseudo-terminal.

No mocks: bytes go through a pty. Tests wait on conditions (the fake board's
command log, the backend's reader), never on bare sleeps.
"""

import math
import time

import pytest

from deap_driver.backends import BackendError
from deap_driver.backends.serial_amplifier import SerialAmplifier, SerialAmplifierSettings
from deap_driver.fake_board import FakeAmplifier
from deap_driver.hv_safety import FaultCode, HvSafety, HvSafetySettings
from deap_driver.protocol import (
    STATE_GRACE_S,
    EnableCommand,
    Rejected,
    ResetCommand,
    VoltageCommand,
)

#: the fake board's threads share this process: no full collection may stop them (conftest)
pytestmark = pytest.mark.usefixtures('frozen_heap')

TIMEOUT_S = 5.0
SAFE = [EnableCommand(False), VoltageCommand(0)]


@pytest.fixture
def board(tmp_path):
    fake = FakeAmplifier(str(tmp_path / 'hv_amplifier'), monitor_rate_hz=200.0)
    yield fake
    fake.close()


def open_backend(board, **kwargs):
    kwargs.setdefault('reconnect_interval_s', 0.02)
    return SerialAmplifier(SerialAmplifierSettings(port=board.port.host_path, **kwargs))


@pytest.fixture
def backend(board):
    amp = open_backend(board)
    yield amp
    amp.close()


def wait_log(board, n, backend=None):
    """Wait until the board has received ``n`` commands; on a timeout say how many it has,
    and (given the backend) what the link counted: a failed write or a reconnection shows."""
    assert board.wait_for(lambda: len(board.log) >= n, TIMEOUT_S), (
        f'{len(board.log)} of {n} commands received; last {board.commands()[-5:]}'
        + (f'; backend {backend.stats()}' if backend is not None else ''))


def is_energising(cmd):
    return (isinstance(cmd, VoltageCommand) and cmd.millivolts > 0) or cmd == EnableCommand(True)


def test_connect_sends_safe_state_and_nothing_else(board, backend):
    wait_log(board, 2)
    assert board.commands() == SAFE
    # Let the board's monitor lines flow for a while: the backend stays silent.
    assert backend.wait_until(lambda: backend.stats()['monitor_lines'] >= 5, TIMEOUT_S)
    assert board.commands() == SAFE
    monitor = backend.read_monitor()
    assert monitor.hv_v == 0.0 and monitor.current_a == 0.0 and not monitor.over_current
    assert not backend.enabled


def test_commands_reach_the_board_and_the_monitor_reports_eq12(board, backend):
    wait_log(board, 2)
    assert backend.write(2.5)
    assert backend.set_enabled(True)
    wait_log(board, 4)
    assert board.commands()[2:] == [VoltageCommand(2500), EnableCommand(True)]
    # Eq. 12: 1071 * 2.5 V + 210 V = 2887.5 V (reached at the board's slew limit, in 25 ms);
    # 1 GOhm leakage: 2.8875 uA.
    assert board.wait_for(lambda: board.state.millivolts == 2500, TIMEOUT_S), board.state
    assert board.state.hv_v == pytest.approx(2887.5)
    assert backend.wait_until(
        lambda: (m := backend.read_monitor()) is not None and m.hv_v == 2887.5, TIMEOUT_S)
    assert backend.read_monitor().current_a == pytest.approx(2.8875e-6, abs=1e-9)
    assert backend.last_v_sig_v == 2.5 and backend.enabled


def test_invalid_write_sends_safe_state_and_raises(board, backend):
    wait_log(board, 2)
    backend.write(3.0)
    backend.set_enabled(True)
    wait_log(board, 4)
    for bad in (math.nan, -0.5, 10.5, math.inf):
        n = len(board.log)
        with pytest.raises(ValueError, match='v_sig_v'):
            backend.write(bad)
        wait_log(board, n + 2)
        assert board.commands()[-2:] == SAFE
    assert not board.state.enabled and board.state.millivolts == 0


def test_close_sends_disable_then_zero(board):
    amp = open_backend(board)
    wait_log(board, 2)
    amp.write(4.0)
    amp.set_enabled(True)
    amp.close()
    amp.close()                                     # idempotent: no more lines
    wait_log(board, 6)
    assert board.commands()[-2:] == SAFE and len(board.log) == 6
    assert not board.state.enabled and board.state.hv_v == 0.0


def test_board_over_current_fault_reaches_backend_and_safety(board, backend):
    wait_log(board, 2)
    backend.write(2.0)
    backend.set_enabled(True)
    wait_log(board, 4)
    board.inject_fault('OC', '900 uA')
    assert backend.wait_until(lambda: backend.stats()['faults'] >= 1, TIMEOUT_S)
    faults = backend.take_faults()
    assert [(f.code, f.text, f.over_current) for f in faults] == [('OC', '900 uA', True)]
    assert backend.take_faults() == []
    assert not backend.enabled                     # the board disabled itself
    # The flag in the monitor waits for a monitor line and is reported once.
    assert backend.wait_until(lambda: backend.stats()['monitor_lines'] >= 1, TIMEOUT_S)
    assert backend.read_monitor().over_current is True
    assert backend.read_monitor().over_current is False    # reported once
    safety = HvSafety(HvSafetySettings(slew_rate_v_per_s=10.0, v_kv_max_v=7000.0), now_s=0.0)
    safety.force_sample(1.0, 0.0)
    safety.arm(0.0)
    fault = safety.board_fault(faults[0].code, faults[0].text, 0.01)
    assert fault.code is FaultCode.OVER_CURRENT and safety.output_v == 0.0


def test_board_current_above_its_limit_trips_it(board, backend):
    wait_log(board, 2)
    board.model.extra_current_a = 2.0e-3           # above the fake board's 200 uA limit
    backend.write(1.0)
    backend.set_enabled(True)
    assert backend.wait_until(lambda: backend.stats()['faults'] >= 1, TIMEOUT_S)
    assert backend.take_faults()[0].code == 'OC'


def test_board_watchdog_fault_when_host_stops_sending(tmp_path):
    fake = FakeAmplifier(str(tmp_path / 'amp'), monitor_rate_hz=200.0, watchdog_s=0.05)
    amp = open_backend(fake)
    try:
        wait_log(fake, 2)
        amp.write(1.0)
        amp.set_enabled(True)
        assert amp.wait_until(lambda: amp.stats()['faults'] >= 1, TIMEOUT_S)
        assert amp.take_faults()[0].code == 'WD'
        assert not fake.state.enabled
    finally:
        amp.close()
        fake.close()


def test_garbage_from_board_is_counted_not_fatal(board, backend):
    wait_log(board, 2)
    board.port.write(b'\xff\xfe\nM 1,2,3\nM 5000.0,1.0 D\n' + b'Z' * 200 + b'\n')
    assert backend.wait_until(lambda: backend.stats()['rejected'] >= 3, TIMEOUT_S)
    stats = backend.stats()
    assert stats['rejected_non_ascii'] == 1 and stats['rejected_malformed'] == 1
    assert stats['rejected_too_long'] == 1
    assert backend.connected


def test_unplug_then_replug_never_re_energises(board, backend):
    wait_log(board, 2)
    backend.write(3.0)
    backend.set_enabled(True)
    wait_log(board, 4)
    board.port.unplug()
    assert backend.wait_until(lambda: not backend.connected, TIMEOUT_S)
    assert not backend.enabled
    assert backend.write(3.0) is False             # nothing to write to; counted
    assert backend.stats()['write_failures'] >= 1
    n = len(board.log)
    board.port.replug()
    assert backend.wait_until(lambda: backend.connected, TIMEOUT_S)
    wait_log(board, n + 2)
    assert board.commands()[n:] == SAFE            # first thing on the new link
    assert backend.wait_until(lambda: backend.stats()['monitor_lines'] >= 10, TIMEOUT_S)
    assert not any(is_energising(c) for c in board.commands()[n:])
    assert backend.stats()['connects'] == 2
    # the driver still has it enabled: the board's disabled state is reported (BACKEND)
    assert backend.wait_until(lambda: backend.stats()['state_mismatches'] >= 1, TIMEOUT_S)
    assert any('disabled while the host has it enabled' in r
               for r in backend.take_state_mismatches())


def test_checksummed_link(tmp_path):
    fake = FakeAmplifier(str(tmp_path / 'amp'), with_checksum=True)
    amp = open_backend(fake, use_checksum=True)
    try:
        wait_log(fake, 2)
        amp.write(1.5)
        wait_log(fake, 3)
        assert fake.commands() == SAFE + [VoltageCommand(1500)]
        assert not any(isinstance(c, Rejected) for c in fake.commands())
        assert amp.wait_until(lambda: amp.read_monitor() is not None, TIMEOUT_S)
        assert amp.stats()['rejected'] == 0
    finally:
        amp.close()
        fake.close()


def test_missing_port_fails_at_start(tmp_path):
    with pytest.raises(BackendError, match='cannot open'):
        SerialAmplifier(SerialAmplifierSettings(port=str(tmp_path / 'none')))


def test_safety_core_drives_the_board_and_zeroes_it_on_timeout(board, backend):
    """A node-like loop on a simulated clock: the wire sees the ramp, then V 0 / E 0."""
    wait_log(board, 2)
    safety = HvSafety(HvSafetySettings(slew_rate_v_per_s=10.0, v_kv_max_v=7000.0), now_s=0.0)
    safety.force_sample(1.0, 0.0)
    assert safety.arm(0.0)[0]
    sent = []
    t = 0.0
    for k in range(1, 200):                        # 10 ms ticks
        t = k * 0.01
        safety.force_sample(1.0, t)
        if t <= 0.5:
            safety.command(4.0, t)                 # the controller stops at 0.5 s
        out = safety.update(t)
        if safety.amplifier_enabled != backend.enabled:
            backend.set_enabled(safety.amplifier_enabled)
        backend.write(out)
        sent.append(out)
        if safety.fault is not None:
            break
    assert safety.fault.code is FaultCode.COMMAND_TIMEOUT
    assert safety.fault_time_s == pytest.approx(1.01)       # 0.5 s + 0.5 s timeout + 1 tick
    assert max(sent) == pytest.approx(4.0)
    assert sent[-1] == 0.0 and not backend.enabled
    wait_log(board, 2 + 1 + len(sent) + 1, backend)
    cmds = board.commands()
    assert cmds[2] == EnableCommand(True)
    volts = [c.millivolts for c in cmds if isinstance(c, VoltageCommand)][1:]
    assert volts[:4] == [100, 200, 300, 400]                 # 10 V/s * 10 ms steps
    assert cmds[-2:] == [EnableCommand(False), VoltageCommand(0)]
    assert board.state.hv_v == 0.0


def test_close_is_prompt(board):
    amp = open_backend(board)
    t0 = time.monotonic()
    amp.close()
    assert time.monotonic() - t0 < 1.0


# ------------------------------------------------------------ the board's state and its latch

def test_reset_board_sends_r_and_the_fake_board_clears_its_latch(board, backend):
    wait_log(board, 2)
    backend.write(1.0)
    backend.set_enabled(True)
    wait_log(board, 4)
    board.inject_fault('OV', 'test')
    assert backend.wait_until(lambda: backend.stats()['faults'] >= 1, TIMEOUT_S)
    backend.set_enabled(False)
    backend.set_enabled(True)                      # refused: the board says its fault again
    assert backend.wait_until(lambda: backend.stats()['faults'] >= 2, TIMEOUT_S)
    assert [f.code for f in backend.take_faults()] == ['OV', 'OV']
    assert board.state.fault == 'OV' and not board.state.enabled
    n = len(board.log)
    assert backend.reset_board()
    wait_log(board, n + 1)
    assert board.commands()[n] == ResetCommand()
    assert board.wait_for(lambda: board.state.fault == '', TIMEOUT_S)
    assert backend.wait_until(lambda: backend.board_state is not None
                              and not backend.board_state.faulted, TIMEOUT_S)
    assert backend.stats()['resets_sent'] == 1


def test_a_lost_fault_line_is_reported_from_the_monitor_line(board, backend):
    """The board's F line never arrives: its next M line carries the fault and its code."""
    wait_log(board, 2)
    board.line_filter = lambda line: None if line.startswith(b'F ') else line
    backend.write(1.0)
    backend.set_enabled(True)
    wait_log(board, 4)
    board.model.extra_current_a = 1e-3
    assert backend.wait_until(lambda: backend.stats()['faults_from_monitor'] >= 1, TIMEOUT_S)
    assert backend.stats()['faults'] == 0          # no F line came through
    (fault,) = backend.take_faults()
    assert fault.code == 'OC' and 'monitor line' in fault.text and fault.over_current
    assert backend.read_monitor().over_current
    # reported once: the following M lines say the same, nothing more is queued
    count = backend.stats()['monitor_lines']
    assert backend.wait_until(lambda: backend.stats()['monitor_lines'] >= count + 10, TIMEOUT_S)
    assert backend.take_faults() == [] and backend.take_state_mismatches() == []


def test_a_board_enabled_against_the_host_is_disabled_and_reported(board, backend):
    """An E 0 the board read as E 1 (one bit apart): the host finds the board enabled."""
    wait_log(board, 2)
    backend.write(0.5)
    assert backend.wait_until(lambda: backend.stats()['monitor_lines'] >= 3, TIMEOUT_S)
    n = len(board.log)
    board.misread(EnableCommand(True))
    assert board.wait_for(lambda: board.state.enabled, TIMEOUT_S)
    assert backend.wait_until(lambda: backend.stats()['state_mismatches'] >= 1, TIMEOUT_S)
    (reason,) = backend.take_state_mismatches()
    assert 'enabled while the host has it disabled' in reason
    wait_log(board, n + 2)
    assert board.commands()[n:n + 2] == SAFE
    assert board.wait_for(lambda: not board.state.enabled, TIMEOUT_S)


def test_a_board_disabled_against_the_host_is_reported(board, backend):
    """The host enabled the board but the E 1 was lost: the monitor says disabled."""
    wait_log(board, 2)
    backend.write(0.5)
    real_write = backend._link.write
    backend._link.write = lambda data: True if data.startswith(b'E 1') else real_write(data)
    try:
        t0 = time.monotonic()
        assert backend.set_enabled(True)
        assert backend.wait_until(lambda: backend.stats()['state_mismatches'] >= 1, TIMEOUT_S)
        found_s = time.monotonic() - t0
    finally:
        backend._link.write = real_write
    (reason,) = backend.take_state_mismatches()
    assert 'disabled while the host has it enabled' in reason
    assert EnableCommand(True) not in board.commands()
    # not within the grace (lines in flight), then within a monitor period or two (200 Hz)
    assert STATE_GRACE_S <= found_s < STATE_GRACE_S + 0.1, found_s
