"""Step-response metrics of the force loop (the comparison of §5.3, Figs. 8 and 9).

All metrics of one step are computed on the samples from the step's start ``t0`` to its
end (with the force held from the last sample before ``t0`` at ``t0`` itself, so times
count from the step), against the *commanded* levels: the response is normalised as
``r = (y - from) / (to - from)``, so 0 is the previous set point and 1 the new one, for
steps up and down alike. Definitions:

* **rise time**: time from ``r`` first reaching 10 % to first reaching 90 % (linear
  interpolation between samples); NaN if it never reaches 90 %.
* **overshoot**: ``max(r) - 1`` in percent, 0 if ``r`` never passes 1. (§4 tunes the
  PID for at most 1 % overshoot.)
* **settling time**: from ``t0`` until the response enters, for the rest of the step,
  the band ``|y - to| <= band``. The paper says "1 %" without saying of what; here the
  band is ``settling_band`` (default 0.01) times the **step size** ``|to - from|``
  (``band_basis='step'``, the usual control-engineering definition), or times the set
  point ``|to|`` (``band_basis='setpoint'``). NaN if the response is outside the band at
  the end of the step (not settled).
* **steady-state error**: mean of ``e = to - y`` (Eq. 10: set point minus measurement)
  over the last ``steady_state_fraction`` of the step.
* **IAE**: integral of ``|to - y|`` over the step (trapezoidal rule) [N·s].
* **oscillation**: zero crossings of ``y - to``, counted with hysteresis (the signal must
  pass ``±hysteresis``, default the settling band, so noise does not count) and placed at
  the interpolated crossing; amplitude = the largest half peak-to-peak swing between
  consecutive extrema, each extremum being the largest ``|y - to|`` between two
  crossings. The response oscillates when the spectrum of ``y - to`` after the rise (from
  the first time ``r`` reaches 0.9) has a peak that stands clear of its noise floor
  (:func:`~.spectrum.dominant_peak`) **and** the (smoothed) response crosses the band at
  least three times; the frequency is that peak's, the amplitude the swings'. Otherwise
  amplitude 0 and frequency NaN. So the verdict is about the force below the smoothing
  cut-off: a ring faster than it (the clamp mode's 40 Hz, which the load cell senses and
  the film's force does not have) is not a settling or oscillation verdict, but it is
  kept: ``spectral_peak_hz`` and ``spectral_peak_amplitude_n`` give the clear spectral
  peak of the unsmoothed force after the rise, whatever its frequency.

Noise (:mod:`.noise`). Where the force carries white noise (the load cell's,
about 6.7 mN rms at 1 kHz) every metric but the spectrum is computed on the force
low-passed with zero phase at ``smoothing_hz`` (10 Hz for the rise, overshoot, peak and
IAE and the band crossings and swings of the oscillation: a PID's fast rise passes nearly
unchanged); a noise-free force is used as it is (5 Hz for the settling band, its σ, the
settling time and the steady-state error: the band is a statement about the force the
loop holds, and at 5 Hz the noise leaves a ±3σ band seldom enough within a step of
seconds). With ``noise_sigmas`` > 0 (default 3) the settling band is
``max(settling_band × basis, noise_sigmas × σ)``, σ the standard deviation of the
(smoothed) steady force over the last ``noise_window_s`` before the step (at most the second
half of the previous step) about its trend.
So the measured force of a real bench and the simulator's true force give the same
verdicts: the noise can neither settle nor unsettle a step, nor make it oscillate.

Growth (:func:`hold_ring`, :func:`~.spectrum.ring_growth`): over the hold, from
``RING_START_AFTER_RISE_S`` after the rise to the step's end (or to where the smoothed force
first leaves the set point by half the step, :func:`held_until_s`), the unsmoothed force is
band-passed about its dominant spectral peak and the amplitude fitted log-linearly against
time, giving the ring's growth rate σ [1/s] and damping ratio ζ = -σ/√(σ² + ω²). A step's
``stability`` is ``growing`` when σ is significantly above 0, ``sustained`` when a ring larger
than the band neither grows nor decays and has the steady envelope of a limit cycle, else
``stable`` -- only on a hold of at least ``MIN_STABILITY_HOLD_S`` (20 s), which resolves
σ ≥ 0.1 /s; on a shorter hold ``undecided``. A ring that noise drives through a damped mode
(its envelope varies like a Rayleigh variable) is reported with its amplitude, not as an
oscillation.

For a second-order step response (damping ζ < 1, natural frequency ω_n) these give the
textbook values: overshoot ``exp(-ζπ/√(1-ζ²))``, oscillation frequency ``ω_n√(1-ζ²)/2π``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from .noise import noise_aware_band_n, smoothed, steady_sigma_n
from .spectrum import DETERMINISTIC_ENVELOPE_VARIATION, RingGrowth, SpectralPeak, dominant_peak, ring_growth
from .steps import Step

BAND_BASES = ('step', 'setpoint')

#: The shortest hold on which a step can be called stable [s]: a ring growing ×e in 10 s
#: (σ = 0.1 /s) grows ×e² in it, which :func:`~.spectrum.ring_growth` tells from a steady one.
MIN_STABILITY_HOLD_S = 20.0
#: The ring is judged from this long after the response first reaches 90 % of the step [s].
RING_START_AFTER_RISE_S = 0.5
#: Length of the steady window before a step that gives the noise σ [s]: a step's metrics need
#: the force from this long before the step to its end, nothing else.
NOISE_WINDOW_S = 1.0
#: A hold ends this long before the force leaves the set point by half the step (:func:`held_until_s`) [s].
HOLD_MARGIN_S = 0.25
#: A ring that is not decaying, larger than the band and with an envelope varying less than
#: this (a deterministic ring: a limit cycle) is a sustained oscillation; a ring that noise
#: drives through a damped mode has a Rayleigh envelope (variation ≈ 0.52) [-].
SUSTAINED_ENVELOPE_VARIATION = DETERMINISTIC_ENVELOPE_VARIATION
#: :attr:`StepMetrics.stability` verdicts.
STABILITY_VERDICTS = ('growing', 'sustained', 'stable', 'undecided')


def _check_xy(t_s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t_s = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    if t_s.ndim != 1 or t_s.shape != y.shape:
        raise ValueError(f't_s and the signal must be 1-D of equal length, got {t_s.shape} and {y.shape}')
    if len(t_s) and np.any(np.diff(t_s) < 0):
        raise ValueError('t_s must be sorted')
    return t_s, y


def first_crossing_time(t_s: np.ndarray, r: np.ndarray, level: float) -> float:
    """First time ``r`` reaches ``level`` (from below), interpolated; NaN if never."""
    t_s, r = _check_xy(t_s, r)
    above = np.flatnonzero(r >= level)
    if len(above) == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t_s[0])
    r0, r1 = r[k - 1], r[k]
    return float(t_s[k - 1] + (level - r0) * (t_s[k] - t_s[k - 1]) / (r1 - r0))


def rise_time(t_s: np.ndarray, r: np.ndarray, low: float = 0.1, high: float = 0.9) -> float:
    """Time from the normalised response first reaching ``low`` to first reaching ``high``."""
    if not 0 <= low < high <= 1:
        raise ValueError(f'need 0 <= low < high <= 1, got low={low}, high={high}')
    return first_crossing_time(t_s, r, high) - first_crossing_time(t_s, r, low)


def overshoot_pct(r: np.ndarray) -> float:
    """Overshoot of the normalised response ``r`` in percent (0 if none)."""
    r = np.asarray(r, dtype=float)
    if r.size == 0:
        return math.nan
    return max(0.0, float(np.nanmax(r)) - 1.0) * 100.0


def settling_time(t_s: np.ndarray, error: np.ndarray, band: float) -> float:
    """Time from ``t_s[0]`` after which ``|error| <= band`` holds to the end; NaN if not settled.

    The settling instant is interpolated where ``|error|`` last crosses the band.
    """
    t_s, e = _check_xy(t_s, error)
    if not band > 0:
        raise ValueError(f'band must be positive, got {band}')
    if len(t_s) == 0:
        return math.nan
    outside = np.flatnonzero(~(np.abs(e) <= band))
    if len(outside) == 0:
        return 0.0
    k = int(outside[-1])
    if k == len(t_s) - 1:
        return math.nan
    a0, a1 = abs(e[k]), abs(e[k + 1])
    frac = (a0 - band) / (a0 - a1) if a0 != a1 else 1.0
    return float(t_s[k] + frac * (t_s[k + 1] - t_s[k]) - t_s[0])


def integral_abs_error(t_s: np.ndarray, error: np.ndarray) -> float:
    """IAE: ∫|e| dt by the trapezoidal rule [unit of e × s]."""
    t_s, e = _check_xy(t_s, error)
    if len(t_s) < 2:
        return 0.0
    return float(np.trapezoid(np.abs(e), t_s))


def zero_crossings(t_s: np.ndarray, signal: np.ndarray, hysteresis: float) -> np.ndarray:
    """Times where ``signal`` changes sign, counting only swings past ``±hysteresis``.

    Each crossing is placed at the linear interpolation of the last sign change before
    the signal reaches the other threshold.
    """
    t_s, x = _check_xy(t_s, signal)
    if not hysteresis >= 0:
        raise ValueError(f'hysteresis must be >= 0, got {hysteresis}')
    state = np.where(x > hysteresis, 1, np.where(x < -hysteresis, -1, 0))
    idx = np.flatnonzero(state)
    if len(idx) < 2:
        return np.empty(0)
    s = state[idx]
    flips = idx[1:][s[1:] != s[:-1]]  # first sample past the new threshold
    if len(flips) == 0:
        return np.empty(0)
    # sign changes of x: between sample j and j+1
    sign_change = np.flatnonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))
    j = sign_change[np.searchsorted(sign_change, flips, side='left') - 1]
    x0, x1 = x[j], x[j + 1]
    with np.errstate(divide='ignore', invalid='ignore'):
        frac = np.where(x1 != x0, x0 / (x0 - x1), 0.0)
    return t_s[j] + frac * (t_s[j + 1] - t_s[j])


def oscillation(t_s: np.ndarray, signal: np.ndarray, hysteresis: float) -> tuple[float, float, int]:
    """Amplitude and frequency of the oscillation of ``signal`` about zero.

    Returns:
        (amplitude, frequency_hz, crossings): amplitude is the largest half peak-to-peak
        swing between consecutive extrema; with fewer than three crossings the signal does
        not oscillate: (0.0, nan, crossings).
    """
    t_s, x = _check_xy(t_s, signal)
    tc = zero_crossings(t_s, x, hysteresis)
    n = len(tc)
    if n < 3:
        return 0.0, math.nan, n
    freq = 1.0 / (2.0 * float(np.median(np.diff(tc))))  # median half period: robust to one stray crossing
    edges = np.searchsorted(t_s, tc)
    peaks = np.array([np.max(np.abs(x[a:b])) if b > a else 0.0 for a, b in zip(edges[:-1], edges[1:])])
    amp = float(np.max((peaks[:-1] + peaks[1:]) / 2.0)) if len(peaks) > 1 else float(peaks[0])
    return amp, float(freq), n


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of the response to one set-point step (definitions in the module doc)."""

    index: int
    t_start_s: float
    from_n: float
    to_n: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    steady_state_error_n: float
    iae_n_s: float
    oscillation_amplitude_n: float
    oscillation_frequency_hz: float
    peak_n: float
    band_n: float
    #: Largest interval between the sensor stamps the controller computed on during the
    #: step [s] (1 ms at 1 kHz when nothing was lost or late); NaN when not known. A step
    #: with a long gap was disturbed by the machine running the loop, not by the law.
    max_loop_gap_s: float = math.nan
    #: How much of that largest gap the whole machine was paused, every CPU at once
    #: (:mod:`deap_common.machine_probe`, which the demo runs where it may) [s]; NaN when
    #: not probed. The gap minus this is what the loop itself lost.
    machine_pause_s: float = math.nan
    #: σ of the steady force before the step (smoothed, trend removed) [N]; NaN if not measured.
    noise_sigma_n: float = math.nan
    #: The largest spectral peak after the rise over its local noise floor [-] (:mod:`.spectrum`).
    oscillation_peak_to_floor: float = math.nan
    #: Frequency and sinusoid amplitude of that peak when it is clear of the noise floor, at any
    #: frequency (NaN and 0 otherwise) [Hz], [N].
    spectral_peak_hz: float = math.nan
    spectral_peak_amplitude_n: float = 0.0
    #: The ring of the force over the hold (from :data:`RING_START_AFTER_RISE_S` after the rise to
    #: the step's end or :func:`held_until_s`; :func:`~.spectrum.ring_growth`): its frequency [Hz],
    #: growth rate σ and its standard error [1/s], damping ratio ζ = -σ/√(σ² + ω²) of that trend
    #: [-], fitted amplitude at the end of the fit [N], envelope variation [-], verdict
    #: (``growing``, ``decaying``, ``steady``, ``none``), whether it grew into a limit cycle, and
    #: the hold it was judged on [s].
    ring_frequency_hz: float = math.nan
    ring_growth_per_s: float = math.nan
    ring_growth_stderr_per_s: float = math.nan
    ring_damping_ratio: float = math.nan
    ring_amplitude_n: float = 0.0
    ring_envelope_variation: float = math.nan
    ring_verdict: str = 'none'
    ring_saturated: bool = False
    hold_s: float = 0.0

    @property
    def size_n(self) -> float:
        return self.to_n - self.from_n

    @property
    def stability(self) -> str:
        """``growing`` (the ring grows), ``sustained`` (a ring larger than the band that does
        not decay, with the steady envelope of a limit cycle), else ``stable`` on a hold of at
        least :data:`MIN_STABILITY_HOLD_S`, ``undecided`` on a shorter one."""
        if self.ring_verdict == 'growing':
            return 'growing'
        if (self.ring_verdict == 'steady' and self.ring_amplitude_n > self.band_n
                and self.ring_envelope_variation < SUSTAINED_ENVELOPE_VARIATION):
            return 'sustained'
        return 'stable' if self.hold_s >= MIN_STABILITY_HOLD_S else 'undecided'

    @property
    def oscillation_grows_or_persists(self) -> bool:
        """The ring grows or is sustained (:attr:`stability`), on any hold."""
        return self.stability in ('growing', 'sustained')

    @property
    def settled(self) -> bool:
        return not math.isnan(self.settling_time_s)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict; NaN becomes None (JSON null)."""
        d = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}
        d['stability'] = self.stability
        return d


def largest_gap_s(t_s: np.ndarray, stamps_s: np.ndarray, t_from_s: float, t_to_s: float) -> float:
    """Largest interval between consecutive ``stamps_s`` of the samples with ``t_s`` in [from, to).

    ``t_s`` orders the samples (receive times); ``stamps_s`` are their sensor stamps
    on the same time base. NaN with fewer than two samples in the window.
    """
    return largest_gap_window(t_s, stamps_s, t_from_s, t_to_s)[1]


def largest_gap_window(t_s: np.ndarray, stamps_s: np.ndarray, t_from_s: float,
                       t_to_s: float) -> tuple[float, float]:
    """(the stamp that opens it, its length) of :func:`largest_gap_s`'s interval [s]; NaNs as there."""
    t_s, stamps_s = _check_xy(t_s, stamps_s)
    sel = (t_s >= t_from_s) & (t_s < t_to_s) & np.isfinite(stamps_s)
    stamps = np.sort(stamps_s[sel])
    if len(stamps) < 2:
        return math.nan, math.nan
    gaps = np.diff(stamps)
    k = int(np.argmax(gaps))
    return float(stamps[k]), float(gaps[k])


