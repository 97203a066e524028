"""Metrics that noise cannot decide: the noise-aware band, the spectral oscillation
test, and the same verdicts on the measured and the true force of demo-like bags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_analysis import analyze_run, load_run, steps_table_markdown
from deap_analysis.metrics import step_metrics
from deap_analysis.noise import noise_aware_band_n, smoothed, steady_sigma_n, white_noise_sigma
from deap_analysis.report import FORCE_SOURCES
from deap_analysis.spectrum import dominant_peak
from deap_analysis.steps import Step
from deap_analysis.synthetic import write_bench_run
from deap_sim.closed_loop import PAPER_STAIRCASE, Staircase, simulate
from deap_testing.shipped_laws import nonlinear_from_config, pid_from_config

LOAD_CELL_NOISE_N = 6.7e-3  # the simulated load cell at 1 kHz
RATE_HZ = 1000.0


def noisy_first_order(seed: int, noise_n: float = LOAD_CELL_NOISE_N, tau_s: float = 0.1):
    t = np.arange(-1.5, 2.5, 1 / RATE_HZ)
    y = 4.0 - 0.3 * np.where(t >= 0, 1 - np.exp(-np.clip(t, 0, None) / tau_s), 0.0)
    return t, y + np.random.default_rng(seed).normal(0.0, noise_n, t.shape)


def test_white_noise_sigma_sees_noise_not_the_signal():
    t, y = noisy_first_order(1)
    assert white_noise_sigma(y) == pytest.approx(LOAD_CELL_NOISE_N, rel=0.05)
    clean = 4.0 - 0.3 * (1 - np.exp(-np.clip(t, 0, None) / 0.1))
    assert white_noise_sigma(clean) < 1e-5
    assert smoothed(t, clean) is clean or np.array_equal(smoothed(t, clean), clean)  # noise-free: untouched
    assert np.std(smoothed(t, y) - clean) < 0.25 * LOAD_CELL_NOISE_N


def test_band_is_the_larger_of_one_percent_and_three_sigma():
    assert noise_aware_band_n(0.3, 0.5e-3) == pytest.approx(3e-3)  # 1 % wins
    assert noise_aware_band_n(0.3, 2e-3) == pytest.approx(6e-3)    # 3 σ wins
    assert noise_aware_band_n(0.3, math.nan) == pytest.approx(3e-3)
    t = np.arange(0, 2, 1e-3)
    y = 1.0 + 0.2 * t + np.random.default_rng(0).normal(0, 1e-3, t.shape)  # the trend is not noise
    assert steady_sigma_n(t, y, 2.0, 1.0) == pytest.approx(1e-3, rel=0.1)


def test_settling_on_the_load_cell_noise_matches_the_noise_free_step():
    t, _ = noisy_first_order(0)
    step = Step(0, 0.0, 2.5, 4.0, 3.7)
    clean = step_metrics(t, 4.0 - 0.3 * (1 - np.exp(-np.clip(t, 0, None) / 0.1)), step)
    times = []
    for seed in range(8):
        t, y = noisy_first_order(seed)
        m = step_metrics(t, y, step)
        assert m.settled, f'seed {seed}: the noise unsettled a first-order step (band {m.band_n})'
        assert m.band_n >= 3e-3 - 1e-12 and m.noise_sigma_n < 1.5e-3
        assert abs(m.overshoot_pct - clean.overshoot_pct) < 1.0
        assert m.oscillation_amplitude_n == 0.0 and math.isnan(m.oscillation_frequency_hz)
        times.append(m.settling_time_s)
    # 1 % of 0.3 N is reached after τ ln 100 = 0.46 s; a wider 3σ band only makes it earlier
    assert max(times) < 1.2 * clean.settling_time_s and min(times) > 0.6 * clean.settling_time_s


def test_a_spectral_peak_is_clear_only_above_the_noise():
    rng = np.random.default_rng(3)
    t = np.arange(0, 1.25, 1e-3)
    false_alarms = sum(dominant_peak(t, rng.normal(0, LOAD_CELL_NOISE_N, t.shape)).clear for _ in range(40))
    assert false_alarms <= 2  # 1e-3 nominal per record
    sine = 0.01 * np.sin(2 * math.pi * 7.3 * t + 0.4)
    peak = dominant_peak(t, sine + rng.normal(0, LOAD_CELL_NOISE_N, t.shape))
    assert peak.clear and peak.frequency_hz == pytest.approx(7.3, rel=0.03)
    assert peak.amplitude == pytest.approx(0.01, rel=0.15)
    # a slow drift (fewer than two periods in the record) is not an oscillation
    assert not dominant_peak(t, 0.02 * np.sin(2 * math.pi * 0.5 * t)).clear


def test_sustained_oscillation_in_noise_is_reported_with_its_frequency():
    t, y = noisy_first_order(5)
    y = y + np.where(t > 0, 0.02 * np.sin(2 * math.pi * 6.0 * t), 0.0)
    m = step_metrics(t, y, Step(0, 0.0, 2.5, 4.0, 3.7))
    assert not m.settled
    assert m.oscillation_frequency_hz == pytest.approx(6.0, rel=0.05)
    assert m.oscillation_amplitude_n == pytest.approx(0.02, rel=0.3)


# --------------------------------------------------------------------------- demo-like bags
SHORT = Staircase(levels_n=(4.3, 4.0, 3.7, 3.4, 3.1), dwell_s=2.5, lead_in_s=2.0)


@pytest.fixture(scope='module')
def bench_bags(tmp_path_factory):
    d = tmp_path_factory.mktemp('bench')
    bags = {}
    for name, make, profile in (('pid', pid_from_config, SHORT), ('nonlinear', nonlinear_from_config,
                                                                  PAPER_STAIRCASE)):
        run = simulate(make(), profile)
        assert math.isnan(run.breakdown_time_s)
        bags[name] = write_bench_run(d / name, t_s=run.time_s, setpoint_n=run.setpoint_n,
                                     measured_force_n=run.raw_force_n, true_force_n=run.force_n,
                                     load_cell_force_n=run.load_cell_force_n,
                                     voltage_v=run.voltage_v, controller_type=name)
    return bags


@pytest.mark.parametrize('name', ['pid', 'nonlinear'])
def test_measured_force_gives_the_verdicts_of_the_true_force(bench_bags, name):
    run = load_run(bench_bags[name])
    measured, true = analyze_run(run, force='measured'), analyze_run(run, force='true')
    assert measured.force_source == 'measured force (/load_cell/wrench)'
    assert true.force_source == FORCE_SOURCES['true'] and 'load_cell_force_n' in true.force_source
    assert len(measured.steps) == len(true.steps) >= 4
    for m, g in zip(measured.steps, true.steps):
        where = f'{name} step to {g.to_n:.1f} N'
        assert abs(m.overshoot_pct - g.overshoot_pct) <= 1.0, where
        assert m.settled == g.settled, where
        assert (m.oscillation_amplitude_n > 0) == (g.oscillation_amplitude_n > 0), where
        if g.oscillation_amplitude_n > 0:
            assert m.oscillation_frequency_hz == pytest.approx(g.oscillation_frequency_hz, rel=0.1), where
    table = steps_table_markdown(measured)
    assert 'measured force (/load_cell/wrench)' in table and '3 σ of the steady force before the step' in table


def test_nonlinear_law_settles_consistently_on_the_measured_force(bench_bags):
    steps = analyze_run(load_run(bench_bags['nonlinear'])).steps
    times = [s.settling_time_s for s in steps]
    assert all(s.settled for s in steps), times
    assert max(times) <= 1.5 * min(times), times  # 4.0 ... 2.5 N


def test_the_report_and_analyze_give_the_same_numbers_for_the_same_force(bench_bags, tmp_path):
    import json

    from deap_analysis.cli import main
    from deap_bench.report_writer import ReportInputs, RunRecord, write_report
    report = write_report(tmp_path / 'report', ReportInputs(pid=RunRecord('pid', bench_bags['pid'])))
    assert report.metrics['pid']['force_used'] == FORCE_SOURCES['true']
    assert main([str(bench_bags['pid']), '--force', 'true', '--no-plots', '--json', str(tmp_path / 'a.json')]) == 0
    ours = json.loads((tmp_path / 'a.json').read_text())['runs'][0]
    assert ours['force_source'] == report.metrics['pid']['force_used']
    keys = ('overshoot_pct', 'settling_time_s', 'band_n', 'oscillation_amplitude_n')
    assert [[s[k] for k in keys] for s in ours['steps']] == \
        [[s[k] for k in keys] for s in json.loads((tmp_path / 'report' / 'metrics.json').read_text())['pid']['steps']]
    readme = report.path.read_text()
    assert '3 σ of the steady force before the step' in readme and 'The closed loop explained' in readme
