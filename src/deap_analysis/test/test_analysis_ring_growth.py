"""A ring's growth rate and damping ratio over a hold (``deap_analysis.spectrum.ring_growth``),
the step verdict built on it (``StepMetrics.stability``), and the PID's held staircase."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from deap_analysis.metrics import MIN_STABILITY_HOLD_S, hold_ring, step_metrics
from deap_analysis.paper_comparison import comparison_rows, held_without_oscillation, lowest_setpoint_n
from deap_analysis.spectrum import ring_growth
from deap_analysis.steps import Step

RATE_HZ = 1000.0
RING_HZ = 39.7  # the clamp and load-cell mode under the default PID
NOISE_N = 6.7e-3  # the load cell's rms noise at 1 kHz
OMEGA = 2 * math.pi * RING_HZ


def ring(sigma_per_s: float, amplitude_n: float, *, duration_s: float = 25.0, seed: int = 0,
         rate_hz: float = RATE_HZ, noise_n: float = NOISE_N) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    rng = np.random.default_rng(seed)
    x = 3.5 + amplitude_n * np.exp(sigma_per_s * t) * np.sin(OMEGA * t + 0.3)
    return t, x + rng.normal(0.0, noise_n, t.shape)


def noise_driven_mode(sigma_per_s: float, rms_n: float, *, duration_s: float = 25.0, seed: int = 0):
    """A damped mode (pole σ ± iω) driven by white noise, plus the load cell's noise."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    rng = np.random.default_rng(seed)
    wn = math.hypot(sigma_per_s, OMEGA)
    zeta = -sigma_per_s / wn
    a = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    system = cont2discrete((a, np.array([[0.0], [wn * wn]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))),
                           1.0 / RATE_HZ)
    _, y, _ = dlsim(system, rng.normal(0.0, 1.0, t.shape))
    y = y[:, 0] * rms_n / np.std(y[:, 0])
    return t, 3.5 + y + rng.normal(0.0, NOISE_N, t.shape)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_growing_ring_in_noise_gives_its_growth_rate(seed):
    # the users' 3.5 N hold: ×e in 10 s, from 0.11 N peak to peak
    t, x = ring(0.1, 0.055, seed=seed)
    g = ring_growth(t, x)
    assert g.verdict == 'growing'
    assert g.growth_rate_per_s == pytest.approx(0.1, abs=0.01)
    assert g.frequency_hz == pytest.approx(RING_HZ, abs=0.05)
    assert g.damping_ratio == pytest.approx(-0.1 / OMEGA, rel=0.1)
    assert g.damping_ratio < 0
    assert g.e_folding_time_s == pytest.approx(10.0, rel=0.1)
    assert g.amplitude_end / g.amplitude_start == pytest.approx(math.exp(0.1 * g.duration_s), rel=0.1)
    assert not g.saturated


@pytest.mark.parametrize('seed', [0, 1])
def test_a_decaying_ring_in_noise_gives_its_decay_rate_until_the_noise(seed):
    # 0.2 N decaying at 0.3 /s reaches the band's noise (≈ 1.5 mN) after ≈ 16 s of the 25
    t, x = ring(-0.3, 0.2, seed=seed)
    g = ring_growth(t, x)
    assert g.verdict == 'decaying'
    assert g.growth_rate_per_s == pytest.approx(-0.3, abs=0.03)
    assert g.damping_ratio == pytest.approx(0.3 / OMEGA, rel=0.1)
    assert g.duration_s < 22.0  # the blocks lost in the noise are left out of the fit
    assert g.noise_amplitude == pytest.approx(1.6e-3, rel=0.3)


@pytest.mark.parametrize('seed', [0, 1])
def test_a_steady_ring_in_noise_neither_grows_nor_decays(seed):
    t, x = ring(0.0, 0.01, seed=seed)
    g = ring_growth(t, x)
    assert g.verdict == 'steady'
    assert abs(g.growth_rate_per_s) < 0.005
    assert g.amplitude_start == pytest.approx(0.01, rel=0.05)
    assert g.envelope_variation < 0.25  # deterministic: not the Rayleigh envelope of noise