def step_metrics(
    t_s: np.ndarray,
    force_n: np.ndarray,
    step: Step,
    *,
    settling_band: float = 0.01,
    band_basis: str = 'step',
    steady_state_fraction: float = 0.1,
    hysteresis_n: float | None = None,
    noise_sigmas: float = 3.0,
    noise_window_s: float = NOISE_WINDOW_S,
    smoothing_hz: float = 10.0,
    settling_smoothing_hz: float = 5.0,
    false_alarm: float = 1e-3,
    previous_start_s: float | None = None,
    ring_start_after_rise_s: float = RING_START_AFTER_RISE_S,
) -> StepMetrics:
    """Metrics of the measured force's response to one step.

    Args:
        t_s: Force sample times [s] (whole run; the step's window is cut out).
        force_n: Measured force [N].
        step: The step (see :func:`~deap_analysis.steps.detect_steps`).
        settling_band: Half-width of the settling band as a fraction (0.01 = 1 %).
        band_basis: ``step`` (fraction of ``|to - from|``) or ``setpoint`` (of ``|to|``).
        steady_state_fraction: Last fraction of the step averaged for the error.
        hysteresis_n: Hysteresis of the zero-crossing count [N]; default the band.
        noise_sigmas: The band is at least this many σ of the steady force before the
            step; 0 = the fraction alone.
        noise_window_s: Length of the steady window before the step for σ [s].
        smoothing_hz: Cut-off of the zero-phase low-pass on a noisy force for the rise,
            overshoot, peak, IAE and the oscillation's crossings and swings; 0 = none [Hz].
        settling_smoothing_hz: The same for σ, the band, settling and steady-state error [Hz].
        false_alarm: Probability that noise alone gives a clear spectral peak.
        previous_start_s: Start of the previous step, if any: the steady window is then at
            most the second half of it, so that its transient is not taken for noise.
        ring_start_after_rise_s: The ring (:func:`hold_ring`) is judged from this long after
            the response first reaches 90 % of the step to the step's end [s].

    Raises:
        ValueError: A zero-size step, bad options, or fewer than two samples in the step.
    """
    size = _check_step_options(step, settling_band, band_basis, steady_state_fraction)
    s = _step_samples(t_s, force_n, step, smoothing_hz, settling_smoothing_hz, noise_window_s, previous_start_s)
    t_s, y_raw, t, y, y_slow = s.t_s, s.y_raw, s.t, s.y, s.y_slow
    sigma = steady_sigma_n(s.t_pre, s.y_pre, step.t_start_s, s.window_s) if noise_sigmas > 0 else math.nan
    basis = abs(size) if band_basis == 'step' else abs(step.to_n)
    band = noise_aware_band_n(basis, sigma, fraction=settling_band, sigmas=noise_sigmas)
    if band == 0:
        raise ValueError(f'step {step.index}: a set-point-relative band is zero at a zero set point')
    r = (y - step.from_n) / size
    e_meas = y - step.to_n  # measured minus set point
    e_slow = y_slow - step.to_n
    t_rel = t - step.t_start_s
    tail = _steady_tail(t_rel, step, steady_state_fraction)
    amp, freq, peak, t_risen = _oscillation_after_rise(
        t_s, y_raw, step, t_rel, r, e_meas, band if hysteresis_n is None else hysteresis_n, false_alarm)
    ring_from_s = t_risen + ring_start_after_rise_s
    ring_to_s = held_until_s(t, y, step, t_risen)
    ring = hold_ring(t_s, y_raw, ring_from_s, ring_to_s, false_alarm=false_alarm,
                     frequency_hz=peak.frequency_hz if peak.clear else None)
    return StepMetrics(
        index=step.index,
        t_start_s=step.t_start_s,
        from_n=step.from_n,
        to_n=step.to_n,
        **_response_fields(t_rel, r, y, e_meas, e_slow, tail, band),
        oscillation_amplitude_n=amp,
        oscillation_frequency_hz=freq,
        band_n=band,
        noise_sigma_n=sigma,
        oscillation_peak_to_floor=peak.peak_to_floor,
        spectral_peak_hz=peak.frequency_hz if peak.clear else math.nan,
        spectral_peak_amplitude_n=peak.amplitude if peak.clear else 0.0,
        **_ring_fields(ring),
        hold_s=max(0.0, ring_to_s - ring_from_s),
    )


