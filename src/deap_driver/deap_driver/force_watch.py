"""Signatures in the load-cell force that the HV safety core watches (no rclpy, no clock).

Two detectors, each fed one force sample at a time with the time it was taken
(the sample's stamp), so that a backlog delivered at once keeps its spacing:

* :class:`StepDetector` -- a **persistent step**: the mean force over the
  last ``window_s`` against the mean over the ``reference_s`` before it. A
  dielectric breakdown shorts the electrodes, the electrostatic force (Eq. 13)
  vanishes and the force at the load cell steps to a new level that stays;
  the clamp and load-cell mode then rings around that level. A ring alone
  has no step: its mean over a reference window of one ring period is its
  centre, and the short window's mean swings by at most about its amplitude
  (``sin(pi f W) / (pi f W)`` of it: 0.94 for the 40 Hz mode and a 5 ms
  window), where the spread max - min of a short window swings by twice its
  amplitude.
* :class:`OscillationDetector` -- a **sustained oscillation**: the force
  high-passed at ``highpass_hz`` (first order), its mean square averaged
  over ``window_s`` (first order), and the RMS above ``rms_threshold_n``
  for longer than ``persist_s``. The step response of a set-point change
  passes the high-pass for a few tens of milliseconds and is gone well
  before a persistence of a second; a ring that grows (or holds) is not.
  It reports the ring's amplitude (``sqrt(2)`` times the RMS) and its
  frequency (the rate of upward zero crossings of the high-passed force).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

#: Largest stamp step a detector integrates over [s]; a longer gap (a lost backlog) counts as this.
MAX_STEP_S = 0.01


class StepDetector:
    """Mean of the last ``window_s`` against the mean of the ``reference_s`` before it."""

    def __init__(self, window_s: float, reference_s: float) -> None:
        if not (window_s > 0.0 and reference_s > 0.0):
            raise ValueError(f'window_s and reference_s must be > 0, got {window_s}, {reference_s}')
        self.window_s = float(window_s)
        self.reference_s = float(reference_s)
        self._recent: deque[tuple[float, float]] = deque()
        self._reference: deque[tuple[float, float]] = deque()
        self._recent_sum = 0.0
        self._reference_sum = 0.0
        self._since_s: float | None = None  # first stamp of the present unbroken stream

    def clear(self) -> None:
        """Forget every sample (after a reset, or a gap in the stream)."""
        self._recent.clear()
        self._reference.clear()
        self._recent_sum = self._reference_sum = 0.0
        self._since_s = None

    def add(self, stamp_s: float, force_n: float) -> float | None:
        """Add a sample; return |mean(recent) - mean(reference)| [N], or None until both are full."""
        recent, reference = self._recent, self._reference
        if recent and stamp_s - recent[-1][0] > self.reference_s:
            self.clear()  # a gap longer than the reference: the windows would mix two streams
        if self._since_s is None:
            self._since_s = stamp_s
        recent.append((stamp_s, force_n))
        self._recent_sum += force_n
        split = stamp_s - self.window_s
        while recent and recent[0][0] <= split:
            sample = recent.popleft()
            self._recent_sum -= sample[1]
            reference.append(sample)
            self._reference_sum += sample[1]
        horizon = split - self.reference_s
        while reference and reference[0][0] <= horizon:
            self._reference_sum -= reference.popleft()[1]
        if not reference or stamp_s - self._since_s < self.window_s + self.reference_s:
            return None
        return abs(self._recent_sum / len(recent) - self._reference_sum / len(reference))


@dataclass(frozen=True)
class Oscillation:
    """A sustained oscillation: amplitude [N], frequency [Hz] and how long it has lasted [s]."""

    amplitude_n: float
    frequency_hz: float
    duration_s: float


class OscillationDetector:
    """High-passed force, its RMS over ``window_s``, above ``rms_threshold_n`` for ``persist_s``."""

    def __init__(self, rms_threshold_n: float, window_s: float, persist_s: float,
                 highpass_hz: float = 5.0) -> None:
        for name, value in (('rms_threshold_n', rms_threshold_n), ('window_s', window_s),
                            ('persist_s', persist_s), ('highpass_hz', highpass_hz)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        self.rms_threshold_n = float(rms_threshold_n)
        self.window_s = float(window_s)
        self.persist_s = float(persist_s)
        self._hp_tau_s = 1.0 / (2.0 * math.pi * highpass_hz)
        self._last_stamp_s: float | None = None
        self._lowpass_n = 0.0
        self._mean_square = 0.0
        self._positive = False
        self._crossings: deque[float] = deque()
        self._above_since_s: float | None = None

    @property
    def rms_n(self) -> float:
        """RMS of the high-passed force over the last ``window_s`` or so [N]."""
        return math.sqrt(self._mean_square)

    def frequency_hz(self) -> float:
        """The rate of upward zero crossings over the last second [Hz] (NaN with fewer than 2)."""
        c = self._crossings
        if len(c) < 2 or c[-1] <= c[0]:
            return math.nan
        return (len(c) - 1) / (c[-1] - c[0])

    def hold(self) -> None:
        """Restart the persistence count (the output is not live: no oscillation is to blame)."""
        self._above_since_s = None

    def add(self, stamp_s: float, force_n: float, live: bool = True) -> Oscillation | None:
        """Add a sample; return the oscillation once it has persisted ``persist_s`` while ``live``."""
        last = self._last_stamp_s
        self._last_stamp_s = stamp_s
        if last is None:
            self._lowpass_n = force_n
            return None
        dt = min(max(stamp_s - last, 0.0), MAX_STEP_S)
        if dt > 0.0:
            self._lowpass_n += (force_n - self._lowpass_n) * -math.expm1(-dt / self._hp_tau_s)
        high = force_n - self._lowpass_n
        if dt > 0.0:
            self._mean_square += (high * high - self._mean_square) * -math.expm1(-dt / self.window_s)
        # upward zero crossings, with a hysteresis of a quarter of the threshold against noise
        band = 0.25 * self.rms_threshold_n
        if self._positive and high < -band:
            self._positive = False
        elif not self._positive and high > band:
            self._positive = True
            self._crossings.append(stamp_s)
        while self._crossings and self._crossings[0] < stamp_s - 1.0:
            self._crossings.popleft()
        if not live or self._mean_square <= self.rms_threshold_n ** 2:
            self._above_since_s = None
            return None
        if self._above_since_s is None:
            self._above_since_s = stamp_s
        duration = stamp_s - self._above_since_s
        if duration < self.persist_s:
            return None
        return Oscillation(math.sqrt(2.0) * self.rms_n, self.frequency_hz(), duration)