def test_noise_alone_has_no_ring():
    t = np.arange(0.0, 25.0, 1.0 / RATE_HZ)
    g = ring_growth(t, 3.5 + np.random.default_rng(3).normal(0.0, NOISE_N, t.shape))
    assert g.verdict == 'none' and math.isnan(g.growth_rate_per_s)
    assert ring_growth(t[:10], t[:10]).verdict == 'none'  # too short


def test_the_true_force_at_100_hz_gives_the_same_growth():
    # /sim/actuator_state: 100 Hz, the 39.7 Hz ring at 2.5 samples per period, no noise
    t, x = ring(0.1, 0.055, rate_hz=100.0, noise_n=0.0)
    g = ring_growth(t, x)
    assert g.verdict == 'growing'
    assert g.growth_rate_per_s == pytest.approx(0.1, abs=0.005)
    assert g.frequency_hz == pytest.approx(RING_HZ, abs=0.05)


def test_a_ring_that_grows_into_a_limit_cycle_is_fitted_on_its_growth():
    t = np.arange(0.0, 25.0, 1.0 / RATE_HZ)
    grown = 0.01 * np.exp(0.5 * t)
    amplitude = grown / np.sqrt(1 + (grown / 0.4) ** 2)  # saturates at 0.4 N after ≈ 7 s
    x = 3.1 + amplitude * np.sin(OMEGA * t) + np.random.default_rng(0).normal(0.0, NOISE_N, t.shape)
    g = ring_growth(t, x)
    assert g.verdict == 'growing' and g.saturated
    assert g.growth_rate_per_s == pytest.approx(0.5, rel=0.2)
    assert g.duration_s < 10.0


def test_a_ring_that_the_noise_drives_through_a_damped_mode_is_not_a_growth():
    t, x = noise_driven_mode(-1.8, 4e-3)  # the clamp mode at 3.5 N with one sample of delay
    g = ring_growth(t, x)
    assert g.verdict in ('steady', 'decaying')
    assert g.envelope_variation > 0.35  # a Rayleigh envelope: ≈ 0.52


# ------------------------------------------------------------------ the step verdict
def _held_step(t_end_s: float) -> Step:
    return Step(index=0, t_start_s=1.0, t_end_s=t_end_s, from_n=3.8, to_n=3.5)


def _step_with_ring(sigma_per_s: float, amplitude_n: float, hold_s: float, seed: int = 0):
    t = np.arange(0.0, 1.0 + hold_s, 1.0 / RATE_HZ)
    rng = np.random.default_rng(seed)
    response = np.where(t < 1.0, 3.8, 3.5 + 0.3 * np.exp(-np.clip(t - 1.0, 0, None) / 0.05))
    after = np.clip(t - 1.0, 0.0, None)
    x = response + np.where(t >= 1.0, amplitude_n * np.exp(sigma_per_s * after) * np.sin(OMEGA * after), 0.0)
    return t, x + rng.normal(0.0, NOISE_N, t.shape)


def test_a_step_held_25_s_with_a_growing_ring_is_growing_and_a_clean_one_stable():
    t, x = _step_with_ring(0.1, 0.02, 25.0)
    m = step_metrics(t, x, _held_step(26.0))
    assert m.ring_verdict == 'growing' and m.stability == 'growing'
    assert m.ring_growth_per_s == pytest.approx(0.1, abs=0.015)
    assert m.ring_frequency_hz == pytest.approx(RING_HZ, abs=0.1)
    assert m.hold_s > MIN_STABILITY_HOLD_S
    assert m.oscillation_grows_or_persists and not held_without_oscillation(m)
    assert m.to_dict()['stability'] == 'growing'
    t, x = _step_with_ring(0.0, 0.0, 25.0)
    clean = step_metrics(t, x, _held_step(26.0))
    assert clean.ring_verdict == 'none' and clean.stability == 'stable'
    assert clean.settled and held_without_oscillation(clean)


def test_a_short_step_cannot_be_called_stable():
    t, x = _step_with_ring(0.0, 0.0, 4.0)
    m = step_metrics(t, x, _held_step(5.0))
    assert m.settled and m.stability == 'undecided' and not held_without_oscillation(m)


def test_a_large_steady_ring_is_a_sustained_oscillation():
    t, x = _step_with_ring(0.0, 0.05, 25.0)
    m = step_metrics(t, x, _held_step(26.0))
    assert m.ring_verdict == 'steady' and m.ring_amplitude_n > m.band_n
    assert m.stability == 'sustained'