def _check_step_options(step: Step, settling_band: float, band_basis: str, steady_state_fraction: float) -> float:
    """The step's size [N]; ValueError for bad options or a zero-size step."""
    if band_basis not in BAND_BASES:
        raise ValueError(f'band_basis must be one of {BAND_BASES}, got {band_basis!r}')
    if not 0 < settling_band < 1:
        raise ValueError(f'settling_band must be in (0, 1), got {settling_band}')
    if not 0 < steady_state_fraction <= 1:
        raise ValueError(f'steady_state_fraction must be in (0, 1], got {steady_state_fraction}')
    size = step.size_n
    if size == 0:
        raise ValueError(f'step {step.index} has zero size')
    return size


class _StepSamples(NamedTuple):
    """The finite force samples of a run, and those of one step and of the steady window before it."""

    t_s: np.ndarray  #: finite samples of the whole run [s]
    y_raw: np.ndarray  #: their force, unsmoothed [N]
    t: np.ndarray  #: the step's sample times, from the step's start [s]
    y: np.ndarray  #: the step's force smoothed at ``smoothing_hz`` [N]
    y_slow: np.ndarray  #: the step's force smoothed at ``settling_smoothing_hz`` [N]
    t_pre: np.ndarray  #: sample times of the steady window before the step [s]
    y_pre: np.ndarray  #: its force smoothed at ``settling_smoothing_hz`` [N]
    window_s: float  #: length of the steady window [s]


