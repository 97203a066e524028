"""The acquisition board's amplifier watchdog, for the simulated bench.

On the real bench the board stands between the HV driver and the amplifier,
and its firmware (``firmware/core/safety.c``) zeroes and disables the
amplifier when no ``V`` line came for 500 ms while it was enabled: a driver
that dies (SIGKILL, a crash) or a link that goes silent leaves no high
voltage. The simulated bench has no board -- the HV driver's ``sim`` backend
writes the amplifier's input and enable wires itself -- so the plant runs the
same rule on those wires with :class:`AmplifierWatchdog`:

* a write of the input wire (V_sig) feeds it, whatever its value, as only a
  valid ``V`` line feeds the board's (the host writes V_sig at least every
  50 ms, before every enable and while disabled);
* a write of the enable line above its threshold enables the amplifier, a
  write below disables it; the edge from off to on starts a full period: on
  the serial link the host's ``V`` comes before its ``E 1`` in order, while two
  wire topics are matched and delivered each on its own (a subscriber that
  joins reads the latched enable at once, and the input wire's next write up
  to 50 ms later), so the edge stands for the ``V`` sent just before it;
* enabled and not fed for ``timeout_s``, it trips: the amplifier is disabled
  and its input taken as 0 V until the enable line is written on again, as
  the firmware needs a new ``E 1``.

The silence is counted on the plant's own ticks, each gap between two ticks
counting at most ``max_gap_s``: a plant that was not run (a stalled process,
the composed bench stalled as a whole) has not seen the writes that were
sent meanwhile, and must not blame the driver for them when it runs again.
A driver that is gone is detected within ``timeout_s`` of plant time.
"""

from __future__ import annotations

import math

from deap_common.checks import require_positive

#: The board's watchdog period (BOARD_WATCHDOG_MS in firmware/core/config.h) [s].
WATCHDOG_TIMEOUT_S = 0.5
#: At most this much of one gap between two plant ticks counts as silence [s].
MAX_TICK_GAP_S = 0.05


class AmplifierWatchdog:
    """The board's command watchdog on the amplifier wires (module docstring)."""

    def __init__(self, timeout_s: float = WATCHDOG_TIMEOUT_S,
                 max_gap_s: float = MAX_TICK_GAP_S) -> None:
        self.timeout_s = require_positive('timeout_s', timeout_s)
        self.max_gap_s = require_positive('max_gap_s', max_gap_s)
        self.enabled = False  #: the amplifier's enable as the board drives it
        self.silent_s = 0.0  #: plant time since the last feed [s]
        self.trips = 0  #: how many times it tripped
        self._last_tick_s: float | None = None

    def command(self) -> None:
        """A V_sig write arrived."""
        self.silent_s = 0.0

    def enable(self, on: bool) -> None:
        """An enable-line write arrived: on enables, off disables; the edge to on feeds it."""
        if on and not self.enabled:
            self.silent_s = 0.0
        self.enabled = bool(on)

    def tick(self, now_s: float) -> bool:
        """The plant ticks at ``now_s`` (monotonic [s]); True when the watchdog trips now."""
        if not math.isfinite(now_s):
            raise ValueError(f'now_s must be finite, got {now_s!r}')
        if self._last_tick_s is not None:
            self.silent_s += min(max(now_s - self._last_tick_s, 0.0), self.max_gap_s)
        self._last_tick_s = now_s
        if self.enabled and self.silent_s > self.timeout_s:
            self.enabled = False
            self.trips += 1
            return True
        return False


__all__ = ['AmplifierWatchdog', 'MAX_TICK_GAP_S', 'WATCHDOG_TIMEOUT_S']
