"""The offline closed loop (deap_sim.closed_loop) and the paper's central result.

The paper (Sec. 5.3, Figs. 8-9): a standard PID tuned for a good step near
4000 mN oscillates with significant overshoot for lower set points (higher
voltages), the oscillation growing as the set point falls, so that set points
below about 3100 mN cannot be reached without risking breakdown; the
nonlinear controller gives a consistent step response at every set point,
without retuning. Here both laws run with the default gains of
config/force_controller.yaml on the staircase 4.3 -> 2.5 N in 0.3 N steps,
with and without the load cell's noise, and the assertions are on computed
step metrics of the film's force (band: 1 % of the 0.3 N step, 3 mN).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_control.laws import PidController, PidGains
from deap_control.laws.film_model import mechanical_force_n
from deap_model import DEFAULT_PARAMETERS
from deap_sim.closed_loop import (
    PAPER_STAIRCASE,
    ClosedLoopRun,
    LoopElements,
    Staircase,
    StepMetrics,
    simulate,
    step_metrics,
    tune_gains,
)
from deap_testing.shipped_laws import defaults, nonlinear_from_config, pid_from_config

NOISE_FREE = DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0)


BAND_N = 0.01 * 0.3          # 1 % of the 0.3 N steps
CASES = {'noise-free': NOISE_FREE, 'noisy': DEFAULT_PARAMETERS}


@pytest.fixture(scope='module')
def runs() -> dict[tuple[str, str], ClosedLoopRun]:
    return {(law, case): simulate(make(), PAPER_STAIRCASE, params=params, seed=0)
            for law, make in (('pid', pid_from_config), ('nonlinear', nonlinear_from_config))
            for case, params in CASES.items()}


def by_setpoint(run: ClosedLoopRun) -> dict[float, StepMetrics]:
    return {round(m.setpoint_n, 1): m for m in step_metrics(run, PAPER_STAIRCASE)}


# ------------------------------------------------------------------ the paper's result
def test_config_is_the_tuned_loop():
    d = defaults()
    # F_mech from the model, calibration at the high-force set point, no law rate limit
    assert d['nonlinear']['mechanical_force_n'] == 0.0
    assert d['nonlinear']['calibration_force_n'] == 4.0
    assert d['nonlinear']['force_filter_s'] == 0.0
    assert d['command_rate_limit_v_per_s'] == 0.0
    assert (d['amplifier_gain_c10'], d['amplifier_offset_c11_v']) == (
        DEFAULT_PARAMETERS.amplifier_gain_c10, DEFAULT_PARAMETERS.amplifier_offset_c11_v)
    # the loop the gains were tuned in: the node's 3 Hz measurement low-pass, one sample of
    # delay, the HV driver's 20 V/s slew, the plant's 40 Hz clamp mode
    assert d['measurement_lowpass_hz'] == 3.0
    assert LoopElements() == LoopElements(sample_period_s=1e-3, delay_samples=1, lowpass_cutoff_hz=3.0,
                                          driver_slew_v_per_s=20.0)
    assert (DEFAULT_PARAMETERS.clamp_mode_frequency_hz, DEFAULT_PARAMETERS.clamp_mode_damping_ratio) == \
        (40.0, 0.02)
    assert PAPER_STAIRCASE.levels_n == (4.3, 4.0, 3.7, 3.4, 3.1, 2.8, 2.5)


@pytest.mark.parametrize('case', CASES)
def test_both_laws_settle_at_the_calibration_force(runs, case):
    for law in ('pid', 'nonlinear'):
        m = by_setpoint(runs[law, case])[4.0]
        assert m.overshoot_pct <= 1.0, law
        assert m.settling_time_s < 0.5, law
        assert m.oscillation_n < BAND_N, law


@pytest.mark.parametrize('case', CASES)
def test_standard_pid_oscillates_below_3_1_n(runs, case):
    run = runs['pid', case]
    m = by_setpoint(run)
    upper, lower = (4.0, 3.7, 3.4), (3.1, 2.8)
    # the overshoot grows at every step down ...
    overshoot = [m[f].overshoot_pct for f in upper + lower]
    assert all(b > a for a, b in zip(overshoot, overshoot[1:])), overshoot
    assert overshoot[-1] > 40.0
    # ... and so does the residual oscillation: settled (inside the band) down to 3.4 N,
    for f in upper:
        assert m[f].settling_time_s < 0.5 and m[f].oscillation_n < BAND_N, f
    # growing, not decaying, from 3.1 N down (the dwell ends before it settles) ...
    for f in lower:
        assert m[f].oscillation_growth > 1.0 and m[f].settling_time_s > 0.8 * PAPER_STAIRCASE.dwell_s, f
    # ... into a sustained oscillation well outside the band at 2.8 N
    assert m[2.8].oscillation_n > 5.0 * BAND_N and m[2.8].settling_time_s == math.inf
    amplitude = [m[f].oscillation_n for f in upper + lower]
    assert amplitude[-1] > 3.0 * amplitude[-2] > 3.0 * max(amplitude[:3])
    if case == 'noise-free':
        assert all(b > a for a, b in zip(amplitude, amplitude[1:])), amplitude
    # the step to 2.5 N undershoots into dielectric breakdown
    assert all(m[f].completed for f in upper + lower) and not m[2.5].completed
    last_step_s = PAPER_STAIRCASE.step_times_s[-1]
    assert last_step_s < run.breakdown_time_s < last_step_s + 0.2


def test_the_pid_oscillation_is_the_clamp_mode(runs):
    """With a rigid mount the same gains settle at every level: the mode makes the oscillation."""
    run = simulate(pid_from_config(), PAPER_STAIRCASE, params=NOISE_FREE.replace(clamp_mode_frequency_hz=0.0))
    m = by_setpoint(run)
    for f in (4.0, 3.7, 3.4, 3.1, 2.8):
        assert m[f].settling_time_s < 0.5 and m[f].oscillation_n < 0.1 * BAND_N, f
    # the oscillation is at the mode's damped frequency, 40 Hz * sqrt(1 - 0.02^2), a little
    # lowered by the loop: count the zero crossings at 2.8 N over the last half second
    ring = runs['pid', 'noise-free']
    t1 = PAPER_STAIRCASE.step_times_s[-1]
    tail = (ring.time_s > t1 - 0.5) & (ring.time_s <= t1)
    y = ring.force_n[tail] - np.mean(ring.force_n[tail])
    crossings = np.count_nonzero(np.diff(np.signbit(y)))
    assert 36.0 <= crossings / 2 / 0.5 <= 41.0


@pytest.mark.parametrize('case', CASES)
def test_nonlinear_law_is_consistent_across_set_points(runs, case):
    run = runs['nonlinear', case]
    assert math.isnan(run.breakdown_time_s)
    metrics = step_metrics(run, PAPER_STAIRCASE)
    assert [round(m.setpoint_n, 1) for m in metrics] == [4.0, 3.7, 3.4, 3.1, 2.8, 2.5]
    assert all(m.completed for m in metrics)
    assert all(m.overshoot_pct <= 1.0 for m in metrics), [m.overshoot_pct for m in metrics]
    assert all(m.oscillation_n < BAND_N for m in metrics)
    settling = [m.settling_time_s for m in metrics]
    assert all(math.isfinite(t) for t in settling)
    assert max(settling) / min(settling) <= 1.5
    # the gain factor did its job: from 1 at 4.0 N down to sqrt(F_es(4.0)/F_es(2.5))
    f_mech = mechanical_force_n()
    at_4_0 = run.time_s < PAPER_STAIRCASE.step_times_s[1]
    assert run.gain_factor[at_4_0][-1] == pytest.approx(1.0, abs=0.01)
    assert run.gain_factor[-1] == pytest.approx(math.sqrt((f_mech - 4.0) / (f_mech - 2.5)), rel=0.02)


# ------------------------------------------------------------------ the machinery
def test_staircase_profile():
    profile = Staircase((4.0, 3.5, 3.0), dwell_s=0.5, lead_in_s=1.0)
    assert profile.duration_s == pytest.approx(2.0)
    assert profile.step_times_s == pytest.approx((1.0, 1.5))
    assert [profile.setpoint_n(t) for t in (0.0, 0.999, 1.0, 1.49, 1.5, 5.0)] == \
        [4.0, 4.0, 3.5, 3.5, 3.0, 3.0]
    with pytest.raises(ValueError, match='dwell_s'):
        Staircase((4.0,), dwell_s=0.0, lead_in_s=1.0)
    with pytest.raises(ValueError, match='levels_n'):
        Staircase((), dwell_s=1.0, lead_in_s=1.0)


def test_loop_elements_validation():
    with pytest.raises(ValueError, match='delay_samples'):
        LoopElements(delay_samples=-1)
    with pytest.raises(ValueError, match='lowpass_cutoff_hz'):
        LoopElements(lowpass_cutoff_hz=math.nan)
    with pytest.raises(ValueError, match='sample_period_s'):
        LoopElements(sample_period_s=0.0)
    with pytest.raises(ValueError, match='driver_slew_v_per_s'):
        LoopElements(driver_slew_v_per_s=-1.0)


def synthetic_run(t: np.ndarray, force: np.ndarray, breakdown_s: float = math.nan) -> ClosedLoopRun:
    zeros = np.zeros_like(t)
    return ClosedLoopRun(time_s=t, setpoint_n=zeros, measured_force_n=force, force_n=force,
                         load_cell_force_n=force, command_v=zeros, v_sig_v=zeros, voltage_v=zeros,
                         gain_factor=zeros, saturated=zeros.astype(bool), breakdown_time_s=breakdown_s)


def test_step_metrics_on_a_hand_made_response():
    profile = Staircase((4.0, 3.0), dwell_s=1.0, lead_in_s=1.0)
    t = np.round(np.arange(1, 2001) * 1e-3, 9)
    force = np.full(t.size, 4.0)
    after = t > 1.0
    # a step down that undershoots by 0.05 N at 1.1 s, then is within 1 % of
    # the 1 N step (10 mN) from 1.3 s on, with a 4 mN peak-to-peak ripple late on
    force[after] = 3.0
    force[(t > 1.05) & (t <= 1.1)] = 2.95
    force[(t > 1.1) & (t <= 1.3)] = 3.02
    late = t > 1.6
    force[late] = 3.0 + 0.002 * np.sign(np.sin(2 * np.pi * 10 * t[late]))
    m = step_metrics(synthetic_run(t, force), profile)[0]
    assert m.step_n == pytest.approx(-1.0)
    assert m.overshoot_pct == pytest.approx(5.0)
    assert m.settling_time_s == pytest.approx(0.301)     # first sample after the last one outside
    assert m.oscillation_n == pytest.approx(0.002)
    # second quarter (1.25-1.5 s): 3.02 then 3.0, half p-p 0.01; last quarter: the 0.002 ripple
    assert m.oscillation_growth == pytest.approx(0.2)
    assert m.completed


def test_step_metrics_of_a_step_cut_by_breakdown():
    profile = Staircase((4.0, 3.0), dwell_s=1.0, lead_in_s=1.0)
    t = np.round(np.arange(1, 1201) * 1e-3, 9)
    m = step_metrics(synthetic_run(t, np.full(t.size, 4.0), breakdown_s=1.2), profile)[0]
    assert not m.completed and m.settling_time_s == math.inf and math.isnan(m.oscillation_growth)


def test_oscillation_growth_of_a_growing_and_a_steady_ripple():
    profile = Staircase((4.0, 3.0), dwell_s=1.0, lead_in_s=1.0)
    t = np.round(np.arange(1, 2001) * 1e-3, 9)
    into = np.clip(t - 1.0, 0.0, None)
    ripple = np.sin(2 * np.pi * 20 * t)
    growing = np.where(t > 1.0, 3.0 + 0.001 * np.exp(into * math.log(4.0) / 0.5) * ripple, 4.0)
    # the amplitude grows x4 every 0.5 s: the last quarter's peak is 4x the second quarter's
    m = step_metrics(synthetic_run(t, growing), profile)[0]
    assert m.oscillation_growth == pytest.approx(4.0, rel=0.05)
    # a steady ripple of 20 mN, twice the 1 % band of the 1 N step: sustained, never settles
    # (a cosine, so that the last sample is at a peak, outside the band)
    steady = np.where(t > 1.0, 3.0 + 0.02 * np.cos(2 * np.pi * 20 * t), 4.0)
    m = step_metrics(synthetic_run(t, steady), profile)[0]
    assert m.oscillation_growth == pytest.approx(1.0, abs=1e-3)
    assert m.oscillation_n == pytest.approx(0.02, rel=1e-9)
    assert m.settling_time_s == math.inf


class _Recorder:
    """A stand-in law: steps its command from 0 to 1 V at the 5th sample."""

    controller_type = 'recorder'

    def __init__(self) -> None:
        self.samples = 0

    def reset(self, command_v=None) -> None:
        self.samples = 0

    def update(self, setpoint_n, measured_force_n, stamp_s):
        self.samples += 1
        command = 1.0 if self.samples >= 5 else 0.0

        class Out:
            command_v = command
            gain_factor = 1.0
            saturated = False
        return Out()


@pytest.mark.parametrize('delay', [0, 1, 3])
def test_transport_delay_and_hold(delay: int):
    """Sample k's command drives the plant over step k+1+delay (zero-order hold)."""
    profile = Staircase((4.0,), dwell_s=1.0, lead_in_s=0.02)
    # an amplifier without lag or slew: V_kv = C10 V_sig + C11 at once (Eq. 12)
    instant = NOISE_FREE.replace(amplifier_tau_s=0.0, amplifier_slew_v_per_s=1e9)
    run = simulate(_Recorder(), profile, params=instant,  # type: ignore[arg-type]
                   elements=LoopElements(delay_samples=delay, lowpass_cutoff_hz=0.0,
                                         driver_slew_v_per_s=0.0))
    assert run.voltage_v[0] == pytest.approx(210.0)           # V_sig = 0 -> C11
    first_high = int(np.flatnonzero(run.voltage_v > 1000.0)[0])
    # the 5th sample (index 4) commands 1 V; the plant sees it one hold later
    assert first_high == 4 + 1 + delay
    assert run.voltage_v[first_high] == pytest.approx(1071.0 + 210.0)
    assert run.v_sig_v[first_high] == 1.0 and run.v_sig_v[first_high - 1] == 0.0