def _step_samples(t_s: np.ndarray, force_n: np.ndarray, step: Step, smoothing_hz: float,
                  settling_smoothing_hz: float, noise_window_s: float,
                  previous_start_s: float | None) -> _StepSamples:
    """Cut the step and the steady window before it out of the run and smooth each on its own."""
    t_s, y_raw = _check_xy(t_s, force_n)
    finite = np.isfinite(y_raw)
    t_s, y_raw = t_s[finite], y_raw[finite]
    # The step and the steady window before it are smoothed each on its own, so that the
    # zero-phase filter carries neither the next step nor this one across their edges.
    sel = (t_s >= step.t_start_s) & (t_s < step.t_end_s)
    t = t_s[sel]
    y = smoothed(t, y_raw[sel], smoothing_hz)
    y_slow = smoothed(t, y_raw[sel], settling_smoothing_hz)
    if len(t) < 2:
        raise ValueError(f'step {step.index} at {step.t_start_s:.3f} s has {len(t)} force samples; need 2')
    window_s = noise_window_s
    if previous_start_s is not None and previous_start_s < step.t_start_s:
        window_s = min(window_s, 0.5 * (step.t_start_s - previous_start_s))
    pre = (t_s >= step.t_start_s - window_s) & (t_s < step.t_start_s)
    y_pre = smoothed(t_s[pre], y_raw[pre], settling_smoothing_hz)
    if t[0] > step.t_start_s:
        # Start the window at the step itself with the force held from the last sample before it.
        t = np.concatenate(([step.t_start_s], t))
        held = y_pre[-1] if len(y_pre) else y[0]
        y, y_slow = np.concatenate(([held], y)), np.concatenate(([held], y_slow))
    return _StepSamples(t_s, y_raw, t, y, y_slow, t_s[pre], y_pre, window_s)


