"""The dominant oscillation of a force record, from its spectrum, and whether it stands clear of the noise.

:func:`dominant_peak` resamples the record onto a uniform grid (the bag's receive
times jitter), removes its linear trend, applies a Hann window and takes the
periodogram. Under noise alone every periodogram bin is, to a good approximation, an
exponentially distributed variable about the local noise density, so the largest of
``n`` bins exceeds ``ln(n / p)`` times that density with probability ``p``. The local
noise density at bin ``k`` (a local maximum of the periodogram within two bins) is the
median of the bins in ``[k/2, 2k]`` (at least 8 of them, the bin itself and its two
neighbours on each side left out) divided by ln 2
(the median of an exponential variable over its mean): it follows a coloured floor (a
loop shaping the noise, a slow trend) as well as a white one. The peak is *clear*
when its ratio to that density exceeds ``ln(n / false_alarm)``; its frequency is
refined on a 16× zero-padded spectrum (parabolic interpolation of the three bins
about the maximum). In a long record (more than 64 local maxima: a hold of seconds at
1 kHz has thousands) the exact floor is computed for the 64 whose ratio to a floor from
256 evenly spaced bins of the same range is largest; the others, ranked below those on
that floor, are not candidates for the peak.

Only frequencies with at least ``min_cycles`` periods in the record are searched, so a
slow drift does not count as an oscillation.

:func:`ring_growth` measures whether that peak's ring grows or decays: the record
band-passed about the peak, its amplitude per block with the band's noise taken out,
and a log-linear fit of the amplitude against time giving the growth rate σ [1/s] and
the damping ratio ζ = -σ/√(σ² + ω²) (:class:`RingGrowth`). A ring growing ×e in 10 s
(σ = 0.1 /s) needs a record of about 20 s to be told from a steady one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, detrend, hilbert, sosfiltfilt, sosfreqz, welch, zoom_fft
from scipy.signal.windows import hann
from scipy.stats import gamma

_PAD = 16
#: Local maxima of a long record whose noise floor is computed exactly (the rest are ranked on
#: a subsampled floor first).
_EXACT_CANDIDATES = 64
#: Length of one segment of the Welch estimate [s]: its resolution (0.25 Hz) and its number of
#: bins are the same for a record of 4 s and of 4 h.
SEGMENT_S = 4.0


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


def _finite(t_s: ArrayLike, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The samples whose time and value are both finite, as float arrays."""
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(x, dtype=float)
    keep = np.isfinite(t) & np.isfinite(y)
    return t[keep], y[keep]


