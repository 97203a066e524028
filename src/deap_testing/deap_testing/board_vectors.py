"""The shared test vectors of the acquisition board (firmware/tests/vectors.json)
and two backends that run them: the firmware core through its host test shell,
and the Python fake board over a pty.

Used by tests/test_firmware_core.py; the firmware build is
``make -C firmware`` (tests/firmware_build.py).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from deap_driver.fake_board import FakeAmplifier
from deap_driver.protocol import (
    EnableCommand,
    MonitorLine,
    Rejected,
    ResetCommand,
    VoltageCommand,
    parse_amplifier_line,
)

from .repo import REPO as ROOT

FIRMWARE = ROOT / 'firmware'
VECTORS_PATH = FIRMWARE / 'tests' / 'vectors.json'


def load_vectors() -> dict[str, Any]:
    return json.loads(VECTORS_PATH.read_text())


def to_bytes(text: str) -> bytes:
    """Vector strings are byte strings: one character (U+0000-U+00FF) per byte."""
    return text.encode('latin-1')


def outcome(parsed: VoltageCommand | EnableCommand | ResetCommand | Rejected) -> str:
    """A parse result in the vectors' notation: ``V 100``, ``E 1``, ``R``, ``reject:malformed``."""
    if isinstance(parsed, Rejected):
        return f'reject:{parsed.reason.value}'
    if isinstance(parsed, ResetCommand):
        return 'R'
    if isinstance(parsed, VoltageCommand):
        return f'V {parsed.millivolts}'
    return f'E {int(parsed.enabled)}'


def monitor_state(line: bytes) -> str:
    """The board state an ``M`` line says, as written: ``E``, ``D`` or ``F <CODE>``."""
    parsed = parse_amplifier_line(line)
    assert isinstance(parsed, MonitorLine), (line, parsed)
    return parsed.state.wire().decode('ascii')


class CoreShell:
    """The firmware core (board.c and below) behind firmware/tests/core_shell.c."""

    def __init__(self, binary: Path) -> None:
        self._proc = subprocess.Popen([str(binary)], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, bufsize=0)
        self._out = b''
        self.faults: list[str] = []
        self.amp_lines: list[bytes] = []
        self.monitor = ''               # the state of the last M line: E, D or F <CODE>
        self._hv_dv = 0
        self._current_na = 0

    def call(self, command: str, timeout_s: float = 10.0) -> list[bytes]:
        """Run one shell command; return its output lines (without the final ``ok``)."""
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(command.encode('ascii') + b'\n')
        self._proc.stdin.flush()
        lines: list[bytes] = []
        deadline = time.monotonic() + timeout_s
        fd = self._proc.stdout.fileno()
        while True:
            while b'\n' not in self._out:
                left = deadline - time.monotonic()
                if left <= 0:                                # a hung shell fails the test
                    self._proc.kill()
                    raise AssertionError(f'core shell hung during {command!r}')
                ready, _, _ = select.select([fd], [], [], left)
                if ready:
                    chunk = os.read(fd, 1 << 16)
                    assert chunk, f'core shell died during {command!r}'
                    self._out += chunk
            line, _, self._out = self._out.partition(b'\n')
            if line == b'ok':
                return lines
            assert not line.startswith(b'error'), line
            lines.append(line)

    def parse(self, data: bytes) -> list[tuple[str, str]]:
        """Framer + parser on ``data``: per line (outcome, outcome with checksums required)."""
        out = []
        for line in self.call(f'parse {data.hex()}'):
            text = line.decode('ascii')
            first, _, required = text.partition(' | ')
            kind, _, rest = first.partition(' ')
            result = rest if kind == 'cmd' else f'reject:{rest}'
            out.append((result, result if required == 'ok' else f'reject:{required}'))
        return out

    # ---- the sequence backend interface
    def send(self, line: bytes) -> None:
        data = line + b'\n'
        self.call(f'feed {data.hex()}')

    def wait_ms(self, ms: int) -> None:
        self.call(f'advance {ms}')

    def set_current_ua(self, ua: float) -> None:
        self._current_na = round(ua * 1000)
        self.call(f'monitor {self._hv_dv} {self._current_na}')

    def set_hv_v(self, volts: float) -> None:
        self._hv_dv = round(volts * 10)
        self.call(f'monitor {self._hv_dv} {self._current_na}')

    def state(self) -> dict[str, Any]:
        (line,) = self.call('state')
        fields = dict(item.split('=') for item in line.decode('ascii').split()[1:])
        for amp_line in self.call('amp'):
            self.amp_lines.append(amp_line)
            if amp_line.startswith(b'F '):
                self.faults.append(amp_line[2:].split(b' ')[0].split(b'*')[0].decode('ascii'))
            elif amp_line.startswith(b'M '):
                self.monitor = monitor_state(amp_line)
        fault = fields['fault']
        return {'enabled': fields['enabled'] == '1', 'output_mv': int(fields['output_mv']),
                'dac': int(fields['dac']), 'faults': list(self.faults),
                'fault': '' if fault == '-' else fault, 'monitor': self.monitor}

    def check(self, expected: dict[str, Any]) -> dict[str, Any]:
        state = self.state()
        assert {k: state[k] for k in expected} == expected, state
        return state

    def close(self) -> None:
        if self._proc.stdin:
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        if self._proc.stdout:
            self._proc.stdout.close()


