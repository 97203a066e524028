"""How many fixed steps a simulation runs per timer tick so that it keeps wall-clock time.

A 1 kHz ROS timer on a busy machine fires late, and rcl skips the periods it
missed. A plant stepped once per tick then runs slower than the world it
simulates, and falls behind the stamps the load cell puts on its samples
(wall-clock time); a controller integrating over those stamps sees its
command act for less time than it computed. :class:`WallClockStepper` says
how many steps are due at each tick instead (at least one, at most
``max_steps``; beyond that the simulated time falls behind, and
:attr:`lagged_steps` counts by how much), and when the last of them was due
(:attr:`WallClockStepper.last_step_s`): the time the plant's output sample
is from, which a tick running several catch-up steps publishes late.
"""

from __future__ import annotations

import math

from deap_common.checks import require_positive


class WallClockStepper:
    """Steps due per tick for a fixed step ``dt_s`` kept on a monotonic clock."""

    def __init__(self, dt_s: float, max_steps: int) -> None:
        self.dt_s = require_positive('dt_s', dt_s)
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f'max_steps must be an int >= 1, got {max_steps!r}')
        self.max_steps = max_steps
        self.steps = 0  #: steps handed out so far
        self.lagged_steps = 0  #: steps dropped because a stall was longer than ``max_steps``
        self._t0_s: float | None = None

    @property
    def behind_s(self) -> float:
        """How far the simulated time is behind the clock because of dropped steps [s]."""
        return self.lagged_steps * self.dt_s

    @property
    def last_step_s(self) -> float | None:
        """When the last step handed out was due, on the clock of ``now_s`` [s]; None before any.

        The end of that step: the time its output is from. It is never after
        the tick that ran it, and a tick running several steps gets the time of
        the last, one ``dt_s`` after the one before; steps dropped by a stall
        longer than ``max_steps`` count as time gone by (the world did not wait).
        """
        if self._t0_s is None:
            return None
        return self._t0_s + (self.steps + self.lagged_steps) * self.dt_s

    def due(self, now_s: float) -> int:
        """The steps to run at a tick at ``now_s``; the first tick is step 1.

        A tick on time runs one step; a late tick runs the steps due since the
        last, up to ``max_steps``. A tick that comes early (before its step is
        due, as when an earlier tick came later in its period) runs one step
        too, and the clock's phase moves back to that tick, so that no step is
        ever due after the tick that runs it.
        """
        if not math.isfinite(now_s):
            raise ValueError(f'now_s must be finite, got {now_s!r}')
        if self._t0_s is None:
            self._t0_s = now_s - self.dt_s
        # (a millionth of a step of slack: a tick exactly on a step's time is not early)
        due = (math.floor((now_s - self._t0_s) / self.dt_s + 1e-6)
               - self.steps - self.lagged_steps)
        if due > self.max_steps:
            self.lagged_steps += due - self.max_steps
            due = self.max_steps
        if due < 1:
            due = 1
            self._t0_s = now_s - (self.steps + self.lagged_steps + 1) * self.dt_s
        self.steps += due
        return due


__all__ = ['WallClockStepper']
