"""Serial line protocol of the DEAP bench acquisition board.

Pure functions and classes only (no I/O): the serial backends and the fake
board (`deap_driver.fake_board`) both use them.

## Serial line protocol of the acquisition board

The bench uses two independent serial links, one per driver node, because a
port can only be opened by one process: the **load-cell link**
(`load_cell` node, e.g. `/dev/ttyACM0`) and the **amplifier link**
(`hv_amplifier` node, e.g. `/dev/ttyACM1`). A microcontroller may present
both as two USB CDC-ACM interfaces, or two boards may be used.

**Physical layer.** 1000000 baud, 8 data bits, no parity, 1 stop bit (8N1),
no flow control. A 1 kHz load-cell stream of lines of up to 30 bytes needs
about 300 kbit/s (2 kHz with checksums up to 660 kbit/s), so 115200 baud is
too slow. 1 Mbaud is exact on the reference firmware's 16 MHz ATmega2560
(U2X, UBRR = 1) and on FTDI/CH340 USB-serial adapters; 921600 baud would
be 8.5 % off on a 16 MHz clock. (Over USB CDC-ACM the baud rate is ignored.)

**Framing.** ASCII lines ending in LF (`\n`); one CR (`\r`) just before the
LF is ignored. A line holds at most 64 bytes including the terminator.
Every byte of a line must be printable ASCII (0x20-0x7E). Numbers are
decimal, without leading `+`, spaces or `_`.

**Checksum (optional).** A line may end in `*HH`: two hex digits (either
case) of the XOR of all bytes before the `*`, as in NMEA 0183. When present
it is always verified; a host may require it (`require_checksum`), which is
recommended over a raw UART (USB already has a CRC). Example:
`1000,-42*06`.

**Host behaviour.** Every bad line is counted by reason and skipped; none
reaches the driver. A line cut off by a disconnect is counted as
`truncated`. On the load-cell link, after the port is (re)opened, the bytes
up to the first LF are discarded (`partial_at_connect`: the host may have
joined the stream mid-line, and the tail of a line can look like a valid
line with a wrong stamp). The amplifier link does not discard: its lines
start with a letter and a space, so a tail is rejected as malformed, and a
fault line sent just after the connection must not be lost.

### Load-cell link (board -> host)

    <t_us>,<raw_counts>[*HH]\n          e.g.  1234567,-81234\n

* `t_us`: board time of the sample in microseconds, 1-20 digits, an
  unsigned 64-bit counter that never wraps (firmware extends a 32-bit
  `micros()` to 64 bits), strictly increasing from line to line.
* `raw_counts`: the signed ADC reading, within +-2^(adc_bits-1) (24-bit
  ADC by default, e.g. an ADS1220).
* The host converts `signal_v = raw_counts * volts_per_count / adc_gain`
  (the bridge voltage; `volts_per_count` is the ADC's LSB at its input,
  `adc_gain` the programmable gain in front of it) and Eq. 14 turns that into
  a force.
* A line whose `t_us` is not after the previous one is rejected
  (`out_of_order`), and so is a forward jump of more than `max_gap_us`
  (`time_jump`, default 1 s: usually two lines fused by a lost LF). When
  `resync_lines` (default 5) rejected lines in a row are increasing among
  themselves (the board restarted, or a bad stamp was accepted), the host
  takes the new time base from the last of them, which is accepted.
* The board ignores anything the host sends on this link.

Rate: any, up to 2 kHz; the default bench rate is 1 kHz.

### Amplifier link (host <-> board)

Host -> board:

    V <millivolts>[*HH]\n     set the amplifier input V_sig, integer 0-10000 mV
    E 0[*HH]\n                disable the HV output (and set it to 0)
    E 1[*HH]\n                enable the HV output (V_sig applies); refused while
                              a fault is latched
    R[*HH]\n                  reset: clear a latched fault; the board returns to
                              its power-up state (0, disabled)

Board -> host:

    M <hv_v>,<current_ua> <state>[*HH]\n   monitor reading and the board's state,
                                           at 50-200 Hz
    F <CODE>[ <text>][*HH]\n       fault; the board has already zeroed and
                                   disabled its output
    I <text>[*HH]\n                information (banner, version, rejected
                                   commands); ignored

* `hv_v`: measured high voltage [V]; `current_ua`: output current [uA];
  decimal numbers, optional sign and up to 6 decimals.
* `state`: `E` enabled, `D` disabled, `F <CODE>` faulted (latched, with the
  code of its `F` line), e.g. `M 0.0,0.000 F OC`. Every `M` line carries
  it, so a lost or corrupted `F` line cannot hide a fault: the next `M`
  line reports it.
* Fault codes: `OC` over-current, `OV` over-voltage, `WD` board watchdog
  (no valid `V` line within the watchdog period, 500 ms, while enabled),
  other upper-case codes of 2-8 letters are generic faults.

Board rules (the firmware's half of the safety): at power-up the output is
0 and disabled; it is enabled only by `E 1`; a fault or a watchdog expiry
zeroes and disables it in the same step and latches: `E 1` is then refused
(the board answers with its `F` line again, text `latched, E 1 refused
until R`) and `V` changes nothing until `R`; `E 0` does not clear a latched
fault; only a valid `V` feeds the watchdog, so the host sends a `V` before
its `E 1` (an `E 1` without a `V` within the watchdog period trips `WD` at
once); the output rises at most at the board's compiled slew limit and
falls at once; values above 10000 mV are rejected, not clamped.

Host rules (`SerialAmplifier`, `OutputSchedule`): on every (re)connection
and on close it sends `E 0` then `V 0`; it sends a non-zero `V` or `E 1`
only when the driver's safety core says so; it repeats `V` at least every
50 ms (the board watchdog's feed), but sends `E 1` only when arming or after
a reset, never as a keep-alive; the driver's reset (`~/reset`) sends `R`
first. It compares the state of every `M` line with its own
(`BoardStateCheck`): a board faulted while the host is not latches the
host's fault with the board's code; a board enabled while the host has it
disabled latches `BACKEND` and is sent `E 0`; a board disabled while the
host has it enabled (a lost `E 1`, a restarted board, a reconnection)
latches `BACKEND`; so does a silent monitor while enabled (no valid `M` line
for 0.5 s). Lines in flight when the host changes the state are not
compared: a state command starts a grace of 0.1 s (`STATE_GRACE_S`).
`E 0` and `E 1` are one bit apart: without checksums required on commands
(`BOARD_REQUIRE_CHECKSUM`, `serial.use_checksum`) a corrupted `E 0` can
enable the board, which the state check then disables within the grace and
one monitor period (its output stays 0: the host sends `V 0` with its `E 0`).
"""

