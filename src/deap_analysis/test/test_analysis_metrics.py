"""Step detection and step-response metrics against responses whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from deap_analysis.loader import sample_and_hold
from deap_analysis.metrics import (
    largest_gap_s,
    oscillation,
    overshoot_pct,
    rise_time,
    settling_time,
    step_metrics,
    zero_crossings,
)
from deap_analysis.steps import Step, detect_steps

# --- first order: y = Δ (1 - exp(-t/τ)) ----------------------------------------------------
TAU = 0.1


def first_order(t, tau=TAU):
    return np.where(t >= 0, 1 - np.exp(-np.clip(t, 0, None) / tau), 0.0)


def test_first_order_step_metrics_by_hand():
    t = np.arange(-0.5, 2.0, 1e-4)
    step = Step(0, 0.0, 2.0, 1.0, 2.0)  # 1 N -> 2 N at t = 0
    y = 1.0 + first_order(t)
    m = step_metrics(t, y, step)
    assert m.rise_time_s == pytest.approx(TAU * math.log(9), rel=1e-4)  # 10 % -> 90 %
    assert m.overshoot_pct == 0.0
    assert m.settling_time_s == pytest.approx(TAU * math.log(100), rel=1e-4)  # |e| = 1 % of the step
    assert m.iae_n_s == pytest.approx(TAU * (1 - math.exp(-2.0 / TAU)), rel=1e-4)
    assert m.steady_state_error_n == pytest.approx(0.0, abs=1e-8)
    assert m.oscillation_amplitude_n == 0.0 and math.isnan(m.oscillation_frequency_hz)
    assert m.band_n == pytest.approx(0.01) and m.settled


def test_samples_that_start_after_the_step_count_from_the_step():
    t = np.arange(-0.2, 2.0, 1e-3) + 0.0005  # no sample at the step (t = 0): the first is 0.5 ms late
    step = Step(0, 0.0, 2.0, 1.0, 2.0)
    m = step_metrics(t, 1.0 + first_order(t), step)
    assert m.settling_time_s == pytest.approx(TAU * math.log(100), abs=1e-5)
    # the 0.5 ms before the first sample, at the held value (error 1 N), belong to the IAE
    assert m.iae_n_s == pytest.approx(TAU, rel=2e-5)


def test_band_relative_to_the_set_point():
    t = np.arange(0.0, 2.0, 1e-4)
    step = Step(0, 0.0, 2.0, 4.0, 3.5)  # a 0.5 N step down to 3.5 N
    y = 4.0 - 0.5 * first_order(t)
    by_step = step_metrics(t, y, step, band_basis='step')
    by_setpoint = step_metrics(t, y, step, band_basis='setpoint')
    assert by_step.settling_time_s == pytest.approx(TAU * math.log(0.5 / 0.005), rel=1e-4)
    assert by_setpoint.band_n == pytest.approx(0.035)
    assert by_setpoint.settling_time_s == pytest.approx(TAU * math.log(0.5 / 0.035), rel=1e-4)
    assert by_step.rise_time_s == pytest.approx(TAU * math.log(9), rel=1e-4)  # sign of the step cancels


def test_steady_state_error_of_a_response_that_falls_short():
    t = np.arange(0.0, 3.0, 1e-3)
    step = Step(0, 0.0, 3.0, 2.0, 3.0)
    y = 2.0 + 0.95 * first_order(t)  # ends 50 mN below the set point
    m = step_metrics(t, y, step)
    assert m.steady_state_error_n == pytest.approx(0.05, rel=1e-6)  # e = set point - measured > 0
    assert math.isnan(m.settling_time_s) and not m.settled  # 50 mN off: never inside a 10 mN band
    # r = 0.95 (1 - exp(-t/τ)) reaches 0.1 at τ ln(0.95/0.85) and 0.9 at τ ln(19)
    assert m.rise_time_s == pytest.approx(TAU * (math.log(19) - math.log(0.95 / 0.85)), rel=1e-4)


# --- second order: ω_n² / (s² + 2ζω_n s + ω_n²) ---------------------------------------------
ZETA, WN = 0.3, 2 * math.pi * 2.0
WD = WN * math.sqrt(1 - ZETA ** 2)


def second_order(t):
    tp = np.clip(t, 0, None)
    s = 1 - np.exp(-ZETA * WN * tp) * (np.cos(WD * tp) + ZETA / math.sqrt(1 - ZETA ** 2) * np.sin(WD * tp))
    return np.where(t >= 0, s, 0.0)


def test_second_order_step_metrics_by_hand():
    t = np.arange(0.0, 6.0, 1e-3)
    step = Step(0, 0.0, 6.0, 4.0, 3.5)  # down 0.5 N, as the paper's staircase goes
    y = 4.0 - 0.5 * second_order(t)
    m = step_metrics(t, y, step)

    mp = math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA ** 2))  # 0.3723
    assert m.overshoot_pct == pytest.approx(100 * mp, abs=1e-3)
    assert m.peak_n == pytest.approx(4.0 - 0.5 * second_order(np.array([math.pi / WD]))[0], abs=1e-6)
    # the frequency is a spectral peak's: within 1 % of ω_d for a ring that decays in 2 s
    assert m.oscillation_frequency_hz == pytest.approx(WD / (2 * math.pi), rel=1e-2)  # 1.908 Hz
    assert m.oscillation_amplitude_n == pytest.approx(0.5 * (mp + mp ** 2) / 2, rel=1e-3)

    s = lambda x: float(second_order(np.array([x]))[0])  # noqa: E731
    t10 = brentq(lambda x: s(x) - 0.1, 0, math.pi / WD)
    t90 = brentq(lambda x: s(x) - 0.9, 0, math.pi / WD)
    assert m.rise_time_s == pytest.approx(t90 - t10, abs=1e-5)  # linear interpolation of 1 ms samples

    # settling: the last time |1 - s(t)| = 1 %, found on the analytic response
    e = lambda x: abs(1 - s(x)) - 0.01  # noqa: E731
    grid = np.arange(0.0, 6.0, 1e-3)
    last = max(i for i in range(len(grid) - 1) if e(grid[i]) > 0 >= e(grid[i + 1]))
    t_settle = brentq(e, grid[last], grid[last + 1])
    assert m.settling_time_s == pytest.approx(t_settle, abs=1e-4)

    iae, _ = quad(lambda x: 0.5 * abs(1 - s(x)), 0, 6.0, limit=400)
    assert m.iae_n_s == pytest.approx(iae, rel=1e-4)


def test_more_damping_means_less_overshoot_and_no_oscillation():
    t = np.arange(0.0, 5.0, 1e-3)
    step = Step(0, 0.0, 5.0, 0.0, 1.0)
    zeta = 0.9
    wd = WN * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * WN * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    m = step_metrics(t, y, step)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), abs=1e-3)
    assert m.oscillation_amplitude_n == 0.0  # the 0.15 % overshoot never leaves the 1 % band twice


def test_zero_crossings_ignore_noise_inside_the_hysteresis():
    t = np.arange(0.0, 2.0, 1e-4)
    x = np.sin(2 * math.pi * 3 * t + 0.3) + 0.02 * np.random.default_rng(1).standard_normal(t.shape)
    tc = zero_crossings(t, x, hysteresis=0.2)
    assert len(tc) == 12  # 3 Hz for 2 s: 12 sign changes
    expected = (np.arange(1, 13) * math.pi - 0.3) / (2 * math.pi * 3)
    assert np.allclose(tc, expected, atol=3e-3)
    assert len(zero_crossings(t, x, hysteresis=0.0)) > 12  # noise counts without hysteresis
    amp, freq, n = oscillation(t, np.sin(2 * math.pi * 3 * t + 0.3), 0.2)
    assert (n, freq) == (12, pytest.approx(3.0, rel=1e-6))
    assert amp == pytest.approx(1.0, abs=1e-6)
    assert oscillation(t, np.ones_like(t), 0.1) == (0.0, pytest.approx(math.nan, nan_ok=True), 0)


def test_primitive_metric_edge_cases():
    t = np.array([0.0, 1.0, 2.0])
    assert rise_time(t, np.array([0.0, 0.5, 1.0])) == pytest.approx(1.6)  # 0.2 s -> 1.8 s
    assert math.isnan(rise_time(t, np.array([0.0, 0.5, 0.6])))
    assert overshoot_pct(np.array([0.0, 1.2, 1.0])) == pytest.approx(20.0)
    assert settling_time(t, np.array([0.0, 0.0, 0.0]), 0.1) == 0.0
    assert math.isnan(settling_time(t, np.array([0.0, 0.0, 1.0]), 0.1))
    assert settling_time(t, np.array([1.0, 0.0, 0.0]), 0.5) == pytest.approx(0.5)
    with pytest.raises(ValueError, match='low < high'):
        rise_time(t, t, 0.9, 0.1)
    with pytest.raises(ValueError, match='band'):
        settling_time(t, t, 0.0)
    with pytest.raises(ValueError, match='sorted'):
        settling_time(t[::-1], t, 0.1)
    with pytest.raises(ValueError, match='equal length'):
        rise_time(t, t[:2])


def test_step_metrics_error_paths():
    t = np.arange(0.0, 1.0, 1e-3)
    with pytest.raises(ValueError, match='zero size'):
        step_metrics(t, t, Step(0, 0.0, 1.0, 2.0, 2.0))
    with pytest.raises(ValueError, match='band_basis'):
        step_metrics(t, t, Step(0, 0.0, 1.0, 0.0, 1.0), band_basis='peak')
    with pytest.raises(ValueError, match='settling_band'):
        step_metrics(t, t, Step(0, 0.0, 1.0, 0.0, 1.0), settling_band=1.5)
    with pytest.raises(ValueError, match='force samples'):
        step_metrics(t, t, Step(0, 5.0, 6.0, 0.0, 1.0))
    with pytest.raises(ValueError, match='zero set point'):
        step_metrics(t, t, Step(0, 0.0, 1.0, 1.0, 0.0), band_basis='setpoint')


def test_detect_steps_of_a_staircase_published_at_1khz():
    t = np.arange(0.0, 10.0, 1e-3)
    sp = np.select([t < 2, t < 5, t < 8], [4.0, 3.5, 3.0], 3.5)
    steps = detect_steps(t, sp, t_end_s=10.5)
    assert [(s.t_start_s, s.from_n, s.to_n) for s in steps] == [
        (pytest.approx(2.0), 4.0, 3.5), (pytest.approx(5.0), 3.5, 3.0), (pytest.approx(8.0), 3.0, 3.5)]
    assert [s.t_end_s for s in steps] == [pytest.approx(5.0), pytest.approx(8.0), 10.5]
    assert [s.index for s in steps] == [0, 1, 2] and steps[1].size_n == -0.5


def test_detect_steps_merges_levels_that_do_not_hold():
    t = np.array([0.0, 1.0, 1.01, 1.02, 3.0, 4.0])
    sp = np.array([4.0, 3.8, 3.6, 3.5, 3.5, 3.5])  # a quick ramp 4 -> 3.5 at t = 1 s
    steps = detect_steps(t, sp, min_hold_s=0.5)
    assert [(s.t_start_s, s.from_n, s.to_n) for s in steps] == [(1.02, 4.0, 3.5)]
    assert len(detect_steps(t, sp)) == 3  # without a minimum hold every change is a step
    assert detect_steps(t, np.full(6, 2.0)) == []
    assert detect_steps(t[:1], sp[:1]) == []
    assert detect_steps(t, sp + np.array([0, 0, 0, 0, 1e-9, 0]), min_step_n=1e-6, min_hold_s=0.5) == steps


def test_detect_steps_errors():
    with pytest.raises(ValueError, match='equal length'):
        detect_steps(np.arange(3.0), np.arange(2.0))
    with pytest.raises(ValueError, match='sorted'):
        detect_steps(np.array([0.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match='min_step_n'):
        detect_steps(np.arange(3.0), np.zeros(3), min_step_n=0)
    with pytest.raises(ValueError, match='min_hold_s'):
        detect_steps(np.arange(3.0), np.zeros(3), min_hold_s=-1)


def test_sample_and_hold():
    t = np.array([1.0, 2.0, 4.0])
    v = np.array([10.0, 20.0, 40.0])
    out = sample_and_hold(np.array([0.5, 1.0, 1.5, 3.9, 4.0, 9.0]), t, v)
    assert np.array_equal(out[1:], [10.0, 10.0, 20.0, 40.0, 40.0]) and math.isnan(out[0])
    assert np.all(np.isnan(sample_and_hold(np.array([1.0]), np.array([]), np.array([]))))
    with pytest.raises(ValueError, match='differ in length'):
        sample_and_hold(t, t, v[:2])


def test_largest_gap_between_the_stamps_in_a_window():
    t = np.arange(0.0, 1.0, 0.001)
    stamps = t - 0.0005                                   # stamped half a period before receipt
    stamps[400:430] = np.nan                              # no stamp: not counted
    keep = np.ones_like(t, dtype=bool)
    keep[600:625] = False                                 # 25 samples lost: a 26 ms gap
    t, stamps = t[keep], stamps[keep]
    assert largest_gap_s(t, stamps, 0.0, 0.35) == pytest.approx(0.001)
    assert largest_gap_s(t, stamps, 0.5, 0.8) == pytest.approx(0.026)
    assert largest_gap_s(t, stamps, 0.0, 1.0) == pytest.approx(0.031)   # across the NaN stamps
    assert math.isnan(largest_gap_s(t, stamps, 2.0, 3.0))
    with pytest.raises(ValueError):
        largest_gap_s(t[::-1], stamps, 0.0, 1.0)


def test_the_report_says_what_hv_limits_a_run_had():
    from deap_analysis.report import safety_limits_lines

    config = {'nodes': {'/hv_amplifier': {'v_kv_max_v': 6000.0, 'slew_rate_v_per_s': 10.0,
                                          'backend': 'sim'}}}
    updates = [(12.5, {'nodes': {'/hv_amplifier': {'v_kv_max_v': 5000.0}}}),
               (13.0, {'nodes': {'/force_controller': {'pid.kp': 2.0}}})]
    lines = safety_limits_lines(config, updates)
    assert lines[0].startswith('HV limits at the start: HV 6000 V (V_sig 5.4062 V), slew 10 V/s')
    assert lines[1:] == ['HV limits changed at 12.50 s: v_kv_max_v = 5000']
    assert 'not recorded' in safety_limits_lines(None)[0]
    # a run recorded in a namespace: its own HV driver's, not the root namespace's
    moved = {'recorder': {'namespace': '/bench2'}, 'nodes': {'/bench2/hv_amplifier': config['nodes']['/hv_amplifier']}}
    assert safety_limits_lines(moved)[0] == lines[0]
    assert safety_limits_lines({**moved, 'recorder': {}})[0].endswith('(no parameters of /hv_amplifier in the bag)')
