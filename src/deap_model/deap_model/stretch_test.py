"""Simulation of the paper's Sec. 5.1 stretch test (Figs. 5 and 6), vectorised.

An unstretched rectangular sample is clamped between two rigid edges with no
force; then the edge distance grows by 1 mm every 3 minutes until the sample
ruptures. After each increment the force jumps and then decays
("accommodation", Fig. 5): quasi-linear viscoelasticity with the
instantaneous elastic force F_e = (Eq. 20 / λ) / g_∞ · w · z₀, so that the
fully relaxed force is the Ogden force of ``params``. The load cell adds its
noise and ADC quantisation (:mod:`.load_cell`). The end-of-dwell samples are
the (nearly) relaxed points the demo fits Eq. 20 to (Fig. 6).

The whole run (5 h of test at 10 Hz, 180 000 samples) takes tens of
milliseconds: the relaxation recursion runs in ``scipy.signal.lfilter``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from deap_common.checks import require_non_negative, require_positive

from .film import ogden_model, prony_series
from .parameters import DEFAULT_PARAMETERS, Parameters
from .viscoelastic import hereditary_response


@dataclass(frozen=True)
class StretchTestResult:
    """Samples of a simulated stretch test.

    Attributes:
        time_s: sample times [s].
        stretch: λ = edge distance / initial distance [-].
        force_n: load-cell reading, with noise and quantisation [N].
        true_force_n: force without sensor effects [N].
        width_m, thickness_m, initial_length_m: sample geometry (unstretched) [m].
        dwell_end_index: index of the last sample of each dwell at λ > 1 before rupture.
        rupture_time_s: when the sample tore [s].
    """

    time_s: NDArray[np.float64]
    stretch: NDArray[np.float64]
    force_n: NDArray[np.float64]
    true_force_n: NDArray[np.float64]
    width_m: float
    thickness_m: float
    initial_length_m: float
    dwell_end_index: NDArray[np.int64]
    rupture_time_s: float

    @property
    def nominal_stress_pa(self) -> NDArray[np.float64]:
        """Engineering stress of the reading, F / (w z₀) [Pa] (Fig. 6's axis)."""
        return self.force_n / (self.width_m * self.thickness_m)

    def relaxed_points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(λ, engineering stress [Pa]) at the end of each dwell, the points Fig. 6 is fitted to."""
        i = self.dwell_end_index
        return self.stretch[i], self.nominal_stress_pa[i]


def simulate_stretch_test(params: Parameters = DEFAULT_PARAMETERS, *, width_m: float = 0.020,
                          thickness_m: float | None = None, initial_length_m: float = 0.010,
                          step_m: float = 1e-3, dwell_s: float = 180.0, step_duration_s: float = 1.0,
                          sample_rate_hz: float = 10.0, noise_rms_n: float | None = None, seed: int | None = 0,
                          after_rupture_s: float = 30.0) -> StretchTestResult:
    """Simulate the Sec. 5.1 test (module docstring).

    Args:
        params: material (Ogden, Prony, rupture stretch) and load cell.
        width_m: sample width w along the clamps [m].
        thickness_m: sample thickness z₀ [m]; default ``params.film_thickness_m``.
        initial_length_m: initial edge distance L₀ [m].
        step_m: edge-distance increment [m] (the paper: 1 mm).
        dwell_s: time between increments [s] (the paper: 3 min).
        step_duration_s: how long the stage takes for one increment [s], >= 0.
        sample_rate_hz: sampling rate [Hz] (10 Hz keeps the run fast).
        noise_rms_n: load-cell noise [N]; default from ``params`` (noise / C₂).
        seed: seed of the noise (numpy Generator).
        after_rupture_s: how long to keep sampling after rupture [s].
    """
    w = require_positive('width_m', width_m)
    z0 = params.film_thickness_m if thickness_m is None else require_positive('thickness_m', thickness_m)
    length0 = require_positive('initial_length_m', initial_length_m)
    step = require_positive('step_m', step_m)
    dwell = require_positive('dwell_s', dwell_s)
    ramp = require_non_negative('step_duration_s', step_duration_s)
    if ramp >= dwell:
        raise ValueError(f'step_duration_s must be < dwell_s, got {step_duration_s!r} >= {dwell_s!r}')
    rate = require_positive('sample_rate_hz', sample_rate_hz)
    after = require_non_negative('after_rupture_s', after_rupture_s)
    c2 = params.load_cell_sensitivity_v_per_n
    noise = params.load_cell_noise_rms_v / c2 if noise_rms_n is None else require_non_negative('noise_rms_n',
                                                                                                noise_rms_n)
    dt = 1.0 / rate
    n_steps = math.ceil((params.rupture_stretch - 1.0) * length0 / step - 1e-9)
    samples_per_dwell = max(1, round(dwell * rate))
    t_rupture = n_steps * dwell + ramp * (((params.rupture_stretch - 1.0) * length0 / step) - (n_steps - 1))
    n = int(math.ceil((t_rupture + after) * rate)) + 1
    t = np.arange(n) * dt

    started = np.floor(t / dwell + 1e-9)
    into = t - started * dwell
    fraction = np.clip(into / ramp, 0.0, 1.0) if ramp > 0.0 else np.ones_like(t)
    increments = np.where(started >= 1.0, started - 1.0 + fraction, 0.0)
    increments = np.minimum(increments, n_steps)
    stretch = 1.0 + increments * step / length0
    ruptured = stretch >= params.rupture_stretch - 1e-12
    i_rupture = int(np.argmax(ruptured)) if ruptured.any() else n
    stretch = np.minimum(stretch, params.rupture_stretch)

    prony = prony_series(params)
    elastic = ogden_model(params).nominal_stress_pa(stretch) / prony.g_inf * w * z0
    true_force = hereditary_response(prony.relaxation_kernel(), elastic, dt, initial_input=0.0)
    true_force[i_rupture:] = 0.0

    rng = np.random.default_rng(seed)
    lsb = 2.0 * params.adc_range_v / 2 ** params.adc_bits
    half = 2 ** (params.adc_bits - 1)
    signal = c2 * true_force + params.load_cell_offset_v + rng.normal(0.0, 1.0, n) * (noise * c2)
    codes = np.clip(np.round(signal / lsb), -half, half - 1)
    measured = (codes * lsb - params.load_cell_offset_v) / c2

    ends = np.arange(2, n_steps + 1) * samples_per_dwell - 1
    ends = ends[ends < i_rupture]
    return StretchTestResult(time_s=t, stretch=stretch, force_n=measured, true_force_n=true_force, width_m=w,
                             thickness_m=z0, initial_length_m=length0, dwell_end_index=ends.astype(np.int64),
                             rupture_time_s=float(t[i_rupture]) if i_rupture < n else math.inf)
