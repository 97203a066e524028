"""The firmware core's amplifier link in Python: what the board does with ``V``, ``E`` and ``R``.

:class:`BoardCore` holds the board's state (output, enable, latched fault), its watchdog,
its over-current and over-voltage trips and its slew limit, one 1 ms tick at a time, and
writes the lines the firmware writes (banner, ``M`` monitor lines, ``F`` fault lines). The
fake amplifier (:mod:`.fake_amplifier`) runs it on a pty; the firmware tests hold the C
core to it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from deap_driver.protocol import (
    DISABLED,
    ENABLED,
    BoardMode,
    BoardState,
    EnableCommand,
    Rejected,
    ResetCommand,
    VoltageCommand,
    format_fault_line,
    format_info_line,
    frame,
)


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