def _uniform(t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    dt = float(np.median(np.diff(t_s)))
    n = int(math.floor((t_s[-1] - t_s[0]) / dt)) + 1
    grid = t_s[0] + dt * np.arange(n)
    return grid, np.interp(grid, t_s, x), dt


def dominant_peak(t_s: np.ndarray, x: np.ndarray, *, min_cycles: float = 2.0, max_hz: float | None = None,
                  false_alarm: float = 1e-3, segment_s: float = SEGMENT_S) -> SpectralPeak:
    """The largest peak-to-floor peak of ``x(t)`` between ``min_cycles`` / duration and ``max_hz`` (module doc).

    Args:
        t_s: sorted sample times [s].
        x: the record (e.g. force minus set point).
        min_cycles: fewest periods of a searched frequency in the record.
        max_hz: highest searched frequency (default the Nyquist frequency).
        false_alarm: probability that noise alone gives a clear peak.
        segment_s: length of one Welch segment [s] (a shorter record is one segment).

    Returns:
        :data:`NO_PEAK` for a record too short to hold ``min_cycles`` periods at 16 samples.
    """
    t_s, x = _finite(t_s, x)
    if len(t_s) < 16 or not t_s[-1] > t_s[0]:
        return NO_PEAK
    grid, y, dt = _uniform(t_s, x)
    n = len(y)
    y = detrend(y, type='linear')
    nseg = min(n, max(16, int(round(segment_s / dt))))
    freqs, power = welch(y, fs=1.0 / dt, window='hann', nperseg=nseg, noverlap=nseg // 2,
                         detrend='constant', scaling='spectrum')
    dof = _welch_dof(n, nseg)
    k_lo = max(1, int(math.ceil(min_cycles / (n * dt) / freqs[1])))
    k_hi = len(freqs) - 2 if max_hz is None else min(len(freqs) - 2, int(max_hz / freqs[1]))
    if k_hi < k_lo:
        return NO_PEAK
    ratios = _peak_ratios(power, k_lo, k_hi, dof)
    if not np.any(np.isfinite(ratios) | np.isinf(ratios)):
        return NO_PEAK
    i = int(np.nanargmax(ratios))
    f = _refined_frequency(y, dt, (k_lo + i) * freqs[1], freqs[1])
    tau = grid - grid[0]
    basis = np.column_stack([np.cos(2 * math.pi * f * tau), np.sin(2 * math.pi * f * tau)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    threshold = float(gamma.isf(false_alarm / (k_hi - k_lo + 1), dof / 2.0, scale=2.0 / dof))
    return SpectralPeak(frequency_hz=float(f), peak_to_floor=float(ratios[i]), threshold=threshold,
                        amplitude=float(math.hypot(*coef)))


def _welch_dof(n: int, nseg: int) -> float:
    """Equivalent degrees of freedom of a Welch estimate (Hann, 50 % overlap) of ``n`` samples in
    segments of ``nseg``: 2 for one segment (a periodogram bin), about 1.9 per segment for many."""
    step = nseg - nseg // 2
    segments = 1 + (n - nseg) // step
    if segments == 1:
        return 2.0
    w = hann(nseg, sym=False)
    rho = float(np.dot(w[step:], w[:nseg - step]) / np.dot(w, w)) ** 2   # overlap correlation
    return 2.0 * segments / (1.0 + 2.0 * (1.0 - 1.0 / segments) * rho)


def _peak_ratios(power: np.ndarray, k_lo: int, k_hi: int, dof: float) -> np.ndarray:
    """Each searched bin's power over its local noise density (0 where the bin is no local
    maximum within two bins, or not among the exactly computed candidates)."""
    median_over_mean = float(gamma.median(dof / 2.0, scale=2.0 / dof))   # ln 2 for a periodogram

    def floor_of(k: int, points: int | None = None) -> float:
        lo, hi = max(1, k // 2), min(len(power), max(2 * k, k + 8) + 1)
        neighbours = np.r_[power[lo:max(lo, k - 2)], power[k + 3:hi]]
        if points is not None and len(neighbours) > points:
            neighbours = neighbours[np.linspace(0, len(neighbours) - 1, points).astype(int)]
        return float(np.median(neighbours)) / median_over_mean if len(neighbours) >= 4 else math.nan

    ks = np.arange(k_lo, k_hi + 1)
    padded = np.r_[np.full(2, -np.inf), power, np.full(2, -np.inf)]
    padded[2] = -np.inf   # bin 0 (the mean) is no neighbour
    around = np.lib.stride_tricks.sliding_window_view(padded, 5)[ks]
    candidates = ks[power[ks] >= around.max(axis=1)]  # a flank is not a peak
    if len(candidates) > _EXACT_CANDIDATES:
        # many bins: the exact floor (a median over [k/2, 2k]) only for the candidates whose
        # ratio to a floor from 256 evenly spaced bins of that range is among the largest
        rough = np.array([power[k] / f if (f := floor_of(int(k), 256)) > 0 else math.inf for k in candidates])
        candidates = candidates[np.argsort(-rough)[:_EXACT_CANDIDATES]]
    ratios = np.zeros(k_hi - k_lo + 1)
    for k in candidates:
        floor = floor_of(int(k))
        ratios[k - k_lo] = power[k] / floor if floor > 0 else (math.inf if power[k] > 0 else 0.0)
    return ratios


def _refined_frequency(y: np.ndarray, dt: float, f_bin_hz: float, bin_hz: float) -> float:
    """The peak of the whole record's Hann-windowed spectrum within a bin of ``f_bin_hz``, on a
    grid 16x finer than the record's own bins (a chirp-z zoom), parabolically interpolated."""
    n = len(y)
    step = 1.0 / (_PAD * n * dt)
    j0 = max(1, int(math.floor((f_bin_hz - bin_hz) / step)) - 1)
    j1 = min(int(_PAD * n / 2) - 1, int(math.ceil((f_bin_hz + bin_hz) / step)) + 1)
    fine = np.abs(zoom_fft(y * hann(n, sym=False), [j0 * step, j1 * step], m=j1 - j0 + 1,
                           fs=1.0 / dt, endpoint=True)) ** 2
    j = 1 + int(np.argmax(fine[1:-1]))
    a, b, c = fine[j - 1], fine[j], fine[j + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    return (j0 + j + shift) * step


# ---------------------------------------------------------------------- a ring's growth
#: Verdicts of :func:`ring_growth` on the amplitude of a ring over a record.
RING_VERDICTS = ('growing', 'decaying', 'steady', 'none')
#: An envelope that varies less than this about its fitted exponential is that of a
#: deterministic ring (a growth, a decay, a limit cycle); one that noise drives through a
#: damped mode varies like a Rayleigh variable, ≈ 0.52 [-].
DETERMINISTIC_ENVELOPE_VARIATION = 0.25


@dataclass(frozen=True)
class RingGrowth:
    """How the amplitude of a ring (a narrow-band oscillation) changes over a record.

    The amplitude is modelled as ``A(t) = A₀ e^{σ t}``: σ > 0 grows (an unstable pole
    pair), σ < 0 decays. For a pole pair p = σ ± iω the damping ratio is
    ζ = -σ / √(σ² + ω²) (ζ < 0: unstable).

    Attributes:
        frequency_hz: the ring's frequency (the dominant spectral peak, or the one given) [Hz].
        growth_rate_per_s: σ, the slope of the log-linear fit of the amplitude [1/s].
        growth_rate_stderr_per_s: its standard error, corrected for correlated residuals [1/s].
        damping_ratio: ζ = -σ / √(σ² + (2π f)²) [-].
        amplitude_start: the fitted amplitude at the first block's centre [unit of the record].
        amplitude_end: the fitted amplitude at the last block's centre [unit of the record].
        noise_amplitude: the band's noise, as the amplitude of a sinusoid of the same power
            [unit of the record].
        envelope_variation: coefficient of variation of the envelope about the fitted
            exponential [-]: about 0.52 for a ring that noise drives (a Rayleigh envelope), far
            less for a deterministic ring (a growing, decaying or limit-cycle oscillation).
        duration_s: the span of the fitted blocks [s].
        blocks: the blocks above the noise that the fit used.
        verdict: ``growing`` (σ more than ``significance`` standard errors above 0, and the
            amplitude grew by e² or more over the fit or its envelope varies less than
            :data:`DETERMINISTIC_ENVELOPE_VARIATION` about the fit: a ring that noise drives
            through a damped mode can rise ×2–5 within a few seconds by chance), ``decaying``
            (σ as far below 0), ``steady`` (neither), ``none`` (no ring clear of the noise, or
            too few blocks above it).
        saturated: the ring grew by more than e² and then stopped growing within the
            record, for at least as long as it grew (a limit cycle); σ, the amplitudes and the
            envelope's variation are then those of the growth, up to where the amplitude first
            reached 80 % of its largest.
    """

    frequency_hz: float
    growth_rate_per_s: float
    growth_rate_stderr_per_s: float
    damping_ratio: float
    amplitude_start: float
    amplitude_end: float
    noise_amplitude: float
    envelope_variation: float
    duration_s: float
    blocks: int
    verdict: str
    saturated: bool = False

    @property
    def e_folding_time_s(self) -> float:
        """1/|σ|: the time the amplitude takes to change by a factor e [s]."""
        return 1.0 / abs(self.growth_rate_per_s) if self.growth_rate_per_s else math.inf


NO_RING = RingGrowth(math.nan, math.nan, math.nan, math.nan, 0.0, 0.0, math.nan, math.nan, 0.0, 0, 'none')


def _regular(t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """The samples on a uniform grid: as they are when their spacing is regular (within 10 %
    of the median, no gap), which keeps a ring near the Nyquist frequency intact; else
    linearly interpolated."""
    d = np.diff(t_s)
    dt = float(np.median(d))
    if np.all(np.abs(d - dt) <= 0.1 * dt):
        return x, dt
    _, y, dt = _uniform(t_s, x)
    return y, dt


def ring_growth(t_s: np.ndarray, x: np.ndarray, *, frequency_hz: float | None = None,
                relative_half_bandwidth: float = 0.2, block_s: float = 0.5, min_blocks: int = 4,
                min_snr: float = 2.0, significance: float = 3.0, min_cycles: float = 2.0,
                max_hz: float | None = None, false_alarm: float = 1e-3) -> RingGrowth:
    """The growth rate σ and damping ratio ζ of the ring of ``x(t)`` (:class:`RingGrowth`).

    1. The ring's frequency f is ``frequency_hz`` or that of :func:`dominant_peak` (which must
       be clear of the noise floor, else :data:`NO_RING`).
    2. The record (uniform, its linear trend removed) is band-passed about f with zero phase
       (2nd-order Butterworth from f(1 − b) to f(1 + b), b = ``relative_half_bandwidth``,
       forwards and backwards), and ``2/(2 b f)`` s trimmed at both ends.
    3. In blocks of ``block_s`` (at least 4 periods), the ring's power is the band's mean
       square less the noise's in the band (the periodogram's local floor about f, outside
       the band, through the filter), its amplitude √(2 × power). Blocks whose ring power is
       below ``min_snr`` times the noise's are left out.
    4. ln(amplitude) against the blocks' centre times, fitted by least squares, gives σ; its
       standard error is inflated by √((1 + ρ)/(1 − ρ)), ρ the lag-one correlation of the
       residuals. A ring that grew by more than e² into a limit cycle is fitted over its growth
       only (``saturated``).

    Fewer than ``min_blocks`` blocks above the noise give verdict ``none``. A hold of T
    seconds resolves growth rates of about 2 / T and more (the amplitude changes by e²).
    """
    t_s, x = _finite(t_s, x)
    if len(t_s) < 16 or not t_s[-1] > t_s[0]:
        return NO_RING
    if frequency_hz is None:
        peak = dominant_peak(t_s, x, min_cycles=min_cycles, max_hz=max_hz, false_alarm=false_alarm)
        if not peak.clear:
            return NO_RING
        frequency_hz = peak.frequency_hz
    f = float(frequency_hz)
    y, dt = _regular(t_s, x)
    fs = 1.0 / dt
    nyquist = 0.5 * fs
    f_lo, f_hi = f * (1.0 - relative_half_bandwidth), min(f * (1.0 + relative_half_bandwidth), 0.98 * nyquist)
    if not 0 < f_lo < f_hi:
        return NO_RING
    filtered = _band_passed(detrend(y, type='linear'), dt, f, f_lo, f_hi)
    if filtered is None:
        return NO_RING
    band, tb, noise_var = filtered
    per_block = max(int(round(max(block_s, 4.0 / f) / dt)), 4)
    n_blocks = len(band) // per_block
    if n_blocks < min_blocks:
        return NO_RING
    blocks = band[:n_blocks * per_block].reshape(n_blocks, per_block)
    centres = tb[:n_blocks * per_block].reshape(n_blocks, per_block).mean(axis=1)
    ring_power = np.mean(blocks ** 2, axis=1) - noise_var
    above = ring_power > min_snr * noise_var
    noise_amp = math.sqrt(2.0 * noise_var)
    if above.sum() < min_blocks:
        return dataclasses.replace(NO_RING, frequency_hz=f, noise_amplitude=noise_amp)
    tc, log_a, saturated = _growth_only(centres[above], 0.5 * np.log(2.0 * ring_power[above]), min_blocks)
    coef, se = _log_linear_fit(tc, log_a)
    sigma = float(coef[1])
    omega = 2.0 * math.pi * f
    # the envelope about the fitted exponential, over the fitted span
    span = (tb >= tc[0] - 0.5 * per_block * dt) & (tb <= tc[-1] + 0.5 * per_block * dt)
    envelope = np.abs(hilbert(band))[span] / np.exp(coef[0] + sigma * (tb[span] - tc[0]))
    variation = float(np.std(envelope) / np.mean(envelope)) if np.mean(envelope) > 0 else math.nan
    grown = sigma * float(tc[-1] - tc[0])
    if sigma > significance * se and (grown >= 2.0 or variation < DETERMINISTIC_ENVELOPE_VARIATION):
        verdict = 'growing'
    elif sigma < -significance * se:
        verdict = 'decaying'
    else:
        verdict = 'steady'
    return RingGrowth(
        frequency_hz=f, growth_rate_per_s=sigma, growth_rate_stderr_per_s=se,
        damping_ratio=-sigma / math.hypot(sigma, omega),
        amplitude_start=float(math.exp(coef[0])), amplitude_end=float(math.exp(coef[0] + sigma * (tc[-1] - tc[0]))),
        noise_amplitude=noise_amp, envelope_variation=variation, duration_s=float(tc[-1] - tc[0]),
        blocks=int(len(tc)), verdict=verdict, saturated=saturated and verdict == 'growing')


def _band_passed(y: np.ndarray, dt: float, f: float, f_lo: float,
                 f_hi: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The uniform, detrended record ``y`` band-passed from ``f_lo`` to ``f_hi`` with zero phase,
    trimmed at both ends: (band, its times from the record's start [s], the noise's variance in
    the band); None when the periodogram has too few bins about ``f`` for the noise floor."""
    fs = 1.0 / dt
    nyquist = 0.5 * fs
    n = len(y)
    sos = butter(2, [f_lo, f_hi], btype='bandpass', fs=fs, output='sos')
    band = sosfiltfilt(sos, y)
    # noise power in the band: the local periodogram floor outside the band, through |H|⁴ (filtfilt)
    w = hann(n, sym=False)
    power = np.abs(np.fft.rfft(y * w)) ** 2
    freqs = np.fft.rfftfreq(n, dt)
    near = (freqs >= 0.5 * f) & (freqs <= min(2.0 * f, nyquist)) & ((freqs < f_lo) | (freqs > f_hi))
    if near.sum() < 8:
        return None
    variance_density = float(np.median(power[near])) / math.log(2.0) / float(np.sum(w * w))
    _, h = sosfreqz(sos, worN=freqs, fs=fs)
    noise_var = variance_density * 2.0 * float(np.sum(np.abs(h) ** 4)) / n
    trim = int(math.ceil(2.0 / (f_hi - f_lo) / dt))
    band = band[trim:n - trim]
    tb = dt * (trim + np.arange(len(band)))
    return band, tb, noise_var


def _growth_only(tc: np.ndarray, log_a: np.ndarray, min_blocks: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """The blocks to fit (centre times, ln amplitude) and whether the ring saturated.

    A ring that grew into a limit cycle: fit the growth, up to where the amplitude (a running
    median of three blocks) first reaches 80 % of its largest, if it grew by e² before that
    and grew less than a quarter as fast after it, over at least as many blocks.
    """
    smooth = np.array([np.median(log_a[max(0, i - 1):i + 2]) for i in range(len(log_a))])
    top = int(np.argmax(smooth))
    if smooth[top] - smooth[0] >= 2.0:
        end = int(np.flatnonzero(smooth >= smooth[top] + math.log(0.8))[0]) + 1
        if end >= 3 and len(log_a) - end >= max(min_blocks, end):
            rise = np.polyfit(tc[:end], log_a[:end], 1)[0]
            after = np.polyfit(tc[end:], log_a[end:], 1)[0]
            if rise > 0 and after < 0.25 * rise:
                return tc[:end], log_a[:end], True
    return tc, log_a, False


def _log_linear_fit(tc: np.ndarray, log_a: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares ``ln a = c0 + σ (t - tc[0])``: (c0, σ) and the standard error of σ, inflated
    by √((1 + ρ)/(1 − ρ)), ρ the lag-one correlation of the residuals."""
    design = np.column_stack([np.ones_like(tc), tc - tc[0]])
    coef, *_ = np.linalg.lstsq(design, log_a, rcond=None)
    resid = log_a - design @ coef
    dof = len(tc) - 2
    s2 = float(resid @ resid) / dof if dof > 0 else 0.0
    sxx = float(np.sum((tc - tc.mean()) ** 2))
    se = math.sqrt(s2 / sxx) if sxx > 0 else math.inf
    if len(resid) > 2 and np.any(resid):
        rho = float(np.clip(np.corrcoef(resid[:-1], resid[1:])[0, 1], 0.0, 0.9))
        se *= math.sqrt((1 + rho) / (1 - rho))
    return coef, se