from __future__ import annotations

import math
import re
from collections import Counter
from enum import Enum
from typing import NamedTuple

#: Default baud rate of both links (8N1, no flow control).
DEFAULT_BAUDRATE = 1_000_000
#: Longest valid line, terminator included [bytes].
MAX_LINE_BYTES = 64
#: Largest V command [mV] (10 V at the amplifier input).
MAX_COMMAND_MV = 10000
#: The host repeats ``V`` at least this often [s] (the board watchdog's feed).
KEEPALIVE_PERIOD_S = 0.05
#: After a state command (``E`` change, ``R``, the safe state at a connection) the
#: board's state in ``M`` lines is not compared for this long [s]: lines in flight.
STATE_GRACE_S = 0.1
#: While enabled, longer than this without a valid ``M`` line is a fault [s].
MONITOR_TIMEOUT_S = 0.5

_PRINTABLE = bytes(range(0x20, 0x7F))
_LOAD_CELL_RE = re.compile(rb'(\d{1,20}),(-?\d{1,10})')
_MONITOR_RE = re.compile(
    rb'M (-?\d{1,7}(?:\.\d{1,6})?),(-?\d{1,9}(?:\.\d{1,6})?) (E|D|F ([A-Z]{2,8}))')
_FAULT_RE = re.compile(rb'F ([A-Z]{2,8})(?: ([\x20-\x7e]*))?')
_INFO_RE = re.compile(rb'I(?: ([\x20-\x7e]*))?')
_VOLTAGE_CMD_RE = re.compile(rb'V (\d{1,5})')
_ENABLE_CMD_RE = re.compile(rb'E ([01])')
_RESET_CMD = b'R'
_HEX = b'0123456789abcdefABCDEF'


