"""When each message of a bag is due in a replay (no rclpy).

A replay maps bag time (receive time, ``log_time``) to the player's clock (monotonic,
ns)::

    due_ns = anchor_wall_ns + (log_time_ns - anchor_log_ns) / rate

:class:`PlaybackClock` holds that map and re-anchors it when the rate changes mid-replay
(the bag position at that instant is kept, so nothing jumps). :class:`Playback` walks
a :class:`deap_bag.BagReader` through the window ``[start + start_offset_s,
start + start_offset_s + duration_s)`` of the selected topics and hands out the messages
whose due time has come (:meth:`Playback.due`); the player node calls it from a timer.
With ``loop`` the window starts again: pass *k* + 1 is anchored where pass *k* would
have reached the window's end, ``(window_end - window_start) / rate`` after it started
(``window_end`` is the last message's time when ``duration_s`` is 0).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator

from deap_bag.reader import BagReader, RawMessage


def _check_rate(rate: float) -> float:
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (
            math.isfinite(rate) and rate > 0):
        raise ValueError(f'rate must be a positive finite number, got {rate!r}')
    return float(rate)


class PlaybackClock:
    """Bag time -> player time, ``due = anchor_wall + (log - anchor_log) / rate``."""

    def __init__(self, rate: float, anchor_log_ns: int, anchor_wall_ns: int) -> None:
        self.rate = _check_rate(rate)
        self.anchor_log_ns = int(anchor_log_ns)
        self.anchor_wall_ns = int(anchor_wall_ns)

    def due_ns(self, log_time_ns: int) -> int:
        """Player time at which the message received at ``log_time_ns`` is published."""
        return self.anchor_wall_ns + round((log_time_ns - self.anchor_log_ns) / self.rate)

    def bag_time_ns(self, wall_ns: int) -> int:
        """Bag time the replay has reached at player time ``wall_ns``."""
        return self.anchor_log_ns + round((wall_ns - self.anchor_wall_ns) * self.rate)

    def set_rate(self, rate: float, wall_ns: int) -> None:
        """Change the rate at player time ``wall_ns`` without a jump in bag time."""
        rate = _check_rate(rate)
        self.anchor_log_ns = self.bag_time_ns(wall_ns)
        self.anchor_wall_ns = int(wall_ns)
        self.rate = rate


class Playback:
    """The messages of a window of a bag, handed out when due.

    Args:
        reader: The open bag.
        topics: Topics to play; None or empty plays all.
        rate: Speed factor (2 = twice as fast).
        start_offset_s: Bag time to skip from the first message [s].
        duration_s: Bag time to play from there [s]; 0 plays to the end.
        loop: Start the window again after its end.

    Raises:
        ValueError: A bad number, or a topic not in the bag.
    """

    def __init__(self, reader: BagReader, *, topics: Collection[str] | None = None,
                 rate: float = 1.0, start_offset_s: float = 0.0, duration_s: float = 0.0,
                 loop: bool = False) -> None:
        for name, value in (('start_offset_s', start_offset_s), ('duration_s', duration_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self._rate = _check_rate(rate)
        self.reader = reader
        self.topics = list(topics) if topics else sorted(reader.topics)
        unknown = sorted(set(self.topics) - set(reader.topics))
        if unknown:
            raise ValueError(f'topics {unknown} are not in bag {reader.path} '
                             f'(it has {sorted(reader.topics)})')
        self.loop = bool(loop)
        first = reader.start_ns or 0
        self.window_start_ns = first + round(start_offset_s * 1e9)
        self.window_stop_ns: int | None = (
            self.window_start_ns + round(duration_s * 1e9) if duration_s > 0 else None)
        self.clock: PlaybackClock | None = None
        self.published = 0
        self.passes = 0
        self._iter: Iterator[RawMessage] | None = None
        self._next: RawMessage | None = None
        self._last_log_ns: int | None = None
        self.finished = False

    @property
    def rate(self) -> float:
        return self._rate

    def _messages(self) -> Iterator[RawMessage]:
        return self.reader.iter_raw(self.topics, start_ns=self.window_start_ns,
                                    stop_ns=self.window_stop_ns)

    def start(self, now_ns: int) -> None:
        """Begin the first pass at player time ``now_ns``."""
        self.clock = PlaybackClock(self._rate, self.window_start_ns, now_ns)
        self._begin_pass()

    def _begin_pass(self) -> None:
        self._iter = self._messages()
        self._next = next(self._iter, None)
        if self._next is None:
            self.finished = True  # an empty window: nothing to play, even when looping
        else:
            self.passes += 1

    def set_rate(self, rate: float, now_ns: int) -> None:
        """Change the speed; takes effect from ``now_ns`` on."""
        self._rate = _check_rate(rate)
        if self.clock is not None:
            self.clock.set_rate(rate, now_ns)

    def bag_time_ns(self, now_ns: int) -> int:
        """The bag time the replay stands at, at player time ``now_ns`` (for ``/clock``): the
        window's start before :meth:`start`, never past the next message not yet handed out
        (so it does not run ahead and fall back), the last message's receive time once finished.
        It only moves forward within a pass."""
        if self.clock is None:
            return self.window_start_ns
        if self.finished or self._next is None:
            return self._last_log_ns if self._last_log_ns is not None else self.window_start_ns
        return min(self.clock.bag_time_ns(now_ns), self._next.log_time_ns)

    def next_due_ns(self) -> int | None:
        """Player time of the next message, None when finished or not started."""
        if self.clock is None or self._next is None:
            return None
        return self.clock.due_ns(self._next.log_time_ns)

    def due(self, now_ns: int) -> list[RawMessage]:
        """The messages due at or before player time ``now_ns``, in bag order."""
        if self.clock is None:
            raise RuntimeError('Playback.start() was not called')
        out: list[RawMessage] = []
        clock = self.clock
        while self._next is not None and clock.due_ns(self._next.log_time_ns) <= now_ns:
            out.append(self._next)
            self._last_log_ns = self._next.log_time_ns
            self._next = next(self._iter, None)
            if self._next is None:
                self._end_pass()
        self.published += len(out)
        return out

    def _end_pass(self) -> None:
        if not self.loop:
            self.finished = True
            return
        clock = self.clock
        end_ns = self.window_stop_ns if self.window_stop_ns is not None else self._last_log_ns
        clock.anchor_wall_ns = clock.due_ns(end_ns)
        clock.anchor_log_ns = self.window_start_ns
        self._begin_pass()


__all__ = ['Playback', 'PlaybackClock']
