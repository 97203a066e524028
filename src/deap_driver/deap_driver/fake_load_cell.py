"""The load-cell link of the fake board (:mod:`.fake_board`): ``t_us,raw_counts`` lines on a pty.

:class:`FakeLoadCell` streams at a configurable rate (or writes exactly the lines a test
asks for), with injectable faults: garbage bytes, truncated lines, out-of-order stamps,
too-long lines, and unplugging.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from deap_driver.fake_port import FakePort
from deap_driver.load_cell_logic import PAPER_C2_V_PER_N
from deap_driver.protocol import format_load_cell_line


@dataclass
class LoadCellCalibration:
    """How the fake board turns a force into ADC counts (inverse of the host's conversion)."""

    c2_v_per_n: float = PAPER_C2_V_PER_N
    offset_v: float = 0.0
    volts_per_count: float = 2.5 / 2 ** 23
    adc_gain: float = 128.0
    adc_bits: int = 24

    def counts_for_force(self, force_n: float) -> int:
        return self.counts_for_signal(self.offset_v + self.c2_v_per_n * force_n)

    def counts_for_signal(self, signal_v: float) -> int:
        """The ADC's counts for a bridge signal [V], saturating at the end codes."""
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