def test_driver_slew_limits_v_sig():
    """The HV driver moves V_sig by at most slew x period per sample: 20 V/s -> 0.02 V per ms."""
    profile = Staircase((4.0,), dwell_s=1.0, lead_in_s=0.2)
    instant = NOISE_FREE.replace(amplifier_tau_s=0.0, amplifier_slew_v_per_s=1e9)
    run = simulate(_Recorder(), profile, params=instant,  # type: ignore[arg-type]
                   elements=LoopElements(delay_samples=1, lowpass_cutoff_hz=0.0, driver_slew_v_per_s=20.0))
    first = 4 + 1 + 1                    # the first sample the 1 V command reaches the amplifier
    assert run.v_sig_v[first - 1] == 0.0
    ramp = run.v_sig_v[first:first + 60]
    expected = np.minimum(0.02 * np.arange(1, 61), 1.0)   # 50 samples to reach 1 V, then held
    assert ramp == pytest.approx(expected, abs=1e-12)
    # the amplifier (no lag, no slew of its own here) follows Eq. 12 on the slewed V_sig
    assert run.voltage_v[first + 24] == pytest.approx(1071.0 * 0.5 + 210.0)
    assert run.command_v[first] == 1.0                    # the law's command is not slewed


def test_lowpass_is_the_controller_filter():
    profile = Staircase((4.0,), dwell_s=1.0, lead_in_s=0.01)
    run = simulate(_Recorder(), profile, params=DEFAULT_PARAMETERS,  # type: ignore[arg-type]
                   elements=LoopElements(lowpass_cutoff_hz=10.0))
    raw = simulate(_Recorder(), profile, params=DEFAULT_PARAMETERS,  # type: ignore[arg-type]
                   elements=LoopElements(lowpass_cutoff_hz=0.0))
    alpha = 1.0 - math.exp(-2.0 * math.pi * 10.0 * 1e-3)
    expected = raw.measured_force_n[0]
    for k in range(1, 10):
        expected += alpha * (raw.measured_force_n[k] - expected)
        assert run.measured_force_n[k] == pytest.approx(expected, rel=1e-12)


def test_tune_gains_improves_on_its_start_point():
    profile = Staircase((4.3, 4.0), dwell_s=1.0, lead_in_s=1.0)
    start = PidGains(kp=1.0, ti_s=0.05, td_s=0.003, derivative_filter_s=0.0003)
    sluggish = step_metrics(simulate(PidController(start), profile, params=NOISE_FREE), profile)[0]
    assert 0.3 < sluggish.settling_time_s < 1.0          # it settles, slowly
    gains, score = tune_gains(PidController, grid=((1.0,), (0.05,), (0.003,)), restarts=1,
                              max_iterations=15, levels_n=(4.3, 4.0), dwell_s=1.0, lead_in_s=1.0)
    assert gains.derivative_filter_s == pytest.approx(gains.td_s / 10.0)
    start_score = sluggish.settling_time_s + 0.2 * max(0.0, sluggish.overshoot_pct - 0.5)
    assert score < 0.8 * start_score
    tuned = step_metrics(simulate(PidController(gains), profile, params=NOISE_FREE), profile)[0]
    assert tuned.settling_time_s + 0.2 * max(0.0, tuned.overshoot_pct - 0.5) == pytest.approx(score)
