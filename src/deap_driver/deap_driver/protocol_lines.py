"""The lines of the board's serial protocol: limits, line types, checksums, parsers and formatters.

Pure functions only (no I/O). The protocol itself (framing, line formats, the board's and
the host's rules) is the docstring of :mod:`deap_driver.protocol`.
"""

from __future__ import annotations

import math
import re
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
