"""The real firmware image running in simavr (firmware/sim/deap_sim.c), as a test fixture.

:class:`SimBoard` starts the harness, which puts the simulated board's two
UARTs on ptys behind stable symlinks (``load_cell`` and ``hv_amplifier`` in
a folder), and reads the harness's event lines (DAC codes, enable line,
ADS1220 configuration, the host's lines and the board's fault lines on the
amplifier link, corruptions) with their simulated time. :meth:`SimBoard.corrupt`
and :meth:`SimBoard.drop` make the amplifier link noisy for one line.
"""

from __future__ import annotations

import re
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from deap_bench.hil_plant import DAC_CODES, DAC_FULL_SCALE_MV  # noqa: F401  (tests import it from here)


def dac_code(v_sig_v: float) -> int:
    """The 12-bit MCP4921 code the firmware writes for V_sig [V]."""
    return round(v_sig_v * 1000 * DAC_CODES / DAC_FULL_SCALE_MV)


_EVENT_RE = re.compile(r't=(\d+) (\S+) (.*)')


@dataclass(frozen=True)
class SimEvent:
    sim_s: float      # simulated time of the event [s]
    wall_s: float     # time.monotonic() when the test read it
    kind: str         # 'dac', 'enable', 'ads1220', 'host', 'board', 'corrupted', 'dropped'
    value: str


@dataclass(frozen=True)
class SimStats:
    sim_s: float
    wall_s: float
    speed: float      # simulated seconds per wall second
    load_cell_bytes: int
    amplifier_bytes: int
    load_cell_dropped: int    # bytes the pty could not take (nobody reading)
    amplifier_dropped: int


class SimBoard:
    def __init__(self, sim: Path, elf: Path, link_dir: Path, speed: float = 1.0) -> None:
        link_dir.mkdir(parents=True, exist_ok=True)
        self.load_cell_port = str(link_dir / 'load_cell')
        self.amplifier_port = str(link_dir / 'hv_amplifier')
        self._proc = subprocess.Popen(
            [str(sim), str(elf), self.load_cell_port, self.amplifier_port, str(speed)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1)
        self._cond = threading.Condition()
        self.events: list[SimEvent] = []
        self._stats: list[SimStats] = []
        self._ready = False
        self.output: list[str] = []
        self._reader = threading.Thread(target=self._read, name='sim-board', daemon=True)
        self._reader.start()
        with self._cond:
            assert self._cond.wait_for(lambda: self._ready or self._proc.poll() is not None,
                                       10.0), 'the simavr harness did not start'
        assert self._ready, ''.join(self.output)

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            now = time.monotonic()
            with self._cond:
                self.output.append(line)
                if line.startswith('ready '):
                    self._ready = True
                elif line.startswith('stats '):
                    f = dict(item.split('=') for item in line.split()[1:])
                    self._stats.append(SimStats(
                        float(f['sim_s']), float(f['wall_s']), float(f['speed']),
                        int(f['lc_bytes']), int(f['amp_bytes']), int(f['lc_dropped']),
                        int(f['amp_dropped'])))
                else:
                    m = _EVENT_RE.match(line)
                    if m:
                        self.events.append(SimEvent(int(m.group(1)) * 1e-6, now, m.group(2),
                                                    m.group(3).strip()))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def _send(self, command: str) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.write(command + '\n')
        self._proc.stdin.flush()

    def set_counts(self, counts: int) -> None:
        """What the emulated ADS1220 converts from now on."""
        self._send(f'counts {counts}')

    def set_adc_mv(self, channel: int, millivolts: int) -> None:
        """The voltage on an MCU ADC pin (A0 HV monitor, A1 current monitor)."""
        self._send(f'adc {channel} {millivolts}')

    def corrupt(self, kind: str, byte: int, bit: int) -> None:
        """Flip ``bit`` of ``byte`` of the next fault line (``F``) or the next monitor line
        saying "faulted" (``MF``) the board sends on the amplifier link."""
        self._send(f'corrupt {kind} {byte} {bit}')

    def drop(self, kind: str) -> None:
        """Drop the next such line (``F`` or ``MF``)."""
        self._send(f'drop {kind}')

    def stats(self) -> SimStats:
        with self._cond:
            count = len(self._stats)
        self._send('stats')
        with self._cond:
            assert self._cond.wait_for(lambda: len(self._stats) > count, 5.0), 'no stats'
            return self._stats[-1]

    def event_within(self, predicate: Callable[[SimEvent], bool], timeout_s: float,
                     after: int = 0) -> SimEvent | None:
        """Like :meth:`wait_event`, but None instead of failing after ``timeout_s``."""
        def found() -> SimEvent | None:
            return next((e for e in self.events[after:] if predicate(e)), None)

        with self._cond:
            self._cond.wait_for(lambda: found() is not None or self._proc.poll() is not None,
                                timeout_s)
            return found()

    def wait_event(self, predicate: Callable[[SimEvent], bool], timeout_s: float,
                   what: str, after: int = 0) -> SimEvent:
        """The first event from index ``after`` on that satisfies ``predicate``."""
        def found() -> SimEvent | None:
            return next((e for e in self.events[after:] if predicate(e)), None)

        with self._cond:
            self._cond.wait_for(lambda: found() is not None or self._proc.poll() is not None,
                                timeout_s)
            event = found()
        assert event is not None, f'timed out waiting for {what}; events: {self.events[-10:]}'
        return event

    def alive(self) -> bool:
        return self._proc.poll() is None

    def close(self) -> None:
        if self._proc.poll() is None:
            try:
                self._send('quit')
                self._proc.wait(timeout=5)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self._proc.kill()
                self._proc.wait()
        self._reader.join(timeout=2)
