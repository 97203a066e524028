"""The amplifier link of the fake board (:mod:`.fake_board`): a :class:`BoardCore` on a pty, in real time.

Eq. 12 gives the high voltage it reports; it sends ``F`` fault lines on demand and logs
every command it received, so tests can check what the host sent.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from deap_driver.board_core import BoardCore, BoardLimits
from deap_driver.fake_port import FakePort
from deap_driver.hv_settings import PAPER_C10_V_PER_V, PAPER_C11_V
from deap_driver.protocol import (
    EnableCommand,
    LineFramer,
    Rejected,
    ResetCommand,
    VoltageCommand,
    parse_amplifier_command,
)


@dataclass
class AmplifierState:
    """What the fake amplifier board is doing."""

    enabled: bool = False
    millivolts: int = 0          #: the output now (0 while disabled), at the slew limit
    hv_v: float = 0.0
    current_a: float = 0.0
    setpoint_mv: int = 0         #: the last valid V (0 after E 0, a fault or R)
    fault: str = ''              #: the latched fault's code, '' for none


@dataclass
class ReceivedCommand:
    """One line the fake amplifier received, parsed (or the reason it was rejected)."""

    time_s: float
    command: VoltageCommand | EnableCommand | ResetCommand | Rejected


@dataclass
class AmplifierModel:
    """Eq. 12 plus a leakage resistance; the fake board's 'hardware'."""

    c10_v_per_v: float = PAPER_C10_V_PER_V
    c11_v: float = PAPER_C11_V
    leakage_ohm: float = 1.0e9
    extra_current_a: float = 0.0  # tests set this to provoke an over-current (while enabled)
    extra_hv_v: float = 0.0       # tests set this to provoke an over-voltage (while enabled)

    def hv_of(self, enabled: bool, millivolts: int) -> float:
        if not enabled or millivolts <= 0:
            return 0.0
        return self.c10_v_per_v * millivolts * 1e-3 + self.c11_v


class FakeAmplifier:
    """The amplifier link of the fake board: a :class:`BoardCore` on a pty, in real time,
    served by its own thread (one tick per millisecond of ``time.monotonic()``)."""

    def __init__(self, link_path: str | None = None, *, monitor_rate_hz: float = 100.0,
                 watchdog_s: float = 0.5, with_checksum: bool = False,
                 model: AmplifierModel | None = None,
                 limits: BoardLimits | None = None, announce_on_open: bool = False) -> None:
        if not (math.isfinite(monitor_rate_hz) and monitor_rate_hz > 0.0):
            raise ValueError(f'monitor_rate_hz must be > 0, got {monitor_rate_hz}')
        self.port = FakePort(link_path)
        self.model = model if model is not None else AmplifierModel()
        self.monitor_rate_hz = monitor_rate_hz
        self.watchdog_s = watchdog_s
        self.with_checksum = with_checksum
        base = limits if limits is not None else BoardLimits()
        self.limits = replace(base, watchdog_ms=round(watchdog_s * 1000.0),
                              monitor_period_ms=max(1, round(1000.0 / monitor_rate_hz)))
        self.core = BoardCore(self.limits, with_checksum=with_checksum)
        self._state = AmplifierState()
        self._framer = LineFramer(sync=False)
        self._cond = threading.Condition()
        self.log: list[ReceivedCommand] = []
        self.monitor_lines_sent = 0
        self.faults_sent: list[str] = []
        self.lines_sent: list[bytes] = []
        #: tests set this to corrupt or drop (return None) lines on their way to the host;
        #: :attr:`lines_sent` and :attr:`faults_sent` hold what the board meant to send
        self.line_filter: Callable[[bytes], bytes | None] | None = None
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        #: like a board that restarts when its port opens (an Arduino Mega's auto-reset), send the
        #: banner again ahead of the first command from each host that opens the port
        self.announce_on_open = announce_on_open
        self._announced = False
        self._send([self.core.banner()])
        self._thread = threading.Thread(target=self._serve, name='fake-amplifier', daemon=True)
        self._thread.start()

    @property
    def state(self) -> AmplifierState:
        with self._cond:
            return AmplifierState(**vars(self._state))

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Block until ``predicate()`` holds (re-checked after every received line and poll)."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout_s)

    def commands(self) -> list[VoltageCommand | EnableCommand | ResetCommand | Rejected]:
        with self._cond:
            return [entry.command for entry in self.log]

    def inject_fault(self, code: str, text: str = '') -> None:
        """Zero, disable and latch the output and send an ``F`` line, as the firmware would."""
        with self._cond:
            line = self.core.inject_fault(code, text)
            self._sync_locked()
            self._send([line])

    def misread(self, command: VoltageCommand | EnableCommand | ResetCommand) -> None:
        """Act on ``command`` as if the host had sent it (a corrupted line the board read as
        this one); it is not logged as received."""
        with self._cond:
            lines = self.core.command(command, self._tick(time.monotonic()))
            self._sync_locked()
            self._send(lines)

    def _tick(self, now: float) -> int:
        return int((now - self._t0) * 1000.0)

    def _read_monitors(self) -> tuple[int, int]:
        core, model = self.core, self.model
        hv_v = model.hv_of(core.enabled, core.output_mv)
        current_a = 0.0
        if core.enabled:
            hv_v += model.extra_hv_v
            current_a = hv_v / model.leakage_ohm + model.extra_current_a
        return round(hv_v * 10.0), round(current_a * 1e9)

    def _sync_locked(self) -> None:
        core, st = self.core, self._state
        st.enabled, st.millivolts = core.enabled, core.output_mv
        st.setpoint_mv, st.fault = core.setpoint_mv, core.fault
        st.hv_v = self.model.hv_of(core.enabled, core.output_mv)
        st.current_a = core.current_na * 1e-9 if core.enabled else 0.0
        self._cond.notify_all()

    def _send(self, lines: list[bytes]) -> None:
        for line in lines:
            if line.startswith(b'F '):
                self.faults_sent.append(line[2:].split(b' ')[0].split(b'*')[0].rstrip(b'\n')
                                        .decode('ascii'))
            elif line.startswith(b'M '):
                self.monitor_lines_sent += 1
            self.lines_sent.append(line)
            if len(self.lines_sent) > 10000:
                del self.lines_sent[:5000]
            if self.line_filter is not None:
                line = self.line_filter(line)
                if line is None:
                    continue
            self.port.write(line)

    def _serve(self) -> None:
        while not self._stop.is_set():
            if not self.port.plugged:
                self._announced = False
                self._stop.wait(0.01)
                continue
            with self._cond:
                wake_s = self._t0 + self.core.next_tick(self._tick(time.monotonic())) / 1000.0
            data = self.port.read(max(0.0, min(wake_s - time.monotonic(), 0.05)))
            now = time.monotonic()
            tick = self._tick(now)
            with self._cond:
                lines: list[bytes] = []
                if data and self.announce_on_open and not self._announced:
                    self._announced = True
                    lines.append(self.core.banner())
                for item in self._framer.feed(data) if data else []:
                    command = item if isinstance(item, Rejected) else parse_amplifier_command(
                        item, require_checksum=self.with_checksum)
                    self.log.append(ReceivedCommand(now, command))
                    lines += self.core.command(command, tick)
                lines += self.core.poll(tick, self._read_monitors)
                self._sync_locked()
                self._send(lines)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.port.close()