def _steady_tail(t_rel: np.ndarray, step: Step, steady_state_fraction: float) -> np.ndarray:
    """The samples of the last ``steady_state_fraction`` of the step (at least the last one)."""
    tail = t_rel >= (1 - steady_state_fraction) * (step.t_end_s - step.t_start_s)
    if tail.sum() == 0:
        tail = np.zeros_like(tail)
        tail[-1] = True
    return tail


def _oscillation_after_rise(t_s: np.ndarray, y_raw: np.ndarray, step: Step, t_rel: np.ndarray, r: np.ndarray,
                            e_meas: np.ndarray, hysteresis_n: float,
                            false_alarm: float) -> tuple[float, float, SpectralPeak, float]:
    """(oscillation amplitude [N], frequency [Hz], the spectral peak of the unsmoothed force after
    the rise, the time the response first reaches 90 % [s]); amplitude 0 and frequency NaN when the
    peak is not clear of the noise or the smoothed response crosses the band fewer than three times."""
    amp, _, crossings = oscillation(t_rel, e_meas, hysteresis_n)
    risen = np.flatnonzero(r >= 0.9)
    t_risen = step.t_start_s + (t_rel[risen[0]] if len(risen) else 0.0)
    after = (t_s >= t_risen) & (t_s < step.t_end_s)
    peak = dominant_peak(t_s[after], y_raw[after] - step.to_n, false_alarm=false_alarm)
    oscillates = peak.clear and crossings >= 3
    amp, freq = (amp, peak.frequency_hz) if oscillates else (0.0, math.nan)
    return amp, freq, peak, t_risen


