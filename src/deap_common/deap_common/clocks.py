"""Moving a time between the monotonic clock and a ROS clock (no rclpy).

The drivers keep their times on ``time.monotonic()``; message stamps are on
a node's ROS clock. A time moves from one to the other by its age, through
a pair of readings of the two clocks taken at one instant
(:func:`read_clock_pair`): :func:`clock_stamp_ns` puts a monotonic time on
the other clock (the plant's stamp of a bridge sample), and
:func:`monotonic_stamp_s` takes a stamp back (the ``sim`` load cell).

rclpy's ``Clock.now()`` takes tens of microseconds on a busy machine and is
sometimes preempted or interrupted by a garbage collection for milliseconds;
read next to ``time.monotonic()`` without care, the pair is then that far
off, and so is every time moved through it. :func:`read_clock_pair` reads
again when that happened.
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: A pair whose monotonic readings around the other clock's are further apart than
#: this was interrupted, and is read again [s].
CLOCK_PAIR_BRACKET_S = 50e-6
#: Readings of a pair at most; the one with the narrowest bracket is kept.
CLOCK_PAIR_TRIES = 3


def read_clock_pair(clock_ns: Callable[[], int],
                    monotonic: Callable[[], float] = time.monotonic) -> tuple[float, int]:
    """``monotonic()`` [s] and ``clock_ns()`` [ns], e.g. a node's ROS clock, read at one instant.

    The other clock is read between two monotonic readings; the first is
    returned (``Clock.now()`` reads its clock first, then builds its
    result). When the two are more than :data:`CLOCK_PAIR_BRACKET_S` apart,
    the pair is read again, up to :data:`CLOCK_PAIR_TRIES` times, and the
    one with the narrowest bracket is kept.
    """
    best_s, best_ns, best_gap_s = 0.0, 0, float('inf')
    for _ in range(CLOCK_PAIR_TRIES):
        before_s = monotonic()
        now_ns = clock_ns()
        gap_s = monotonic() - before_s
        if gap_s < best_gap_s:
            best_s, best_ns, best_gap_s = before_s, now_ns, gap_s
        if gap_s <= CLOCK_PAIR_BRACKET_S:
            break
    return best_s, best_ns


def clock_stamp_ns(time_s: float, now_s: float, clock_now_ns: int) -> int:
    """A monotonic time ``time_s`` [s] on the other clock of a pair [ns]: it keeps its age.

    ``now_s`` (monotonic) and ``clock_now_ns`` are a pair (:func:`read_clock_pair`);
    the result is ``clock_now_ns`` less ``now_s - time_s``.
    """
    return clock_now_ns - round((now_s - time_s) * 1e9)


def monotonic_stamp_s(stamp_ns: int, clock_now_ns: int, now_s: float) -> float:
    """A stamp [ns] on the other clock of a pair as a monotonic time [s]; inverts clock_stamp_ns.

    ``clock_now_ns`` and ``now_s`` (monotonic) are a pair; the result is
    ``now_s`` less the stamp's age ``clock_now_ns - stamp_ns``. A stamp after
    ``clock_now_ns`` (a sample is not from the future) is ``now_s``, and so
    is an unset one (0: a sender that does not stamp).
    """
    if stamp_ns <= 0 or stamp_ns >= clock_now_ns:
        return now_s
    return now_s - (clock_now_ns - stamp_ns) * 1e-9


__all__ = ['CLOCK_PAIR_BRACKET_S', 'CLOCK_PAIR_TRIES', 'clock_stamp_ns', 'monotonic_stamp_s',
           'read_clock_pair']
