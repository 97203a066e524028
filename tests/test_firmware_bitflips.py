"""Every single-bit error of the board's fault lines, and of the monitor lines that carry
its fault state, ends with the host faulted and the output at 0, and no ``E 1`` reaches
the board after its fault until the host is reset.

Two levels:

* the parser and :class:`BoardStateCheck` alone (pure, every bit of every fault line
  and faulted monitor line of each fault code, with and without required checksums);
* the firmware core built for the host (firmware/tests/core_shell.c) on a pty against
  the real :class:`SerialAmplifier` backend, the host's :class:`HvSafety` and its
  :class:`OutputSchedule`, in a closed loop on one simulated clock: the host's side
  is the node's ``_update``/``_apply_output`` without ROS (:class:`HostLoop`). The
  board trips for real (over-current, over-voltage from its monitors, its watchdog
  when the host's ``V`` lines stop reaching it) and the test flips one bit of the
  ``F`` line it sends -- or drops that line and flips one bit of the first faulted
  ``M`` line -- for every bit in turn.
"""

from __future__ import annotations

import os
import select
import tty
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import pytest

from deap_driver.backends.serial_amplifier import SerialAmplifier, SerialAmplifierSettings
from deap_driver.hv_safety import FaultCode, HvSafety
from deap_driver.protocol import (
    ENABLED,
    AmplifierStreamDecoder,
    BoardMode,
    BoardState,
    BoardStateCheck,
    FaultLine,
    MonitorLine,
    OutputSchedule,
    format_monitor_line,
)
from deap_testing.board_vectors import CoreShell
from deap_testing.firmware_build import build_firmware

#: the fault lines of the firmware, as board.c sends them (with their checksums)
FAULTS = ('OC', 'OV', 'WD')


def flip(line: bytes, byte: int, bit: int) -> bytes:
    return line[:byte] + bytes([line[byte] ^ (1 << bit)]) + line[byte + 1:]


def bits(line: bytes) -> Iterator[tuple[int, int]]:
    for byte in range(len(line)):
        for bit in range(8):
            yield byte, bit


@pytest.fixture(scope='module')
def firmware():
    return build_firmware()


def firmware_lines(firmware, code: str) -> tuple[bytes, bytes]:
    """The board's F line of ``code`` and its first faulted M line, from the core itself."""
    shell = CoreShell(firmware.core_shell)
    try:
        shell.send(b'V 1000')
        shell.send(b'E 1')
        shell.call('advance 20')
        if code == 'OC':
            shell.call('monitor 0 300000')
        elif code == 'OV':
            shell.call('monitor 110000 0')
        shell.call('advance 520' if code == 'WD' else 'advance 20')
        lines = [line + b'\n' for line in shell.call('amp')]
    finally:
        shell.close()
    f_line = next(line for line in lines if line.startswith(b'F '))
    m_line = next(line for line in lines if line.startswith(b'M ') and b' F ' in line)
    return f_line, m_line


# ------------------------------------------------------------ the parser level

@pytest.mark.parametrize('require_checksum', [False, True])
@pytest.mark.parametrize('code', FAULTS)
def test_every_bit_of_a_fault_line_on_the_parser(firmware, code: str,
                                                 require_checksum: bool) -> None:
    """A corrupted F line followed by the next two (intact) M lines (a flipped LF fuses
    the F line with the first): the host finds the fault, and no line says anything but
    "faulted"."""
    f_line, m_line = firmware_lines(firmware, code)
    outcomes: Counter[str] = Counter()
    for byte, bit in bits(f_line):
        decoder = AmplifierStreamDecoder(require_checksum=require_checksum)
        check = BoardStateCheck()
        check.enable_sent(True, 0.0)
        found = []
        for item in decoder.feed(flip(f_line, byte, bit) + m_line + m_line):
            if isinstance(item, FaultLine):
                check.fault_line(item.code, 1.0)
                found.append(('F', item.code))
            elif isinstance(item, MonitorLine):
                assert item.state.faulted, (byte, bit, item)
                found += [('M', f.code) for f in check.monitor(item.state, 1.0)
                          if f.kind == 'fault']
        assert found, (byte, bit)
        # a corrupted F line that still parses is a fault (perhaps with a corrupted code);
        # otherwise the monitor line gives the board's own code
        assert found[0][0] == 'F' or found[0] == ('M', code), (byte, bit, found)
        outcomes['kept' if found[0][0] == 'F' else 'from_monitor'] += 1
    print(f'{code} line {f_line!r} ({len(f_line) * 8} single-bit errors, checksum '
          f'{"required" if require_checksum else "optional"}): {dict(outcomes)}')
    assert outcomes['kept'] + outcomes['from_monitor'] == len(f_line) * 8


