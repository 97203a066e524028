"""What one pass over a bag keeps of its signals (:mod:`.run_stream`).

* :class:`SetpointChanges`: a set point reduced to its changes (zero-order hold: the
  same steps, :func:`~.steps.detect_steps`, as every sample);
* :class:`Window`: the samples of a signal from a moving start on (the step in hand);
* :class:`Envelope`: a signal for a figure, the least and the largest sample of each
  block, at most a given number of points whatever its length.
"""

from __future__ import annotations

import math

import numpy as np


class OutOfOrder(Exception):
    """Samples came before a time the pass had already let go of."""


class SetpointChanges:
    """The finite samples of a set point where it differs from the one before, and the last one."""

    def __init__(self) -> None:
        self._t: list[np.ndarray] = []
        self._v: list[np.ndarray] = []
        self._last: tuple[float, float] | None = None   # the last finite sample, if not kept
        self.last_t_s = -math.inf   #: time of the last sample, finite or not [s]
        self.count = 0              #: finite samples seen

    def add(self, t_s: np.ndarray, value: np.ndarray) -> None:
        if len(t_s):
            self.last_t_s = max(self.last_t_s, float(t_s[-1]))
        finite = np.isfinite(value)
        t_s, value = t_s[finite], np.asarray(value[finite], dtype=float)
        if not len(t_s):
            return
        self.count += len(t_s)
        before = self._kept_value()
        prev = np.concatenate(([before if before is not None else np.nan], value[:-1]))
        change = value != prev
        if before is None:
            change[0] = True
        self._t.append(t_s[change])
        self._v.append(value[change])
        self._last = (float(t_s[-1]), float(value[-1])) if not change[-1] else None

    def _kept_value(self) -> float | None:
        if self._last is not None:
            return self._last[1]
        for v in reversed(self._v):
            if len(v):
                return float(v[-1])
        return None

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(times [s], values) of the changes and of the last sample."""
        t = np.concatenate(self._t) if self._t else np.empty(0)
        v = np.concatenate(self._v) if self._v else np.empty(0)
        if self._last is not None:
            t, v = np.append(t, self._last[0]), np.append(v, self._last[1])
        return t, v


class Window:
    """A signal's samples (sorted time, value) from :meth:`drop_before`'s time on."""

    def __init__(self) -> None:
        self._parts: list[tuple[np.ndarray, np.ndarray]] = []
        self._from_s = -math.inf
        self.seen = False   #: any sample was added

    def add(self, t_s: np.ndarray, value: np.ndarray) -> None:
        if not len(t_s):
            return
        if float(t_s.min()) < self._from_s:
            raise OutOfOrder(f'a sample at {float(t_s.min()):.6f} s after the pass moved on from '
                             f'{self._from_s:.6f} s')
        self.seen = True
        self._parts.append((np.asarray(t_s, dtype=float), np.asarray(value, dtype=float)))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self._parts) != 1:
            t = np.concatenate([p[0] for p in self._parts]) if self._parts else np.empty(0)
            v = np.concatenate([p[1] for p in self._parts]) if self._parts else np.empty(0)
            order = np.argsort(t, kind='stable')
            self._parts = [(t[order], v[order])]
        return self._parts[0]

    def drop_before(self, t_s: float) -> None:
        """Let go of the samples before ``t_s``; a later one before it is :class:`OutOfOrder`."""
        t, v = self.arrays()
        keep = int(np.searchsorted(t, t_s, side='left'))
        self._parts = [(t[keep:], v[keep:])]
        self._from_s = max(self._from_s, t_s)


class Envelope:
    """At most ``points`` samples of a signal of ``count`` samples: the least and the largest
    of each block of ``ceil(2 count / points)`` samples (all of them when that is 1)."""

    def __init__(self, count: int, points: int) -> None:
        self.block = max(1, math.ceil(2 * count / points)) if points > 0 else 1
        self._out: list[tuple[np.ndarray, np.ndarray]] = []
        self._carry = (np.empty(0), np.empty(0))

    def add(self, t_s: np.ndarray, value: np.ndarray) -> None:
        t = np.concatenate((self._carry[0], t_s))
        v = np.concatenate((self._carry[1], np.asarray(value, dtype=float)))
        b = self.block
        m = len(t) // b
        if b == 1 or m == 0:
            if b == 1:
                self._out.append((t, v))
                t, v = t[:0], v[:0]
            self._carry = (t, v)
            return
        rows = v[:m * b].reshape(m, b)
        lo = np.argmin(np.where(np.isnan(rows), np.inf, rows), axis=1)
        hi = np.argmax(np.where(np.isnan(rows), -np.inf, rows), axis=1)
        base = np.arange(m) * b
        idx = np.sort(np.stack((base + np.minimum(lo, hi), base + np.maximum(lo, hi)), axis=1), axis=1).ravel()
        self._out.append((t[idx], v[idx]))
        self._carry = (t[m * b:], v[m * b:])

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(times [s], {'value': values}) of the envelope and of the samples not yet in a block."""
        parts = self._out + [self._carry]
        return np.concatenate([p[0] for p in parts]), {'value': np.concatenate([p[1] for p in parts])}
