"""The sample period h of a law, from the load-cell stamps.

Every law runs one step per load-cell sample and takes h from the stamps:

* the first step after construction or a reset has no period (h = 0: no
  derivative, no integration);
* a stamp that does not advance (a duplicate or an out-of-order sample) is
  no step at all: the law returns its previous output and changes nothing;
* a gap longer than ``OutputLimits.max_dt_s`` re-synchronises the law: the
  step is taken as a first one (h = 0), continuing from the last command.
"""

from __future__ import annotations


class SampleClock:
    """h of each step from the stamps of the samples the law accepted (module docstring)."""

    __slots__ = ('_last_stamp_s',)

    def __init__(self) -> None:
        self._last_stamp_s: float | None = None

    def reset(self) -> None:
        """Forget the last stamp: the next step is a first step."""
        self._last_stamp_s = None

    def period_s(self, stamp_s: float, max_dt_s: float) -> float | None:
        """h of a step on a sample stamped ``stamp_s`` [s].

        Returns:
            None if the stamp does not advance (hold the last output);
            0.0 for a step without a usable previous sample (the first, or
            after a gap longer than ``max_dt_s``); else h > 0.
        """
        last_s = self._last_stamp_s
        if last_s is None:
            return 0.0
        dt_s = stamp_s - last_s
        if not dt_s > 0.0:
            return None
        if dt_s > max_dt_s:
            return 0.0
        return dt_s

    def accept(self, stamp_s: float) -> None:
        """The law took a step on the sample stamped ``stamp_s`` [s]."""
        self._last_stamp_s = stamp_s