@pytest.mark.parametrize('code', FAULTS)
def test_every_bit_of_a_faulted_monitor_line_on_the_parser(firmware, code: str) -> None:
    """The F line lost and the first faulted M line corrupted: the next M line reports it;
    no corrupted M line ever parses as another state."""
    _, m_line = firmware_lines(firmware, code)
    for byte, bit in bits(m_line):
        decoder = AmplifierStreamDecoder()
        check = BoardStateCheck()
        findings = []
        for item in decoder.feed(flip(m_line, byte, bit) + m_line + m_line):
            assert not isinstance(item, FaultLine)
            if isinstance(item, MonitorLine):
                assert item.state == BoardState(BoardMode.FAULTED, code), (byte, bit, item)
                findings += check.monitor(item.state, 1.0)
        assert [(f.kind, f.code) for f in findings] == [('fault', code)], (byte, bit)


def test_every_bit_of_an_enabled_monitor_line_keeps_its_state() -> None:
    """With its checksum an M line cannot be corrupted into another valid state (E and D
    are one bit apart, the checksum catches it)."""
    line = format_monitor_line(2887.5, 2.888e-6, ENABLED, with_checksum=True)
    for byte, bit in bits(line):
        for item in AmplifierStreamDecoder().feed(flip(line, byte, bit)):
            assert isinstance(item, MonitorLine) and item.state == ENABLED, (byte, bit, item)


# ------------------------------------------------------------ the firmware core in the loop

@dataclass
class CaseResult:
    code: FaultCode
    reason: str
    latency_ms: int          # board fault to host latch, simulated
    report_ms: int           # board fault to the first valid line saying so (F or faulted M)
    kept_f_line: bool        # the corrupted F line still reached the host as a fault