class Reject(str, Enum):
    """Why a line was not used. The value is the counter name in diagnostics."""

    EMPTY = 'empty'
    NON_ASCII = 'non_ascii'                    # a byte outside printable ASCII
    TOO_LONG = 'too_long'                      # longer than MAX_LINE_BYTES
    MALFORMED = 'malformed'                    # does not match the grammar
    BAD_CHECKSUM = 'bad_checksum'
    MISSING_CHECKSUM = 'missing_checksum'      # required but absent
    OUT_OF_RANGE = 'out_of_range'              # a number outside its allowed range
    OUT_OF_ORDER = 'out_of_order'              # t_us not after the previous line
    TIME_JUMP = 'time_jump'                    # t_us more than max_gap_us ahead
    TRUNCATED = 'truncated'                    # cut off by a disconnect
    PARTIAL_AT_CONNECT = 'partial_at_connect'  # bytes before the first LF after connect


class Rejected(NamedTuple):
    """A rejected line: the reason and a short human-readable detail."""

    reason: Reject
    detail: str = ''


class RawLoadCellSample(NamedTuple):
    """A parsed load-cell line: board time [us] and ADC counts."""

    t_us: int
    counts: int


class BoardMode(str, Enum):
    """The board's state as its ``M`` lines say it (the value is the line's letter)."""

    ENABLED = 'E'
    DISABLED = 'D'
    FAULTED = 'F'


class BoardState(NamedTuple):
    """The board's state: its mode and, when faulted, the latched fault's code."""

    mode: BoardMode
    code: str = ''

    @property
    def faulted(self) -> bool:
        return self.mode is BoardMode.FAULTED

    @property
    def enabled(self) -> bool:
        return self.mode is BoardMode.ENABLED

    def wire(self) -> bytes:
        """The state as written in an ``M`` line: ``E``, ``D`` or ``F <CODE>``."""
        return b'F ' + self.code.encode('ascii') if self.faulted else self.mode.value.encode()


ENABLED = BoardState(BoardMode.ENABLED)
DISABLED = BoardState(BoardMode.DISABLED)


class MonitorLine(NamedTuple):
    """A parsed ``M`` line: high voltage [V], output current [A] and the board's state."""

    hv_v: float
    current_a: float
    state: BoardState


class FaultLine(NamedTuple):
    """A parsed ``F`` line: fault code (``OC``, ``OV``, ``WD``, ...) and text."""

    code: str
    text: str

    @property
    def over_current(self) -> bool:
        return self.code == 'OC'


class InfoLine(NamedTuple):
    """A parsed ``I`` line (ignored by the driver)."""

    text: str


class VoltageCommand(NamedTuple):
    """A parsed ``V`` command: amplifier input [mV]."""

    millivolts: int


class EnableCommand(NamedTuple):
    """A parsed ``E`` command."""

    enabled: bool


class ResetCommand(NamedTuple):
    """A parsed ``R`` command (no argument)."""


def checksum(payload: bytes) -> int:
    """XOR of all bytes of ``payload`` (NMEA 0183 style)."""
    value = 0
    for byte in payload:
        value ^= byte
    return value


def frame(payload: bytes, *, with_checksum: bool = False) -> bytes:
    """``payload`` + optional ``*HH`` + LF."""
    if with_checksum:
        return b'%s*%02X\n' % (payload, checksum(payload))
    return payload + b'\n'


def _unwrap(line: bytes, require_checksum: bool) -> bytes | Rejected:
    """Common checks of one line without its LF: returns the payload or a rejection."""
    if line.endswith(b'\r'):
        line = line[:-1]
    if not line:
        return Rejected(Reject.EMPTY)
    if len(line) + 1 > MAX_LINE_BYTES:
        return Rejected(Reject.TOO_LONG, f'{len(line) + 1} bytes')
    if line.translate(None, _PRINTABLE):
        return Rejected(Reject.NON_ASCII, repr(line[:16]))
    star = line.rfind(b'*')
    if star >= 0 and len(line) - star == 3 and line[star + 1] in _HEX and line[star + 2] in _HEX:
        payload = line[:star]
        expected = int(line[star + 1:], 16)
        actual = checksum(payload)
        if actual != expected:
            return Rejected(Reject.BAD_CHECKSUM, f'got {expected:02X}, computed {actual:02X}')
        return payload
    if require_checksum:
        return Rejected(Reject.MISSING_CHECKSUM, repr(line[:16]))
    return line


