"""Turning the board's byte streams into lines, samples and monitor readings.

:class:`LineFramer` splits a stream into lines; :class:`LoadCellStreamDecoder` and
:class:`AmplifierStreamDecoder` parse the lines of each link and count what they reject
(the counters of the diagnostics). Pure: no I/O, the caller feeds the bytes it read.
"""

from __future__ import annotations

from collections import Counter

from .protocol_lines import (
    MAX_LINE_BYTES,
    FaultLine,
    InfoLine,
    MonitorLine,
    RawLoadCellSample,
    Reject,
    Rejected,
    parse_amplifier_line,
    parse_load_cell_line,
)


class LineFramer:
    """Splits a byte stream into lines; partial lines wait for the next chunk.

    :meth:`feed` returns, in stream order, complete lines (``bytes``, LF
    removed) and :class:`Rejected` items for lines that were too long (a
    too-long line is reported once and skipped up to its LF, so memory stays
    bounded whatever arrives) and for the discarded bytes before the first
    LF after a (re)connection.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES, sync: bool = True) -> None:
        if max_line_bytes < 2:
            raise ValueError(f'max_line_bytes must be >= 2, got {max_line_bytes}')
        self._max = max_line_bytes
        self._buffer = bytearray()
        self._skipping = False  # inside a too-long line, up to its LF
        self._syncing = sync    # discarding up to the first LF after a connect
        self._sync_discarded = 0

    @property
    def pending(self) -> int:
        """Bytes of an incomplete line waiting for their LF."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[bytes | Rejected]:
        out: list[bytes | Rejected] = []
        parts = data.split(b'\n')
        tail = parts.pop()
        for part in parts:
            if self._syncing:
                self._syncing = False
                discarded = self._sync_discarded + len(part)
                self._sync_discarded = 0
                if discarded:
                    out.append(Rejected(Reject.PARTIAL_AT_CONNECT, f'{discarded} bytes'))
                continue
            if self._skipping:
                self._skipping = False
                continue
            if self._buffer:
                self._buffer += part
                line = bytes(self._buffer)
                self._buffer.clear()
            else:
                line = part
            if len(line) + 1 > self._max:
                out.append(Rejected(Reject.TOO_LONG, f'{len(line) + 1} bytes'))
                continue
            out.append(line)
        if tail:
            if self._syncing:
                self._sync_discarded += len(tail)
            elif not self._skipping:
                self._buffer += tail
                if len(self._buffer) + 1 > self._max:
                    out.append(Rejected(Reject.TOO_LONG, f'more than {self._max} bytes'))
                    self._buffer.clear()
                    self._skipping = True
        return out

    def reset(self, sync: bool = True) -> Rejected | None:
        """Drop any partial line (e.g. at a disconnect); report it as truncated.

        With ``sync`` the bytes up to the next LF are then discarded, as
        after a fresh connection.
        """
        size = len(self._buffer)
        self._buffer.clear()
        self._skipping = False
        self._syncing = sync
        self._sync_discarded = 0
        return Rejected(Reject.TRUNCATED, f'{size} bytes') if size else None


class LoadCellStreamDecoder:
    """Host side of the load-cell link: bytes in, ordered :class:`RawLoadCellSample` out.

    Rejections are counted in :attr:`rejected` (a ``Counter`` keyed by
    :class:`Reject`) and the latest is kept in :attr:`last_rejection`.
    """

    def __init__(self, *, require_checksum: bool = False, adc_bits: int = 24,
                 max_gap_us: int = 1_000_000, resync_lines: int = 5,
                 max_line_bytes: int = MAX_LINE_BYTES) -> None:
        if not 2 <= adc_bits <= 32:
            raise ValueError(f'adc_bits must be in 2..32, got {adc_bits}')
        if max_gap_us < 1:
            raise ValueError(f'max_gap_us must be >= 1, got {max_gap_us}')
        if resync_lines < 1:
            raise ValueError(f'resync_lines must be >= 1, got {resync_lines}')
        self._framer = LineFramer(max_line_bytes)
        self._require_checksum = require_checksum
        self._adc_bits = adc_bits
        self._max_gap_us = max_gap_us
        self._resync_lines = resync_lines
        self._last_t_us: int | None = None
        self._chain_t_us: int | None = None
        self._chain_len = 0
        self.accepted = 0
        self.resyncs = 0
        self.rejected: Counter[Reject] = Counter()
        self.last_rejection: Rejected | None = None

    def _reject(self, rejection: Rejected) -> None:
        self.rejected[rejection.reason] += 1
        self.last_rejection = rejection

    def feed(self, data: bytes) -> list[RawLoadCellSample]:
        samples: list[RawLoadCellSample] = []
        for item in self._framer.feed(data):
            if isinstance(item, Rejected):
                self._reject(item)
                continue
            parsed = parse_load_cell_line(item, require_checksum=self._require_checksum,
                                          adc_bits=self._adc_bits)
            if isinstance(parsed, Rejected):
                self._reject(parsed)
                continue
            if self._accept_time(parsed.t_us):
                self.accepted += 1
                samples.append(parsed)
        return samples

    def _accept_time(self, t_us: int) -> bool:
        last = self._last_t_us
        if last is None or last < t_us <= last + self._max_gap_us:
            self._last_t_us = t_us
            self._chain_t_us = None
            self._chain_len = 0
            return True
        chain = self._chain_t_us
        if chain is not None and chain < t_us <= chain + self._max_gap_us:
            self._chain_len += 1
        else:
            self._chain_len = 1
        self._chain_t_us = t_us
        if self._chain_len >= self._resync_lines:
            self.resyncs += 1
            self._last_t_us = t_us
            self._chain_t_us = None
            self._chain_len = 0
            return True
        if t_us <= last:
            self._reject(Rejected(Reject.OUT_OF_ORDER, f't_us {t_us} <= previous {last}'))
        else:
            self._reject(Rejected(Reject.TIME_JUMP, f't_us {t_us} is {t_us - last} us ahead'))
        return False

    def reset(self) -> None:
        """Call at a disconnect: drops the partial line and the time base."""
        truncated = self._framer.reset(sync=True)
        if truncated is not None:
            self._reject(truncated)
        self._last_t_us = None
        self._chain_t_us = None
        self._chain_len = 0


class AmplifierStreamDecoder:
    """Host side of the amplifier link: bytes in, monitor / fault / info lines out."""

    def __init__(self, *, require_checksum: bool = False,
                 max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self._framer = LineFramer(max_line_bytes, sync=False)
        self._require_checksum = require_checksum
        self.accepted = 0
        self.rejected: Counter[Reject] = Counter()
        self.last_rejection: Rejected | None = None

    def _reject(self, rejection: Rejected) -> None:
        self.rejected[rejection.reason] += 1
        self.last_rejection = rejection

    def feed(self, data: bytes) -> list[MonitorLine | FaultLine | InfoLine]:
        out: list[MonitorLine | FaultLine | InfoLine] = []
        for item in self._framer.feed(data):
            if isinstance(item, Rejected):
                self._reject(item)
                continue
            parsed = parse_amplifier_line(item, require_checksum=self._require_checksum)
            if isinstance(parsed, Rejected):
                self._reject(parsed)
            else:
                self.accepted += 1
                out.append(parsed)
        return out

    def reset(self) -> None:
        """Call at a disconnect: drops (and counts) the partial line."""
        truncated = self._framer.reset(sync=False)
        if truncated is not None:
            self._reject(truncated)
