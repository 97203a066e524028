"""The load cell's noise and the settling band it allows: metrics that noise cannot decide.

The simulated load cell adds about 6.7 mN rms of white noise at 1 kHz (0.03 % of the
22.24 N full scale, Eq. 14), more than the ±3 mN of a 1 % band about a 0.3 N step.
A metric computed on that signal sample by sample is decided by the noise: the largest
sample past the set point is the noise's, not the loop's, and the force leaves the band
whenever the noise does. Two things here make the metrics a property of the loop:

* :func:`smoothed`: a zero-phase low-pass (second-order Butterworth run forwards and
  backwards, ``scipy.signal.sosfiltfilt``, default 10 Hz) applied only when the signal
  carries white noise (:func:`white_noise_sigma` > 0). At 10 Hz the 6.7 mN of the 1 kHz
  load cell become about 1 mN; a step response of the bench (rise times of tens of ms
  and more) passes with less than 0.5 % of distortion. A noise-free signal (the
  simulator's true force, a synthetic run) is left as it is.
* :func:`noise_aware_band_n`: the settling band is ``max(1 % of the step,
  3 σ of the steady force before the step)``, σ measured on the smoothed force over the
  last ``window_s`` before the step (:func:`steady_sigma_n`, linear trend removed). A
  force that wanders by its own noise by more than 1 % of a small step is then judged
  against what it can hold, not against a band that its noise alone leaves.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, detrend, sosfiltfilt

#: MAD of a Gaussian over its standard deviation.
_MAD_TO_SIGMA = 0.6744897501960817


def white_noise_sigma(y: np.ndarray) -> float:
    """σ of the white noise on ``y`` from its second differences (robust: MAD).

    The second difference y[k+1] - 2 y[k] + y[k-1] of white noise has σ√6 and that of a
    smoothly varying signal is of the order of its curvature times dt², far smaller at
    the bench's rates; the median absolute deviation ignores the few that a step or a
    fast edge makes. About 0 for a noise-free (smooth or piecewise-constant) signal.
    """
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if len(y) < 4:
        return 0.0
    d = np.diff(y, n=2)
    return float(np.median(np.abs(d - np.median(d))) / _MAD_TO_SIGMA / math.sqrt(6.0))


def sample_rate_hz(t_s: np.ndarray) -> float:
    """The median sample rate of the times ``t_s`` [Hz] (NaN with fewer than two samples)."""
    t_s = np.asarray(t_s, dtype=float)
    if len(t_s) < 2:
        return math.nan
    dt = float(np.median(np.diff(t_s)))
    return 1.0 / dt if dt > 0 else math.nan


def smoothed(t_s: np.ndarray, y: np.ndarray, cutoff_hz: float = 10.0, *, min_noise: float = 2e-4) -> np.ndarray:
    """``y`` low-passed at ``cutoff_hz`` with zero phase when it is noisy, else ``y`` itself.

    The filter assumes the median sample interval of ``t_s`` (the bench's sensors
    sample at a fixed rate; the bag's receive times jitter around it). It is skipped
    when ``cutoff_hz`` <= 0, when the signal's white noise is below ``min_noise``, when
    the sample rate is below 4 × ``cutoff_hz`` or with fewer than 16 samples.
    """
    y = np.asarray(y, dtype=float)
    if cutoff_hz <= 0 or len(y) < 16 or not np.all(np.isfinite(y)):
        return y
    fs = sample_rate_hz(t_s)
    if not fs >= 4.0 * cutoff_hz or white_noise_sigma(y) < min_noise:
        return y
    sos = butter(2, cutoff_hz, fs=fs, output='sos')
    # Pad each end with the mean of its last 1/cutoff seconds (a step window starts and ends
    # steady): the default odd extension would pin the ends to their raw, noisy samples.
    m = max(1, min(len(y), int(round(fs / cutoff_hz))))
    pad = 3 * m
    padded = np.concatenate((np.full(pad, y[:m].mean()), y, np.full(pad, y[-m:].mean())))
    return sosfiltfilt(sos, padded, padlen=0)[pad:pad + len(y)]


def steady_sigma_n(t_s: np.ndarray, y: np.ndarray, t_end_s: float, window_s: float) -> float:
    """σ of ``y`` over ``[t_end_s - window_s, t_end_s)`` about its linear trend [unit of y].

    NaN with fewer than 8 samples in the window.
    """
    t_s = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    sel = (t_s >= t_end_s - window_s) & (t_s < t_end_s) & np.isfinite(y)
    if sel.sum() < 8:
        return math.nan
    return float(np.std(detrend(y[sel], type='linear'), ddof=2))


def noise_aware_band_n(step_n: float, sigma_n: float, *, fraction: float = 0.01, sigmas: float = 3.0) -> float:
    """The settling band ``max(fraction × |step|, sigmas × σ)`` [N] (NaN σ: the fraction alone)."""
    base = fraction * abs(step_n)
    if not math.isfinite(sigma_n) or sigmas <= 0:
        return base
    return max(base, sigmas * sigma_n)
