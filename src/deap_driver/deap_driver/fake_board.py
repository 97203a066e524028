"""A fake acquisition board on pseudo-terminals, for tests and for trying the serial backends.

It speaks the protocol of `deap_driver.protocol` on two ptys, one per link:

* :class:`FakeLoadCell` streams ``t_us,raw_counts`` lines at a configurable
  rate (or writes exactly the lines a test asks for), with injectable
  faults: garbage bytes, truncated lines, out-of-order stamps, too-long
  lines, and unplugging (closing the pty);
* :class:`FakeAmplifier` runs :class:`BoardCore`, the firmware core's
  amplifier link in Python (``V``/``E``/``R`` commands, latched faults, the
  board watchdog, the over-current and over-voltage trips, the slew limit, the
  state in every ``M`` line), on a pty in real time; Eq. 12 gives the high
  voltage it reports, and it sends ``F`` fault lines on demand. It logs every
  command it received, so tests can check what the host sent.

Each pty can be given a stable symlink (like a udev ``/dev/serial/by-id``
name) that :meth:`FakePort.replug` re-points to a fresh pty, so the host's
reconnection can be tested.

Command line::

    python -m deap_driver.fake_board --link-dir /tmp/deap_board --rate-hz 1000

prints the device paths and runs until Ctrl-C; ``--help`` lists the options
(force profile, fault injection, unplug/replug).
"""

from __future__ import annotations

import argparse
import math
import os
import random
import select
import signal
import sys
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from deap_driver.hv_safety import PAPER_C10_V_PER_V, PAPER_C11_V
from deap_driver.load_cell_logic import PAPER_C2_V_PER_N
from deap_driver.protocol import (
    DISABLED,
    ENABLED,
    BoardMode,
    BoardState,
    EnableCommand,
    LineFramer,
    Rejected,
    ResetCommand,
    VoltageCommand,
    format_fault_line,
    format_info_line,
    format_load_cell_line,
    frame,
    parse_amplifier_command,
)