def parse_load_cell_line(line: bytes, *, require_checksum: bool = False,
                         adc_bits: int = 24) -> RawLoadCellSample | Rejected:
    """Parse one load-cell line (without its LF): ``t_us,raw_counts[*HH]``.

    Returns a :class:`RawLoadCellSample` or a :class:`Rejected` with the
    reason. Never raises for any ``bytes`` input. Ordering is checked by
    :class:`LoadCellStreamDecoder`, which sees consecutive lines.
    """
    payload = _unwrap(line, require_checksum)
    if isinstance(payload, Rejected):
        return payload
    match = _LOAD_CELL_RE.fullmatch(payload)
    if match is None:
        return Rejected(Reject.MALFORMED, repr(payload[:24]))
    t_us = int(match.group(1))
    counts = int(match.group(2))
    if t_us >= 1 << 64:
        return Rejected(Reject.OUT_OF_RANGE, f't_us {t_us} does not fit 64 bits')
    half = 1 << (adc_bits - 1)
    if not -half <= counts < half:
        return Rejected(Reject.OUT_OF_RANGE, f'counts {counts} outside {adc_bits}-bit range')
    return RawLoadCellSample(t_us, counts)


def format_load_cell_line(t_us: int, counts: int, *, with_checksum: bool = False) -> bytes:
    """The board's load-cell line for one sample (used by the fake board)."""
    return frame(b'%d,%d' % (t_us, counts), with_checksum=with_checksum)


def parse_amplifier_line(line: bytes, *, require_checksum: bool = False
                         ) -> MonitorLine | FaultLine | InfoLine | Rejected:
    """Parse one board -> host line of the amplifier link (without its LF)."""
    payload = _unwrap(line, require_checksum)
    if isinstance(payload, Rejected):
        return payload
    match = _MONITOR_RE.fullmatch(payload)
    if match is not None:
        code = match.group(4)
        state = (BoardState(BoardMode.FAULTED, code.decode('ascii')) if code is not None
                 else BoardState(BoardMode(match.group(3).decode('ascii'))))
        return MonitorLine(float(match.group(1)), float(match.group(2)) * 1e-6, state)
    match = _FAULT_RE.fullmatch(payload)
    if match is not None:
        return FaultLine(match.group(1).decode('ascii'), (match.group(2) or b'').decode('ascii'))
    match = _INFO_RE.fullmatch(payload)
    if match is not None:
        return InfoLine((match.group(1) or b'').decode('ascii'))
    return Rejected(Reject.MALFORMED, repr(payload[:24]))


def format_monitor_line(hv_v: float, current_a: float, state: BoardState, *,
                        with_checksum: bool = False) -> bytes:
    """The board's ``M`` line (used by the fake board)."""
    return frame(b'M %.1f,%.3f %s' % (hv_v, current_a * 1e6, state.wire()),
                 with_checksum=with_checksum)


def format_fault_line(code: str, text: str = '', *, with_checksum: bool = False) -> bytes:
    """The board's ``F`` line (used by the fake board)."""
    payload = f'F {code} {text}' if text else f'F {code}'
    return frame(payload.encode('ascii'), with_checksum=with_checksum)


def format_info_line(text: str = '', *, with_checksum: bool = False) -> bytes:
    """The board's ``I`` line (used by the fake board)."""
    payload = f'I {text}' if text else 'I'
    return frame(payload.encode('ascii'), with_checksum=with_checksum)


def millivolts_of(v_sig_v: float) -> int:
    """V_sig [V] to the integer millivolts of a ``V`` command (rounded to nearest)."""
    return int(round(v_sig_v * 1000.0))


def format_voltage_command(v_sig_v: float, *, with_checksum: bool = False) -> bytes:
    """``V <mV>`` for an amplifier input of ``v_sig_v`` volts (0-10 V)."""
    if not (math.isfinite(v_sig_v) and 0 <= millivolts_of(v_sig_v) <= MAX_COMMAND_MV):
        raise ValueError(f'v_sig_v = {v_sig_v!r} V is outside 0-{MAX_COMMAND_MV / 1000:g} V')
    return frame(b'V %d' % millivolts_of(v_sig_v), with_checksum=with_checksum)


