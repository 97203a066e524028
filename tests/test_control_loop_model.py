"""The closed loop linearised per set point (deap_control.loop_model) against the offline loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_analysis.spectrum import dominant_peak
from deap_control.laws import PidGains
from deap_control.loop_model import loop_point, plant_gain_n_per_v, pole_sweep
from deap_model import DEFAULT_PARAMETERS, prestretched_film, thickness_m, voltage_for_force_v
from deap_sim.closed_loop import PAPER_STAIRCASE, LoopElements, simulate
from deap_sim.plant import Plant
from deap_testing.shipped_laws import pid_from_config


def test_plant_gain_is_the_slope_of_eq_13():
    for f in (4.0, 3.1, 2.5):
        v, gain = plant_gain_n_per_v(f)
        assert v == pytest.approx(voltage_for_force_v(f))
        c = prestretched_film(DEFAULT_PARAMETERS).electrostatic_coefficient
        expected = -2 * c * v / thickness_m(v) * DEFAULT_PARAMETERS.amplifier_gain_c10  # z nearly constant
        assert gain == pytest.approx(expected, rel=0.01)
    assert plant_gain_n_per_v(2.5)[1] < 1.8 * plant_gain_n_per_v(4.0)[1]  # |dF/dV| ~ V: 1.87x


def test_a_proportional_loop_without_lags_has_the_textbook_pole():
    params = DEFAULT_PARAMETERS.replace(clamp_mode_frequency_hz=0.0, amplifier_tau_s=0.05)
    elements = LoopElements(delay_samples=0, lowpass_cutoff_hz=0.0, sample_period_s=1e-9)
    point = loop_point(PidGains(kp=1.0, ti_s=0.0), 4.0, params, elements)
    g = -point.plant_gain_n_per_v
    real = [p for p in point.poles if abs(p.imag) < 1e-9 and abs(p) < 1e6]
    assert min(real, key=abs).real == pytest.approx(-(1 + g) / 0.05, rel=1e-3)  # 1/(τs+1): s = -(1+K)/τ


def test_the_model_predicts_the_ringing_of_the_offline_loop():
    gains = pid_from_config().gains
    points = pole_sweep(gains, PAPER_STAIRCASE.levels_n)
    zetas = [p.damping_ratio for p in points]
    assert all(a > b for a, b in zip(zetas, zetas[1:]))  # less damped as the set point falls
    run = simulate(pid_from_config(), PAPER_STAIRCASE, params=DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0))
    t0 = PAPER_STAIRCASE.step_times_s[3]  # the step to 3.1 N
    sel = (run.time_s > t0 + 0.5) & (run.time_s < t0 + PAPER_STAIRCASE.dwell_s)
    peak = dominant_peak(run.time_s[sel], run.load_cell_force_n[sel] - 3.1)
    assert peak.clear
    assert peak.frequency_hz == pytest.approx(points[4].frequency_hz, rel=0.05)


def test_the_drive_lag_delays_the_force_and_keeps_its_static_value():
    tau = 0.05
    lagged = Plant(DEFAULT_PARAMETERS.replace(film_drive_tau_s=tau, clamp_mode_frequency_hz=0.0,
                                              load_cell_noise_rms_v=0.0, amplifier_tau_s=0.0,
                                              amplifier_slew_v_per_s=1e9, electrostatic_creep_fraction=0.0), seed=0)
    f_mech = lagged.state.force_n
    forces = []
    for _ in range(1000):
        lagged.step(4.0, True)
        forces.append(lagged.state.force_n)
    drop = f_mech - np.array(forces)
    final = drop[-1]
    assert drop[int(tau / 1e-3) - 1] == pytest.approx(final * (1 - math.exp(-1)), rel=0.02)  # one τ: 63 %
    rigid = Plant(DEFAULT_PARAMETERS.replace(clamp_mode_frequency_hz=0.0, load_cell_noise_rms_v=0.0,
                                             amplifier_tau_s=0.0, amplifier_slew_v_per_s=1e9,
                                             electrostatic_creep_fraction=0.0), seed=0)
    rigid.step(4.0, True)
    assert f_mech - rigid.state.force_n == pytest.approx(final, rel=1e-6)  # DC gain 1
    assert DEFAULT_PARAMETERS.film_drive_tau_s == 0.0  # off by default: no other figure changes


def test_the_slow_pair_and_the_clamp_pair_are_told_apart():
    """LoopPoint.slow is the loop's own ring below half the mode's frequency, .clamp the 40 Hz mode's pair."""
    gains = pid_from_config().gains
    for f in (4.0, 3.1):
        point = loop_point(gains, f)
        assert 30.0 < abs(point.clamp.imag) / (2 * math.pi) < 45.0
        assert point.slow_frequency_hz < 20.0
        assert point.clamp_damping_ratio == pytest.approx(-point.clamp.real / abs(point.clamp))
    # today's PID (drive lag off) takes the clamp mode to about zero damping at 3.4 N (delay 1) ...
    assert loop_point(gains, 3.4).clamp_damping_ratio < 0.01
    # ... a 50 ms drive lag ahead of the mode cuts the loop gain at 40 Hz about 12x: with the PID that
    # tune_gains finds for that plant at 4.0 N the mode is more damped than on its own at every level
    lagged = DEFAULT_PARAMETERS.replace(film_drive_tau_s=0.05)
    tuned = PidGains(kp=5.045, ti_s=0.1736, td_s=0.03516, derivative_filter_s=0.003516)
    for delay in (0, 1, 2):
        points = pole_sweep(tuned, PAPER_STAIRCASE.levels_n, lagged, LoopElements(delay_samples=delay))
        assert all(p.clamp_damping_ratio > 0.02 for p in points)
        # and its slow pair loses damping and gains frequency as the force falls, but stays damped
        zeta = [p.slow_damping_ratio for p in points]
        freq = [p.slow_frequency_hz for p in points]
        assert all(b < a for a, b in zip(zeta, zeta[1:])) and min(zeta) > 0.5, zeta
        assert all(b > a for a, b in zip(freq, freq[1:])), freq
