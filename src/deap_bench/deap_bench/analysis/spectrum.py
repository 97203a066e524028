"""The dominant oscillation of a force record, from its spectrum, and whether it stands clear of the noise.

:func:`dominant_peak` resamples the record onto a uniform grid (the bag's receive
times jitter), removes its linear trend, applies a Hann window and takes the
periodogram. Under noise alone every periodogram bin is, to a good approximation, an
exponentially distributed variable about the local noise density, so the largest of
``n`` bins exceeds ``ln(n / p)`` times that density with probability ``p``. The local
noise density at bin ``k`` (a local maximum of the periodogram within two bins) is the median of the bins in ``[k/2, 2k]`` (at least 8 of
them, the bin itself and its two neighbours on each side left out) divided by ln 2
(the median of an exponential variable over its mean): it follows a coloured floor (a
loop shaping the noise, a slow trend) as well as a white one. The peak is *clear*
when its ratio to that density exceeds ``ln(n / false_alarm)``; its frequency is
refined on a 16× zero-padded spectrum (parabolic interpolation of the three bins
about the maximum).

Only frequencies with at least ``min_cycles`` periods in the record are searched, so a
slow drift does not count as an oscillation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import detrend
from scipy.signal.windows import hann

_PAD = 16


@dataclass(frozen=True)
class SpectralPeak:
    """The largest spectral peak of a record relative to its local noise floor.

    Attributes:
        frequency_hz: the peak's frequency, refined [Hz] (NaN if none was searched).
        peak_to_floor: the peak bin over the local noise density [-].
        threshold: what ``peak_to_floor`` must exceed to be clear, ln(bins / false alarm) [-].
        amplitude: amplitude of the least-squares sinusoid at ``frequency_hz`` [unit of the record].
    """

    frequency_hz: float
    peak_to_floor: float
    threshold: float
    amplitude: float

    @property
    def clear(self) -> bool:
        """The peak stands clear of the noise floor."""
        return bool(self.peak_to_floor > self.threshold)


NO_PEAK = SpectralPeak(math.nan, math.nan, math.inf, 0.0)


def _uniform(t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    dt = float(np.median(np.diff(t_s)))
    n = int(math.floor((t_s[-1] - t_s[0]) / dt)) + 1
    grid = t_s[0] + dt * np.arange(n)
    return grid, np.interp(grid, t_s, x), dt


def dominant_peak(t_s: np.ndarray, x: np.ndarray, *, min_cycles: float = 2.0, max_hz: float | None = None,
                  false_alarm: float = 1e-3) -> SpectralPeak:
    """The largest peak-to-floor peak of ``x(t)`` between ``min_cycles`` / duration and ``max_hz`` (module doc).

    Args:
        t_s: sorted sample times [s].
        x: the record (e.g. force minus set point).
        min_cycles: fewest periods of a searched frequency in the record.
        max_hz: highest searched frequency (default the Nyquist frequency).
        false_alarm: probability that noise alone gives a clear peak.

    Returns:
        :data:`NO_PEAK` for a record too short to hold ``min_cycles`` periods at 16 samples.
    """
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    keep = np.isfinite(t_s) & np.isfinite(x)
    t_s, x = t_s[keep], x[keep]
    if len(t_s) < 16 or not t_s[-1] > t_s[0]:
        return NO_PEAK
    grid, y, dt = _uniform(t_s, x)
    n = len(y)
    y = detrend(y, type='linear')
    w = hann(n, sym=False)
    power = np.abs(np.fft.rfft(y * w)) ** 2
    freqs = np.fft.rfftfreq(n, dt)
    duration = n * dt
    k_lo = max(1, int(math.ceil(min_cycles / duration / freqs[1])))
    k_hi = len(freqs) - 2 if max_hz is None else min(len(freqs) - 2, int(max_hz / freqs[1]))
    if k_hi < k_lo:
        return NO_PEAK
    ratios = np.zeros(k_hi - k_lo + 1)
    for i, k in enumerate(range(k_lo, k_hi + 1)):
        if power[k] < np.max(power[max(1, k - 2):k + 3]):
            continue  # not a local maximum: a flank, not a peak
        lo, hi = max(1, k // 2), min(len(power), max(2 * k, k + 8) + 1)
        neighbours = np.r_[power[lo:max(lo, k - 2)], power[k + 3:hi]]
        floor = float(np.median(neighbours)) / math.log(2.0) if len(neighbours) >= 4 else math.nan
        ratios[i] = power[k] / floor if floor > 0 else (math.inf if power[k] > 0 else 0.0)
    if not np.any(np.isfinite(ratios) | np.isinf(ratios)):
        return NO_PEAK
    i = int(np.nanargmax(ratios))
    k = k_lo + i
    threshold = math.log((k_hi - k_lo + 1) / false_alarm)
    # refine: the 16x zero-padded spectrum about bin k, parabolic interpolation
    fine = np.abs(np.fft.rfft(y * w, n=_PAD * n)) ** 2
    j0, j1 = max(1, _PAD * (k - 1)), min(len(fine) - 2, _PAD * (k + 1))
    j = j0 + int(np.argmax(fine[j0:j1 + 1]))
    a, b, c = fine[j - 1], fine[j], fine[j + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    f = (j + shift) / (_PAD * n * dt)
    tau = grid - grid[0]
    basis = np.column_stack([np.cos(2 * math.pi * f * tau), np.sin(2 * math.pi * f * tau)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return SpectralPeak(frequency_hz=float(f), peak_to_floor=float(ratios[i]), threshold=threshold,
                        amplitude=float(math.hypot(*coef)))