def _response_fields(t_rel: np.ndarray, r: np.ndarray, y: np.ndarray, e_meas: np.ndarray,
                     e_slow: np.ndarray, tail: np.ndarray, band: float) -> dict[str, float]:
    """The :class:`StepMetrics` fields of the response itself: rise, overshoot, settling, error, IAE, peak."""
    peak_idx = int(np.argmax(r))
    return {
        'rise_time_s': rise_time(t_rel, r),
        'overshoot_pct': overshoot_pct(r),
        'settling_time_s': settling_time(t_rel, e_slow, band),
        'steady_state_error_n': float(np.mean(-e_slow[tail])),
        'iae_n_s': integral_abs_error(t_rel, e_meas),
        'peak_n': float(y[peak_idx]),
    }


def _ring_fields(ring: RingGrowth) -> dict[str, Any]:
    """The ``ring_*`` fields of :class:`StepMetrics` from the ring over the hold."""
    return {
        'ring_frequency_hz': ring.frequency_hz,
        'ring_growth_per_s': ring.growth_rate_per_s,
        'ring_growth_stderr_per_s': ring.growth_rate_stderr_per_s,
        'ring_damping_ratio': ring.damping_ratio,
        'ring_amplitude_n': ring.amplitude_end,
        'ring_envelope_variation': ring.envelope_variation,
        'ring_verdict': ring.verdict,
        'ring_saturated': ring.saturated,
    }