class FakePort:
    """One pseudo-terminal. The board holds the master end; the host opens :attr:`path`.

    The board also keeps the slave end open, so the host may open and close
    it freely; :meth:`unplug` closes both ends (the host then gets an I/O
    error, as on a USB unplug). Writes are non-blocking: what does not fit
    in the pty buffer is dropped and counted, like a UART overrun.
    """

    def __init__(self, link_path: str | None = None) -> None:
        self._link_path = link_path
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self._path = ''
        self.bytes_written = 0
        self.bytes_dropped = 0
        self._open_pty()

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._path = os.ttyname(slave)
        if self._link_path:
            tmp = f'{self._link_path}.tmp{os.getpid()}'
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self._path, tmp)
            os.replace(tmp, self._link_path)

    @property
    def path(self) -> str:
        """The pty's device path (e.g. ``/dev/pts/7``); changes at each replug."""
        return self._path

    @property
    def link_path(self) -> str | None:
        """The stable symlink to :attr:`path`, if one was asked for."""
        return self._link_path

    @property
    def host_path(self) -> str:
        """What the host should open: the symlink if any, else the device path."""
        return self._link_path or self._path

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def write(self, data: bytes) -> int:
        """Write to the host without blocking; return the bytes written (0 when unplugged)."""
        with self._lock:
            if self._master is None:
                return 0
            try:
                n = os.write(self._master, data)
            except BlockingIOError:
                n = 0
            except OSError:
                n = 0
        self.bytes_written += n
        self.bytes_dropped += len(data) - n
        return n

    def read(self, timeout_s: float) -> bytes:
        """Bytes the host sent, waiting up to ``timeout_s``; ``b''`` if none or unplugged."""
        master = self._master
        if master is None:
            return b''
        try:
            ready, _, _ = select.select([master], [], [], timeout_s)
            if not ready:
                return b''
            return os.read(master, 4096)
        except (BlockingIOError, InterruptedError):
            return b''
        except (OSError, ValueError):
            return b''

    def unplug(self) -> None:
        """Close the pty: the host sees the device vanish."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None

    def replug(self) -> None:
        """Unplug if needed, then open a fresh pty (and re-point the symlink)."""
        self.unplug()
        with self._lock:
            self._open_pty()

    def close(self) -> None:
        """Unplug and remove the symlink."""
        self.unplug()
        if self._link_path and os.path.islink(self._link_path):
            try:
                os.unlink(self._link_path)
            except OSError:
                pass


@dataclass
class LoadCellCalibration:
    """How the fake board turns a force into ADC counts (inverse of the host's conversion)."""

    c2_v_per_n: float = PAPER_C2_V_PER_N
    offset_v: float = 0.0
    volts_per_count: float = 2.5 / 2 ** 23
    adc_gain: float = 128.0
    adc_bits: int = 24

    def counts_for_force(self, force_n: float) -> int:
        signal_v = self.offset_v + self.c2_v_per_n * force_n
        counts = round(signal_v * self.adc_gain / self.volts_per_count)
        half = 1 << (self.adc_bits - 1)
        return max(-half, min(half - 1, counts))


FAULT_KINDS = ('garbage', 'truncated', 'out_of_order', 'too_long')


class FakeLoadCell:
    """The load-cell link of the fake board."""

    def __init__(self, link_path: str | None = None, *,
                 calibration: LoadCellCalibration | None = None,
                 with_checksum: bool = False, seed: int = 0) -> None:
        self.port = FakePort(link_path)
        self.calibration = calibration if calibration is not None else LoadCellCalibration()
        self.with_checksum = with_checksum
        self._rng = random.Random(seed)
        self._t_us = 0
        self._pending_faults: list[str] = []
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.lines_sent = 0
        self.faults_sent = 0

    # ---- deterministic writing (tests)
    def write_raw(self, data: bytes) -> int:
        return self.port.write(data)

    def write_sample(self, t_us: int, counts: int, *, with_checksum: bool | None = None) -> int:
        use = self.with_checksum if with_checksum is None else with_checksum
        self.lines_sent += 1
        return self.port.write(format_load_cell_line(t_us, counts, with_checksum=use))

    def write_force(self, t_us: int, force_n: float) -> int:
        return self.write_sample(t_us, self.calibration.counts_for_force(force_n))

    def fault_bytes(self, kind: str, t_us: int, counts: int) -> bytes:
        """The bytes of one injected fault of ``kind`` (one of :data:`FAULT_KINDS`)."""
        line = format_load_cell_line(t_us, counts, with_checksum=self.with_checksum)
        if kind == 'garbage':
            junk = bytes(self._rng.randrange(256) for _ in range(12)).replace(b'\n', b'?')
            return junk + b'\n'
        if kind == 'truncated':
            return line[:max(1, len(line) // 2)]  # no LF: it fuses with the next line
        if kind == 'out_of_order':
            return format_load_cell_line(max(0, t_us - 5000), counts,
                                         with_checksum=self.with_checksum)
        if kind == 'too_long':
            return b'9' * 100 + b'\n'
        raise ValueError(f'unknown fault kind {kind!r}; expected one of {FAULT_KINDS}')

    def inject(self, kind: str) -> None:
        """Queue a fault for the streaming thread's next line."""
        if kind not in FAULT_KINDS:
            raise ValueError(f'unknown fault kind {kind!r}; expected one of {FAULT_KINDS}')
        with self._lock:
            self._pending_faults.append(kind)

    # ---- streaming (command line, soak tests)
    def start_streaming(self, rate_hz: float, force_fn: Callable[[float], float],
                        *, noise_counts: float = 0.0,
                        fault_every: dict[str, int] | None = None) -> None:
        """Stream samples of ``force_fn(t_s)`` at ``rate_hz`` from a thread.

        ``fault_every = {'garbage': 100}`` injects a fault of that kind
        every 100 lines.
        """
        if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 100000.0):
            raise ValueError(f'rate_hz must be in (0, 100000], got {rate_hz}')
        if self._thread is not None:
            raise RuntimeError('already streaming')
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._stream, args=(rate_hz, force_fn, noise_counts, dict(fault_every or {})),
            name='fake-load-cell', daemon=True)
        self._thread.start()

    def stop_streaming(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def _stream(self, rate_hz: float, force_fn: Callable[[float], float],
                noise_counts: float, fault_every: dict[str, int]) -> None:
        period_us = 1e6 / rate_hz
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            due = int((time.monotonic() - start) * rate_hz) + 1
            chunk = bytearray()
            while k < due:
                t_us = round(k * period_us) + 1
                counts = self.calibration.counts_for_force(force_fn(t_us * 1e-6))
                if noise_counts > 0.0:
                    counts += round(self._rng.gauss(0.0, noise_counts))
                with self._lock:
                    faults = self._pending_faults
                    self._pending_faults = []
                for kind, every in fault_every.items():
                    if every > 0 and k > 0 and k % every == 0:
                        faults.append(kind)
                for kind in faults:
                    chunk += self.fault_bytes(kind, t_us, counts)
                    self.faults_sent += 1
                chunk += format_load_cell_line(t_us, counts, with_checksum=self.with_checksum)
                self.lines_sent += 1
                k += 1
            if chunk:
                self.port.write(bytes(chunk))
            self._stop.wait(max(0.0, start + k / rate_hz - time.monotonic()))

    def close(self) -> None:
        self.stop_streaming()
        self.port.close()


@dataclass(frozen=True)
class BoardLimits:
    """The firmware's compiled limits (firmware/core/config.h): the fake board's defaults.

    ``tests/test_firmware_limits.py`` holds them equal to the firmware's.
    """

    watchdog_ms: int = 500             #: no valid V for longer than this while enabled: WD
    over_current_na: int = 200_000     #: a current above this trips OC (200 uA)
    over_voltage_dv: int = 105_000     #: a high voltage above this trips OV (10.5 kV)
    slew_mv_per_ms: int = 100          #: largest rise of the output per 1 ms tick
    monitor_period_ms: int = 10        #: one M line per period


#: The firmware version the fake board's banner gives (firmware/core/board.h).
FIRMWARE_VERSION = '1.1'

_FAULT_TEXT = {'WD': 'no V command within the watchdog period', 'OC': 'over-current',
               'OV': 'over-voltage'}


def _fixed(value: int, decimals: int) -> bytes:
    """``value / 10**decimals`` with exactly ``decimals`` decimals, as the firmware writes it."""
    sign = b'-' if value < 0 else b''
    whole, frac = divmod(abs(value), 10 ** decimals)
    return sign + b'%d.%0*d' % (whole, decimals, frac)


class BoardCore:
    """The firmware core's amplifier link in Python (firmware/core/safety.c and the
    amplifier half of board.c), on the firmware's clock: integer 1 ms ticks.

    The same rules, in the same order, so that the shared vectors and the property
    tests give the same lines and states on both (tests/test_firmware_properties.py):
    power-up 0 and disabled; ``E 1`` enables, refused (the ``F`` line again) while a
    fault is latched; a fault (WD, OC, OV, or :meth:`inject_fault`) zeroes and
    disables in the same poll and latches until ``R``, which returns to the
    power-up state; ``V`` changes nothing while latched; only a valid ``V`` feeds
    the watchdog (none since power-up or ``R`` trips it as soon as enabled); the
    output rises at most ``slew_mv_per_ms`` per tick and falls at once; every
    ``M`` line carries the state.
    """

    def __init__(self, limits: BoardLimits | None = None, *, with_checksum: bool = False) -> None:
        self.limits = limits if limits is not None else BoardLimits()
        self.with_checksum = with_checksum
        self.enabled = False
        self.fault = ''
        self.fed = False
        self.setpoint_mv = 0
        self._output_mv = 0
        self.last_v = 0
        self.last_step = 0
        self.next_monitor = self.limits.monitor_period_ms
        self.hv_dv = 0
        self.current_na = 0
        self.rejected = 0

    # ---- state
    @property
    def output_mv(self) -> int:
        """What goes to the DAC [mV]: the slewed output while enabled, else 0."""
        return self._output_mv if self.enabled else 0

    @property
    def state(self) -> BoardState:
        if self.fault:
            return BoardState(BoardMode.FAULTED, self.fault)
        return ENABLED if self.enabled else DISABLED

    def banner(self) -> bytes:
        return format_info_line(f'deap-board firmware {FIRMWARE_VERSION}',
                                with_checksum=self.with_checksum)

    def next_tick(self, tick: int) -> int:
        """The next tick at which a poll has something to do (monitor, slew, watchdog)."""
        due = self.next_monitor
        if self.enabled:
            if self._output_mv < self.setpoint_mv:
                due = tick + 1
            due = min(due, self.last_v + self.limits.watchdog_ms + 1 if self.fed else tick + 1)
        return max(due, tick + 1)

    # ---- inputs
    def _zero_and_disable(self) -> None:
        self.enabled = False
        self.setpoint_mv = 0
        self._output_mv = 0

    def _fault_line(self, code: str, text: str) -> bytes:
        return format_fault_line(code, text, with_checksum=self.with_checksum)

    def command(self, command: VoltageCommand | EnableCommand | ResetCommand | Rejected,
                tick: int) -> list[bytes]:
        """One received line at ``tick``; returns the lines the board answers."""
        if isinstance(command, Rejected):
            self.rejected += 1
            return [format_info_line(f'rejected {command.reason.value}',
                                     with_checksum=self.with_checksum)]
        if isinstance(command, ResetCommand):
            self._zero_and_disable()
            self.fault = ''
            self.fed = False
        elif isinstance(command, VoltageCommand):
            if not self.fault:
                self.setpoint_mv = command.millivolts
                self.fed = True
                self.last_v = tick
                self._output_mv = min(self._output_mv, self.setpoint_mv)
        elif not command.enabled:
            self._zero_and_disable()
        elif self.fault:
            return [self._fault_line(self.fault, 'latched, E 1 refused until R')]
        else:
            self.enabled = True
        return []

    def inject_fault(self, code: str, text: str = '') -> bytes:
        """A fault found by the board's hardware: zero, disable, latch; the ``F`` line."""
        self._zero_and_disable()
        self.fault = code
        return self._fault_line(code, text)

    def poll(self, tick: int, read_monitors: Callable[[], tuple[int, int]]) -> list[bytes]:
        """The main loop's poll at ``tick``: monitors when due, watchdog, trips, slew.

        ``read_monitors()`` returns the high voltage [0.1 V] and the current [nA].
        Returns the lines sent: an ``F`` line on a new fault, an ``M`` line when due.
        """
        out: list[bytes] = []
        period = self.limits.monitor_period_ms
        monitor_due = tick >= self.next_monitor
        if monitor_due:
            self.next_monitor += period
            if tick >= self.next_monitor:          # fell behind: no burst
                self.next_monitor = tick + period
            self.hv_dv, self.current_na = read_monitors()
        dt = tick - self.last_step
        self.last_step = tick
        if self.enabled:
            lim = self.limits
            fault = ''
            if not self.fed or tick - self.last_v > lim.watchdog_ms:
                fault = 'WD'
            elif self.current_na > lim.over_current_na:
                fault = 'OC'
            elif self.hv_dv > lim.over_voltage_dv:
                fault = 'OV'
            if fault:
                out.append(self.inject_fault(fault, _FAULT_TEXT[fault]))
            elif self._output_mv < self.setpoint_mv:
                room = self.setpoint_mv - self._output_mv
                self._output_mv += min(room, dt * lim.slew_mv_per_ms)
        if monitor_due:
            out.append(frame(b'M %s,%s %s' % (_fixed(self.hv_dv, 1), _fixed(self.current_na, 3),
                                              self.state.wire()),
                             with_checksum=self.with_checksum))
        return out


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
                 limits: BoardLimits | None = None) -> None:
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
                self._stop.wait(0.01)
                continue
            with self._cond:
                wake_s = self._t0 + self.core.next_tick(self._tick(time.monotonic())) / 1000.0
            data = self.port.read(max(0.0, min(wake_s - time.monotonic(), 0.05)))
            now = time.monotonic()
            tick = self._tick(now)
            with self._cond:
                lines: list[bytes] = []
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


@dataclass
class FakeBoard:
    """Both links of the fake board; use as a context manager."""

    link_dir: str | None = None
    with_checksum: bool = False
    monitor_rate_hz: float = 100.0
    watchdog_s: float = 0.5
    load_cell: FakeLoadCell = field(init=False)
    amplifier: FakeAmplifier = field(init=False)

    def __post_init__(self) -> None:
        lc_link = amp_link = None
        if self.link_dir:
            os.makedirs(self.link_dir, exist_ok=True)
            lc_link = os.path.join(self.link_dir, 'load_cell')
            amp_link = os.path.join(self.link_dir, 'hv_amplifier')
        self.load_cell = FakeLoadCell(lc_link, with_checksum=self.with_checksum)
        self.amplifier = FakeAmplifier(amp_link, monitor_rate_hz=self.monitor_rate_hz,
                                       watchdog_s=self.watchdog_s,
                                       with_checksum=self.with_checksum)

    def close(self) -> None:
        self.load_cell.close()
        self.amplifier.close()

    def __enter__(self) -> FakeBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m deap_driver.fake_board',
        description='Fake DEAP acquisition board on two pseudo-terminals (load-cell and '
                    'HV-amplifier links; protocol in deap_driver.protocol). Prints the '
                    'device paths, then serves until Ctrl-C.')
    parser.add_argument('--link-dir', help='create stable symlinks load_cell and hv_amplifier '
                        'in this folder (re-pointed at each replug)')
    parser.add_argument('--rate-hz', type=float, default=1000.0,
                        help='load-cell sample rate [Hz] (default 1000)')
    parser.add_argument('--force-n', type=float, default=1.0,
                        help='constant force on the load cell [N] (default 1.0)')
    parser.add_argument('--sine-amplitude-n', type=float, default=0.0,
                        help='amplitude of a sine added to the force [N]')
    parser.add_argument('--sine-hz', type=float, default=1.0, help='frequency of that sine [Hz]')
    parser.add_argument('--noise-counts', type=float, default=0.0,
                        help='standard deviation of Gaussian noise on the ADC counts')
    parser.add_argument('--checksum', action='store_true', help='append *HH checksums')
    for kind in FAULT_KINDS:
        parser.add_argument(f'--{kind.replace("_", "-")}-every', type=int, default=0,
                            metavar='N', help=f'inject a {kind} fault every N lines')
    parser.add_argument('--unplug-after', type=float, default=0.0, metavar='S',
                        help='close both ptys after S seconds (0 = never)')
    parser.add_argument('--replug-after', type=float, default=0.0, metavar='S',
                        help='reopen them S seconds after the unplug (needs --link-dir)')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='exit after S seconds (0 = run until Ctrl-C)')
    parser.add_argument('--monitor-rate-hz', type=float, default=100.0,
                        help='rate of M lines on the amplifier link [Hz]')
    parser.add_argument('--watchdog-s', type=float, default=0.5,
                        help='board watchdog: no V line for this long zeroes the output')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    amplitude, sine_hz, force = args.sine_amplitude_n, args.sine_hz, args.force_n

    def force_fn(t_s: float) -> float:
        return force + amplitude * math.sin(2.0 * math.pi * sine_hz * t_s)

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with FakeBoard(link_dir=args.link_dir, with_checksum=args.checksum,
                   monitor_rate_hz=args.monitor_rate_hz, watchdog_s=args.watchdog_s) as board:
        fault_every = {kind: getattr(args, f'{kind}_every') for kind in FAULT_KINDS}
        board.load_cell.start_streaming(args.rate_hz, force_fn, noise_counts=args.noise_counts,
                                        fault_every=fault_every)
        print(f'load_cell: {board.load_cell.port.host_path} ({board.load_cell.port.path})',
              flush=True)
        print(f'hv_amplifier: {board.amplifier.port.host_path} ({board.amplifier.port.path})',
              flush=True)
        start = time.monotonic()
        unplugged = False
        while not stop.is_set():
            elapsed = time.monotonic() - start
            if args.duration and elapsed >= args.duration:
                break
            if args.unplug_after and not unplugged and elapsed >= args.unplug_after:
                board.load_cell.port.unplug()
                board.amplifier.port.unplug()
                unplugged = True
                print('unplugged', flush=True)
            if (unplugged and args.replug_after
                    and elapsed >= args.unplug_after + args.replug_after):
                board.load_cell.port.replug()
                board.amplifier.port.replug()
                unplugged = False
                args.unplug_after = 0.0
                print(f'replugged: load_cell {board.load_cell.port.path}, '
                      f'hv_amplifier {board.amplifier.port.path}', flush=True)
            stop.wait(0.05)
        state = board.amplifier.state
        print(f'sent {board.load_cell.lines_sent} load-cell lines '
              f'({board.load_cell.faults_sent} faults); amplifier enabled={state.enabled} '
              f'V_sig={state.millivolts} mV', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