def format_enable_command(enabled: bool, *, with_checksum: bool = False) -> bytes:
    """``E 1`` or ``E 0``."""
    return frame(b'E 1' if enabled else b'E 0', with_checksum=with_checksum)


def format_reset_command(*, with_checksum: bool = False) -> bytes:
    """``R``: clear the board's latched fault."""
    return frame(_RESET_CMD, with_checksum=with_checksum)


def parse_amplifier_command(line: bytes, *, require_checksum: bool = False
                            ) -> VoltageCommand | EnableCommand | ResetCommand | Rejected:
    """Parse one host -> board line (the board's side; used by the fake board)."""
    payload = _unwrap(line, require_checksum)
    if isinstance(payload, Rejected):
        return payload
    match = _VOLTAGE_CMD_RE.fullmatch(payload)
    if match is not None:
        millivolts = int(match.group(1))
        if millivolts > MAX_COMMAND_MV:
            return Rejected(Reject.OUT_OF_RANGE, f'{millivolts} mV above {MAX_COMMAND_MV} mV')
        return VoltageCommand(millivolts)
    match = _ENABLE_CMD_RE.fullmatch(payload)
    if match is not None:
        return EnableCommand(match.group(1) == b'1')
    if payload == _RESET_CMD:
        return ResetCommand()
    return Rejected(Reject.MALFORMED, repr(payload[:24]))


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


class StateFinding(NamedTuple):
    """A disagreement between the board's state and the host's (:class:`BoardStateCheck`).

    ``kind``: ``fault`` (the board is faulted; ``code`` is its fault code),
    ``enabled`` (the board is enabled while the host has it disabled: send ``E 0``),
    ``disabled`` (the board is disabled while the host has it enabled) or
    ``silent`` (no valid ``M`` line for ``monitor_timeout_s`` while enabled).
    """

    kind: str
    code: str
    text: str