@dataclass
class CoreLoop:
    """The firmware core on a pty, the host's backend on the other end, one clock."""

    firmware: object
    use_checksum: bool = False
    board_filter: Callable[[bytes], bytes | None] | None = None   # board -> host
    host_filter: Callable[[bytes], bool] | None = None             # False drops host -> board
    now_ms: int = 0
    fault_tick: int | None = None          # the board's first faulted tick (while watching)
    report_ms: int | None = None           # the first valid line saying so reached the host
    watching: bool = False
    host_lines: list[tuple[int, bytes]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.shell = CoreShell(self.firmware.core_shell)
        self.master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(self.master, False)
        self._slave = slave
        self._host_buf = b''
        self._sent = 0
        self._decoder = AmplifierStreamDecoder(require_checksum=self.use_checksum)
        self.backend = SerialAmplifier(
            SerialAmplifierSettings(port=os.ttyname(slave), use_checksum=self.use_checksum),
            clock=lambda: self.now_ms / 1000.0)
        self.safety = HvSafety(now_s=0.0)
        self.schedule = OutputSchedule()
        self.target_v = 0.0
        self._monitor_s = None
        self.pump_host()

    def close(self) -> None:
        self.backend.close()
        self.shell.close()
        os.close(self.master)
        os.close(self._slave)

    # ---- the two directions of the link
    def pump_host(self) -> None:
        """What the host wrote goes to the board at the present tick."""
        while True:
            ready, _, _ = select.select([self.master], [], [], 0)
            if not ready:
                break
            self._host_buf += os.read(self.master, 4096)
        *lines, self._host_buf = self._host_buf.split(b'\n')
        for line in lines:
            self.host_lines.append((self.now_ms, line))
            if self.host_filter is None or self.host_filter(line):
                self.shell.call('feed ' + (line + b'\n').hex())

    def run_board(self, ms: int) -> None:
        """The board runs ms; what it sent reaches the host's reader. The first tick at
        which the board held a fault is kept in :attr:`fault_tick`."""
        if self.watching and self.fault_tick is None:
            for line in self.shell.call(f'trace {ms}'):
                fields = line.split()
                if fields[5] != b'-':
                    self.fault_tick = int(fields[1])
                    break
        else:
            self.shell.call(f'advance {ms}')
        self.now_ms += ms
        data = b''
        for line in self.shell.call('amp'):
            line += b'\n'
            if self.board_filter is not None:
                line = self.board_filter(line)
            data += line or b''
        if self.watching and self.report_ms is None:
            for item in self._decoder.feed(data):
                if isinstance(item, FaultLine) or (isinstance(item, MonitorLine)
                                                   and item.state.faulted):
                    self.report_ms = self.now_ms
                    break
        if data:
            os.write(self.master, data)
            self._sent += len(data)
            link = self.backend._link
            assert self.backend.wait_until(lambda: link.bytes_in >= self._sent, 5.0)

    def board_state(self) -> dict:
        (line,) = self.shell.call('state')
        fields = dict(item.split(b'=') for item in line.split()[1:])
        return {'enabled': fields[b'enabled'] == b'1', 'output_mv': int(fields[b'output_mv']),
                'dac': int(fields[b'dac']), 'fault': fields[b'fault'].decode().strip('-')}

    # ---- the host: the node's _update and _apply_output, without ROS
    def host_update(self, force: bool = False) -> None:
        now = self.now_ms / 1000.0
        s, backend = self.safety, self.backend
        s.force_sample(1.0, now)
        s.command(self.target_v, now)
        monitor = backend.read_monitor()
        if monitor is not None and monitor.stamp_s != self._monitor_s:
            self._monitor_s = monitor.stamp_s
            s.monitor(now, current_a=monitor.current_a, over_current=monitor.over_current,
                      hv_v=monitor.hv_v)
        for fault in backend.take_faults():
            s.board_fault(fault.code, fault.text, now)
        for reason in backend.take_state_mismatches():
            s.raise_fault(FaultCode.BACKEND, f'amplifier board state: {reason}', now)
        s.update(now)
        for kind, arg in self.schedule.due(s.output_v, s.amplifier_enabled,
                                           faulted=s.fault is not None,
                                           fault_count=s.fault_count, now_s=now, force=force):
            if kind == 'V':
                backend.write(arg)
            elif kind == 'E':
                backend.set_enabled(arg)
            else:
                backend.reset_board()
        self.pump_host()

    def run(self, ms: int, period_ms: int = 5) -> None:
        for _ in range(ms // period_ms):
            self.run_board(period_ms)
            self.host_update()

    def arm_at(self, v_sig_v: float) -> None:
        self.safety.force_sample(1.0, self.now_ms / 1000.0)
        ok, why = self.safety.arm(self.now_ms / 1000.0)
        assert ok, why
        self.target_v = v_sig_v
        self.host_update(force=True)
        self.run(150)
        state = self.board_state()
        assert state['enabled'] and state['output_mv'] == round(v_sig_v * 1000), state

    def reset(self) -> None:
        """``/hv_amplifier/reset``: the safety core's reset, then a forced write (R, V, E 1)."""
        ok, _ = self.safety.reset(self.now_ms / 1000.0)
        assert ok
        self.host_update(force=True)


@pytest.fixture
def loop_factory(firmware):
    loops = []

    def make(**kwargs) -> CoreLoop:
        loops.append(CoreLoop(firmware, **kwargs))
        return loops[-1]
    yield make
    for loop in loops:
        loop.close()


def _trip(loop: CoreLoop, code: str) -> None:
    if code == 'OC':
        loop.shell.call('monitor 0 300000')
    elif code == 'OV':
        loop.shell.call('monitor 110000 0')
    else:                                    # the host's V lines stop reaching the board
        loop.host_filter = lambda line: not line.startswith(b'V')


def _clear(loop: CoreLoop) -> None:
    loop.shell.call('monitor 0 0')
    loop.host_filter = None


def _sweep(loop: CoreLoop, code: str, target: bytes, cases: list[tuple[int, int]]) -> list:
    """One fault per case, one bit flipped: ``target`` ``F`` (the fault line) or ``MF`` (the
    fault line dropped, the first faulted monitor line flipped)."""
    results = []
    loop.arm_at(1.0)
    for byte, bit in cases:
        pending = {'F': True, 'MF': target == b'MF'}
        kept = []

        def board_filter(line: bytes) -> bytes | None:
            if pending['F'] and line.startswith(b'F '):
                pending['F'] = False
                if target == b'MF':
                    return None
                line = flip(line, byte, bit) if byte < len(line) else line
                kept.extend(i for i in AmplifierStreamDecoder(
                    require_checksum=loop.use_checksum).feed(line) if isinstance(i, FaultLine))
                return line
            if pending['MF'] and line.startswith(b'M ') and b' F ' in line:
                pending['MF'] = False
                return flip(line, byte, bit) if byte < len(line) else line
            return line

        loop.board_filter = board_filter
        start = len(loop.host_lines)
        _trip(loop, code)
        if code == 'WD':                     # 500 ms without V: the host updates every 25 ms
            loop.run(450, period_ms=25)
        loop.fault_tick = loop.report_ms = None
        loop.watching = True
        loop.run(100 + (100 if code == 'WD' else 0))
        loop.watching = False
        fault_ms = loop.fault_tick
        assert fault_ms is not None, (code, byte, bit, loop.board_state())
        board = loop.board_state()
        fault = loop.safety.fault
        assert board['fault'] == code and board['output_mv'] == 0 and not board['enabled'] \
            and board['dac'] == 0, (code, byte, bit, board)
        assert fault is not None, (code, byte, bit, loop.backend.stats())
        assert loop.safety.output_v == 0.0 and not loop.safety.amplifier_enabled
        after = [line for _, line in loop.host_lines[start:]]
        assert not any(line.split(b'*')[0] == b'E 1' for line in after), (code, byte, bit, after)
        latch_ms = round(fault.time_s * 1000)
        # latched by the host update that took the first valid line saying "faulted"
        assert latch_ms == loop.report_ms, (code, byte, bit, latch_ms, loop.report_ms)
        results.append(CaseResult(fault.code, fault.reason, latch_ms - fault_ms,
                                  loop.report_ms - fault_ms, bool(kept)))
        # /hv_amplifier/reset: the board is reset and re-enabled, and stays healthy
        _clear(loop)
        loop.board_filter = None
        loop.run(20)                         # the board's monitors read the cleared values
        start = len(loop.host_lines)
        loop.reset()
        loop.run(100)
        sent = [line.split(b'*')[0] for _, line in loop.host_lines[start:]]
        assert sent[:3] == [b'R', b'V 0', b'E 1'], sent[:5]
        assert loop.safety.fault is None, loop.safety.fault
        state = loop.board_state()
        assert state['enabled'] and state['fault'] == '' and state['output_mv'] == 1000, state
    return results


def _report(label: str, results: list[CaseResult]) -> None:
    latencies = [r.latency_ms for r in results]
    kept = sum(r.kept_f_line for r in results)
    codes = Counter(r.code.name for r in results)
    print(f'{label}: {len(results)} cases, all faulted at 0 V; the corrupted F line still '
          f'read as a fault in {kept}; latched as {dict(codes)}, each by the host update '
          f'that took the first valid line saying so; board fault to host latch '
          f'{min(latencies)}-{max(latencies)} ms (simulated; the board sends its lines to '
          f'the host every 5 ms here)')


@pytest.mark.parametrize('code', FAULTS)
def test_every_bit_of_the_fault_line_in_the_loop(loop_factory, firmware, code: str) -> None:
    f_line, _ = firmware_lines(firmware, code)
    loop = loop_factory()
    results = _sweep(loop, code, b'F', list(bits(f_line)))
    _report(f'F {code}, checksum optional', results)
    # the next monitor line (10 ms period) reports a fault whose F line was lost, the one
    # after it when a flipped LF fused the two; plus the 5 ms delivery steps of this loop
    assert max(r.latency_ms for r in results) <= 2 * 10 + 5
    if code != 'OC':     # OC is also the host's own current check on the same M line
        assert {r.code for r in results} == {FaultCode.BACKEND}
        assert all(code in r.reason for r in results)


def test_every_bit_of_the_oc_line_with_checksums_required(loop_factory, firmware) -> None:
    f_line, _ = firmware_lines(firmware, 'OC')
    loop = loop_factory(use_checksum=True)
    results = _sweep(loop, 'OC', b'F', list(bits(f_line)))
    _report('F OC, checksum required', results)
    assert max(r.latency_ms for r in results) <= 2 * 10 + 5


@pytest.mark.parametrize('code', FAULTS)
def test_every_bit_of_the_faulted_monitor_line_in_the_loop(loop_factory, firmware,
                                                           code: str) -> None:
    _, m_line = firmware_lines(firmware, code)
    loop = loop_factory()
    results = _sweep(loop, code, b'MF', list(bits(m_line)))
    _report(f'F {code} lost, M line flipped', results)
    # the second faulted M line reports it (the third when a flipped LF fused the first
    # two); plus the 5 ms delivery steps of this loop
    assert max(r.latency_ms for r in results) <= 3 * 10 + 5


def test_a_corrupted_e0_read_as_e1_is_disabled_by_the_host(loop_factory) -> None:
    """E 0 and E 1 are one bit apart: a disarm whose E 0 the board read as E 1 leaves it
    enabled; its monitor lines say so, the host latches BACKEND and sends E 0 again."""
    loop = loop_factory()
    loop.arm_at(1.0)
    corrupted = []

    def host_filter(line: bytes) -> bool:
        if line == b'E 0' and not corrupted:
            corrupted.append(loop.now_ms)
            loop.shell.call('feed ' + b'E 1\n'.hex())
            return False
        return True

    loop.host_filter = host_filter
    loop.safety.disarm(loop.now_ms / 1000.0)
    loop.target_v = 0.0
    loop.run(100)                          # the ramp to 0 (20 V/s from 1 V: 50 ms), then E 0
    assert corrupted
    loop.run(200)
    fault = loop.safety.fault
    assert fault is not None and fault.code is FaultCode.BACKEND, fault
    assert 'enabled while the host has it disabled' in fault.reason
    state = loop.board_state()
    assert not state['enabled'] and state['output_mv'] == 0, state
    latency = round(fault.time_s * 1000) - corrupted[0]
    print(f'board enabled by a corrupted E 0: host latched BACKEND {latency} ms later')
    assert latency <= 100 + 10 + 5          # the grace after the E 0, one monitor period, one update