def held_until_s(t_s: np.ndarray, smoothed_force_n: np.ndarray, step: Step, t_risen_s: float) -> float:
    """The end of the step's hold: the step's end, or where the force (smoothed) first leaves the
    set point by more than half the step after the rise, less :data:`HOLD_MARGIN_S` (a fault
    that ramps the output down, a breakdown: the ring after it is not the loop's)."""
    after = (t_s >= t_risen_s) & (np.abs(smoothed_force_n - step.to_n) > 0.5 * abs(step.size_n))
    if not np.any(after):
        return step.t_end_s
    return max(t_risen_s, float(t_s[np.flatnonzero(after)[0]]) - HOLD_MARGIN_S)


def hold_ring(t_s: np.ndarray, force_n: np.ndarray, t_from_s: float, t_to_s: float, *,
              false_alarm: float = 1e-3, frequency_hz: float | None = None) -> RingGrowth:
    """:func:`~.spectrum.ring_growth` of the force in [t_from_s, t_to_s): whether its ring grows or
    decays over the hold, at what rate. The ring is at ``frequency_hz`` (a peak already found
    clear of the noise), else the window's dominant spectral peak if it is clear."""
    t_s, y = _check_xy(t_s, force_n)
    sel = (t_s >= t_from_s) & (t_s < t_to_s) & np.isfinite(y)
    return ring_growth(t_s[sel], y[sel], false_alarm=false_alarm, frequency_hz=frequency_hz)
