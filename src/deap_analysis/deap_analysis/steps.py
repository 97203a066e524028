"""Find the steps of a set-point staircase (the paper's Figs. 8 and 9).

The set point is a piecewise-constant signal, published on change or at a fixed rate.
A step is a change of its value by more than ``min_step_n`` that then holds for at least
``min_hold_s``; changes that do not hold that long (a ramp, a quick correction) are
merged into the next step that does, which then starts from the last level that held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Step:
    """One step of the set point: from ``from_n`` to ``to_n`` at ``t_start_s``."""

    index: int
    t_start_s: float
    t_end_s: float  #: the next step's start, or the end of the data
    from_n: float
    to_n: float

    @property
    def size_n(self) -> float:
        """Signed step size ``to_n - from_n`` [N]."""
        return self.to_n - self.from_n

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


def detect_steps(
    t_s: np.ndarray,
    setpoint_n: np.ndarray,
    *,
    min_step_n: float = 1e-6,
    min_hold_s: float = 0.0,
    t_end_s: float | None = None,
) -> list[Step]:
    """Return the steps of a staircase set point.

    Args:
        t_s: Sample times, sorted [s].
        setpoint_n: Set point at each time [N].
        min_step_n: Smallest change that counts as a step [N].
        min_hold_s: Shortest time a new level must hold to count [s].
        t_end_s: End of the last step (e.g. the end of the force data); default the last
            set-point sample.

    Raises:
        ValueError: Inputs of different lengths, unsorted times, or bad thresholds.
    """
    t_s = np.asarray(t_s, dtype=float)
    sp = np.asarray(setpoint_n, dtype=float)
    if t_s.shape != sp.shape or t_s.ndim != 1:
        raise ValueError(f't_s and setpoint_n must be 1-D of equal length, got {t_s.shape} and {sp.shape}')
    if not (min_step_n > 0 and np.isfinite(min_step_n)):
        raise ValueError(f'min_step_n must be positive and finite, got {min_step_n}')
    if not (min_hold_s >= 0 and np.isfinite(min_hold_s)):
        raise ValueError(f'min_hold_s must be >= 0 and finite, got {min_hold_s}')
    if len(t_s) < 2:
        return []
    if np.any(np.diff(t_s) < 0):
        raise ValueError('t_s must be sorted')
    end = float(t_s[-1]) if t_end_s is None else float(t_end_s)

    finite = np.isfinite(sp)
    t_s, sp = t_s[finite], sp[finite]
    changes = np.flatnonzero(np.abs(np.diff(sp)) > min_step_n) + 1
    # Level k holds from its change until the next one (or the end).
    starts = np.concatenate(([0], changes))
    holds_until = np.concatenate((t_s[changes], [end]))
    steps: list[Step] = []
    level = float(sp[0])  # the last level that held
    for k in range(1, len(starts)):
        i = starts[k]
        t0 = float(t_s[i])
        held = holds_until[k] - t0
        if held < min_hold_s and k < len(starts) - 1:
            continue
        new = float(sp[i])
        if abs(new - level) <= min_step_n:
            continue
        if steps:
            last = steps[-1]
            steps[-1] = Step(last.index, last.t_start_s, t0, last.from_n, last.to_n)
        steps.append(Step(len(steps), t0, end, level, new))
        level = new
    return steps