class FakeBoardBackend:
    """The fake board's amplifier link, driven over its pty as the host would."""

    #: the fake checks its watchdog and monitors at its monitor rate (100 Hz), in
    #: real time: a state is allowed this long to appear
    GRACE_S = 0.1

    def __init__(self) -> None:
        self.board = FakeAmplifier(None, monitor_rate_hz=100.0)
        self._fd = os.open(self.board.port.path, os.O_RDWR | os.O_NOCTTY)
        self._stop = threading.Event()
        # drain the board's M lines so its writes never fill the pty
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.05)
            if ready:
                try:
                    os.read(self._fd, 4096)
                except OSError:
                    return

    def send(self, line: bytes) -> None:
        count = len(self.board.log)
        os.write(self._fd, line + b'\n')
        assert self.board.wait_for(lambda: len(self.board.log) > count, 2.0), \
            f'the fake board never took {line!r}'

    def wait_ms(self, ms: int) -> None:
        # board time has to pass (the watchdog is the point); the fake runs in real time
        self._stop.wait(ms / 1000.0)

    def set_current_ua(self, ua: float) -> None:
        self.board.model.extra_current_a = ua * 1e-6

    def set_hv_v(self, volts: float) -> None:
        # added to Eq. 12 of the output while enabled: above the trip whatever the output
        self.board.model.extra_hv_v = volts

    def state(self) -> dict[str, Any]:
        with self.board._cond:
            st = self.board.state
            lines = [line for line in self.board.lines_sent if line.startswith(b'M ')]
            return {'enabled': st.enabled, 'output_mv': st.millivolts if st.enabled else 0,
                    'faults': list(self.board.faults_sent), 'fault': st.fault,
                    'monitor': monitor_state(lines[-1].rstrip(b'\n')) if lines else ''}

    def check(self, expected: dict[str, Any]) -> dict[str, Any]:
        expected = {k: v for k, v in expected.items() if k != 'dac'}   # no DAC in the fake

        def holds() -> bool:
            state = self.state()
            return {k: state[k] for k in expected} == expected

        self.board.wait_for(holds, self.GRACE_S)
        state = self.state()
        assert {k: state[k] for k in expected} == expected, state
        return state

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=1.0)
        os.close(self._fd)
        self.board.close()


def run_sequence(backend: CoreShell | FakeBoardBackend, steps: list[list[Any]]) -> int:
    """Play one sequence; returns the number of expectations checked."""
    actions: dict[str, Callable[[Any], Any]] = {
        'send': lambda arg: backend.send(to_bytes(arg)),
        'wait_ms': backend.wait_ms,
        'current_ua': backend.set_current_ua,
        'hv_v': backend.set_hv_v,
        'expect': backend.check,
    }
    checked = 0
    for kind, arg in steps:
        actions[kind](arg)
        checked += kind == 'expect'
    return checked