class BoardStateCheck:
    """The host's half of the board-state rule: the state of every ``M`` line
    against what the host last sent. Pure: every call takes the time.

    The host tells it what it sent (:meth:`enable_sent`, :meth:`reset_sent`,
    :meth:`safe_state_sent`) and what the board said (:meth:`fault_line`,
    :meth:`monitor`); :meth:`monitor` and :meth:`poll` return the findings.

    * A faulted board is a ``fault`` finding (with the board's code) once per
      fault: after an ``F`` line or a finding, again only after an ``R`` -- or at
      every ``M`` line while the host has it enabled. ``M`` lines received within
      ``grace_s`` after an ``R`` are not taken as faulted (the board may not have
      read the ``R`` yet).
    * An enabled board while the host has it disabled is an ``enabled``
      finding; a disabled or faulted board while the host has it enabled, a
      ``disabled`` one (or a ``fault`` one). Neither is looked for within
      ``grace_s`` of a change of the host's enable state, an ``R`` or the safe
      state of a connection; after a finding the grace starts again, so a
      lasting disagreement is found again every ``grace_s``.
    * While the host has the board enabled, no valid ``M`` line for
      ``monitor_timeout_s`` is a ``silent`` finding (once per silence).
    """

    def __init__(self, *, grace_s: float = STATE_GRACE_S,
                 monitor_timeout_s: float = MONITOR_TIMEOUT_S) -> None:
        self.grace_s = grace_s
        self.monitor_timeout_s = monitor_timeout_s
        self.wanted_enabled = False
        self.board_state: BoardState | None = None
        self._quiet_until = -math.inf        # no enabled/disabled findings before
        self._reset_until = -math.inf        # no fault findings before
        self._fault_reported = False
        self._last_monitor_s: float | None = None
        self._enabled_since_s = -math.inf
        self._silent_reported = False

    def _quiet(self, now_s: float) -> None:
        self._quiet_until = now_s + self.grace_s

    def enable_sent(self, enabled: bool, now_s: float) -> None:
        """The host sent (or tried to send) ``E 1`` / ``E 0``."""
        if enabled != self.wanted_enabled:
            self._quiet(now_s)
            if enabled:
                self._enabled_since_s = now_s
                self._silent_reported = False
        self.wanted_enabled = enabled

    def safe_state_sent(self, now_s: float) -> None:
        """The host sent ``E 0``/``V 0`` by itself (a connection): its wish is unchanged."""
        self._quiet(now_s)

    def reset_sent(self, now_s: float) -> None:
        """The host sent ``R``: the board's fault, if any, is cleared from now."""
        self._fault_reported = False
        self._reset_until = now_s + self.grace_s
        self._quiet(now_s)

    def fault_line(self, code: str, now_s: float) -> None:
        """The board sent an ``F`` line (the host reports it itself)."""
        self._fault_reported = True

    def monitor(self, state: BoardState, now_s: float) -> list[StateFinding]:
        """A valid ``M`` line with the board's ``state``: the findings it makes."""
        self.board_state = state
        self._last_monitor_s = now_s
        self._silent_reported = False
        out: list[StateFinding] = []
        quiet = now_s < self._quiet_until
        if state.faulted:
            if now_s >= self._reset_until and (not self._fault_reported
                                               or (self.wanted_enabled and not quiet)):
                self._fault_reported = True
                out.append(StateFinding('fault', state.code,
                                        f'the board reports {state.code} in its monitor line'))
                if self.wanted_enabled:
                    self._quiet(now_s)
            return out
        if quiet:
            return out
        if state.enabled and not self.wanted_enabled:
            out.append(StateFinding('enabled', '', 'the board is enabled while the host has '
                                    'it disabled (a corrupted E 0?); E 0 sent'))
            self._quiet(now_s)
        elif not state.enabled and self.wanted_enabled:
            out.append(StateFinding('disabled', '', 'the board is disabled while the host has '
                                    'it enabled (a lost E 1, a restarted board or a '
                                    'reconnection)'))
            self._quiet(now_s)
        return out

    def poll(self, now_s: float) -> StateFinding | None:
        """The ``silent`` finding, if the monitor went quiet while enabled."""
        if not self.wanted_enabled or self._silent_reported:
            return None
        since = max(self._enabled_since_s, self._last_monitor_s or -math.inf)
        if now_s - since > self.monitor_timeout_s:
            self._silent_reported = True
            return StateFinding('silent', '', f'no valid monitor line from the board for '
                                f'{now_s - since:.3f} s while enabled (timeout '
                                f'{self.monitor_timeout_s} s)')
        return None


class OutputSchedule:
    """When the host writes ``R``, ``V`` and ``E`` (the host rules). Pure: the caller
    passes the time and writes what :meth:`due` returns, in order.

    * ``V`` when the value changes, before every ``E 1`` and at least every
      ``keepalive_s`` (the board watchdog's feed, also while disabled: ``V 0``);
    * ``E`` when the enable state changes -- so ``E 1`` only when arming or
      after a reset, never as a keep-alive -- and ``E 0`` again on a forced write;
    * ``R`` first, once after each fault the safety core cleared: a latched
      fault is cleared only by a reset, so the host resets the board too.
    """

    def __init__(self, keepalive_s: float = KEEPALIVE_PERIOD_S) -> None:
        self.keepalive_s = keepalive_s
        self._value = math.nan
        self._enabled: bool | None = None
        self._write_s = -math.inf
        self._faults_reset = 0

    def due(self, value_v: float, enabled: bool, *, faulted: bool, fault_count: int,
            now_s: float, force: bool = False) -> list[tuple[str, float | bool | None]]:
        """The writes due now: ``('R', None)``, ``('V', volts)``, ``('E', enabled)``."""
        out: list[tuple[str, float | bool | None]] = []
        reset = not faulted and fault_count != self._faults_reset
        if reset:
            self._faults_reset = fault_count
            out.append(('R', None))
        output = value_v if enabled else 0.0
        # a V always goes before an E 1: an R clears the board's watchdog feed
        enabling = enabled and self._enabled is not True
        keepalive = force or reset or enabling or now_s - self._write_s > self.keepalive_s
        if keepalive or output != self._value:
            out.append(('V', output))
        if enabled != self._enabled or (force and not enabled):
            out.append(('E', enabled))
        self._value, self._enabled = output, enabled
        if keepalive:
            self._write_s = now_s
        return out