def test_hold_ring_takes_only_the_window():
    t, x = ring(0.1, 0.055)
    whole, late = hold_ring(t, x, 0.0, 25.0), hold_ring(t, x, 12.0, 25.0)
    assert whole.growth_rate_per_s == pytest.approx(late.growth_rate_per_s, abs=0.02)
    assert late.amplitude_start > 2.5 * whole.amplitude_start  # it started 12 s later


def test_lowest_setpoint_on_holds_needs_every_level_stable():
    def held(to_n: float, stability_ring: str, amplitude_n: float = 0.0, hold_s: float = 24.5):
        return step_metrics(*_step_with_ring(0.0, 0.0, 3.0), _held_step(4.0)).__class__(
            index=0, t_start_s=0.0, from_n=to_n + 0.3, to_n=to_n, rise_time_s=0.05, overshoot_pct=1.0,
            settling_time_s=0.2, steady_state_error_n=0.0, iae_n_s=0.01, oscillation_amplitude_n=0.0,
            oscillation_frequency_hz=math.nan, peak_n=to_n, band_n=0.003, ring_verdict=stability_ring,
            ring_growth_per_s={'growing': 0.5, 'steady': 0.0, 'decaying': -0.3, 'none': math.nan}[stability_ring],
            ring_amplitude_n=amplitude_n, ring_envelope_variation=0.5, hold_s=hold_s)
    steps = [held(4.0, 'none'), held(3.7, 'steady', 0.002), held(3.4, 'growing', 0.3), held(3.1, 'none')]
    assert lowest_setpoint_n(steps, require_hold=True) == 3.7
    assert lowest_setpoint_n(steps) == 3.7  # a growing ring fails a short step too
    short = [dataclasses.replace(s, hold_s=4.5) for s in steps]
    assert lowest_setpoint_n(short, require_hold=True) is None  # 4.5 s cannot call a level stable
    assert lowest_setpoint_n(short) == 3.7
    rows = comparison_rows(pid_steps=short, pid_hold_steps=steps, pid_hold_basis='each level held 25 s offline')
    table = {r.quantity.split(' (')[0]: r for r in rows}
    row = table['PID: lowest set point without oscillation']
    assert row.ours.startswith('3700 mN (4.00 N: stable') and '3.40 N: growing (σ +0.50/s)' in row.ours
    assert row.difference == '+600 mN (+19%)'
    assert 'each level held 25 s offline' in row.quantity
    assert table['PID: lowest set point reached without oscillation'].ours == '3700 mN'


def test_the_default_pid_held_offline_rings_up_below_3_7_n():
    """The basis of the report's row: the default PID held 22 s per level, at the load cell."""
    from deap_analysis.loop_report import hold_stability_markdown, pid_hold_steps
    from deap_model import DEFAULT_PARAMETERS
    steps = {round(s.to_n, 2): s for s in pid_hold_steps(DEFAULT_PARAMETERS, (4.3, 4.0, 3.7, 3.4), hold_s=22.0)}
    assert steps[4.0].stability == steps[3.7].stability == 'stable'
    assert steps[3.4].stability == 'growing'
    assert 0.2 < steps[3.4].ring_growth_per_s < 1.0  # offline 0.53 /s; the graph's 3.5 N: 0.1 /s
    assert steps[3.4].ring_frequency_hz == pytest.approx(39.6, abs=0.5)
    assert lowest_setpoint_n(list(steps.values()), require_hold=True) == 3.7
    table = hold_stability_markdown(list(steps.values()))
    assert '| 3.40 |' in table and 'growing' in table


def test_the_hold_ends_where_the_force_leaves_the_set_point():
    # a ring growing at 0.25 /s (the graph's 3.5 N) until a fault ramps the output down after 10 s
    t, x = _step_with_ring(0.25, 0.015, 14.0)
    fault = t >= 11.0
    x = np.where(fault, 4.57 - 1.07 * np.exp(-(t - 11.0) / 0.1), x)  # the force back towards the pre-tension
    m = step_metrics(t, x, _held_step(15.0))
    assert m.hold_s == pytest.approx(11.0 - 0.25 - (1.0 + 0.5) - m.rise_time_s, abs=0.15)
    assert m.stability == 'growing'
    assert m.ring_growth_per_s == pytest.approx(0.25, abs=0.03)
