"""Serial line protocol of the DEAP bench acquisition board.

Pure functions and classes only (no I/O): the serial backends and the fake
board (`deap_driver.fake_board`) both use them. This module is the protocol's
text and its names; they live in `protocol_lines` (limits, line types, parsers
and formatters), `protocol_streams` (the framer and the stream decoders) and
`protocol_host` (the host's state check and output schedule).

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

from .protocol_host import BoardStateCheck, OutputSchedule, StateFinding
from .protocol_lines import (
    DEFAULT_BAUDRATE,
    DISABLED,
    ENABLED,
    KEEPALIVE_PERIOD_S,
    MAX_COMMAND_MV,
    MAX_LINE_BYTES,
    MONITOR_TIMEOUT_S,
    STATE_GRACE_S,
    BoardMode,
    BoardState,
    EnableCommand,
    FaultLine,
    InfoLine,
    MonitorLine,
    RawLoadCellSample,
    Reject,
    Rejected,
    ResetCommand,
    VoltageCommand,
    checksum,
    format_enable_command,
    format_fault_line,
    format_info_line,
    format_load_cell_line,
    format_monitor_line,
    format_reset_command,
    format_voltage_command,
    frame,
    millivolts_of,
    parse_amplifier_command,
    parse_amplifier_line,
    parse_load_cell_line,
)
from .protocol_streams import AmplifierStreamDecoder, LineFramer, LoadCellStreamDecoder

__all__ = [
    'DEFAULT_BAUDRATE', 'DISABLED', 'ENABLED', 'KEEPALIVE_PERIOD_S', 'MAX_COMMAND_MV', 'MAX_LINE_BYTES',
    'MONITOR_TIMEOUT_S', 'STATE_GRACE_S', 'AmplifierStreamDecoder', 'BoardMode', 'BoardState', 'BoardStateCheck',
    'EnableCommand', 'FaultLine', 'InfoLine', 'LineFramer', 'LoadCellStreamDecoder', 'MonitorLine',
    'OutputSchedule', 'RawLoadCellSample', 'Reject', 'Rejected', 'ResetCommand', 'StateFinding', 'VoltageCommand',
    'checksum', 'format_enable_command', 'format_fault_line', 'format_info_line', 'format_load_cell_line',
    'format_monitor_line', 'format_reset_command', 'format_voltage_command', 'frame', 'millivolts_of',
    'parse_amplifier_command', 'parse_amplifier_line', 'parse_load_cell_line',
]
