"""Model-vs-measurement error of the open-loop voltage ramp (§5.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_analysis import load_run, open_loop_error, ramp_samples
from deap_analysis.open_loop import evaluate_model
from deap_analysis.synthetic import K_N_PER_V2, toy_force_model, write_ramp_run

K = 3.0 / 7500.0 ** 2  # N/V²


def model(v):
    return 4.5 - K * np.asarray(v) ** 2


def test_error_metrics_by_hand():
    v = np.array([0.0, 2000.0, 7000.0, 7500.0])
    err = np.array([0.01, -0.02, 0.03, 0.0])  # measured - model [N]
    f = model(v) + err
    r = open_loop_error(v, f, model)
    assert r.samples == 4
    assert r.mse_n2 == pytest.approx((0.01 ** 2 + 0.02 ** 2 + 0.03 ** 2) / 4)  # 3.5e-4 N²
    assert r.rmse_n == pytest.approx(math.sqrt(3.5e-4))  # 18.7 mN
    assert r.mean_error_n == pytest.approx(0.005)
    assert r.max_abs_error_n == pytest.approx(0.03)
    assert r.voltage_at_max_error_v == 7000.0
    measured_at_7kv = 4.5 - K * 7000.0 ** 2 + 0.03  # 1.9167 N
    assert r.max_abs_error_rel == pytest.approx(0.03 / measured_at_7kv)


def test_paper_sized_errors():
    # a constant 10.5 mN error is an RMS error of 10.5 mN (what §5.2 calls the mean square error)
    v = np.linspace(0, 7500, 1000)
    r = open_loop_error(v, model(v) + 0.0105, model)
    assert r.rmse_n == pytest.approx(0.0105) and r.mse_n2 == pytest.approx(0.0105 ** 2)
    assert r.max_abs_error_n == pytest.approx(0.0105)


def test_scalar_only_models_and_masks():
    def scalar_model(v: float) -> float:  # math.* refuses arrays
        return 4.5 - K * math.pow(v, 2)

    v = np.array([0.0, 1000.0, 5000.0, 7600.0])
    f = model(v) + np.array([0.0, 0.001, 0.002, 0.5])  # the last sample is past breakdown
    assert np.allclose(evaluate_model(scalar_model, v), model(v))
    r = open_loop_error(v, f, scalar_model, valid=v <= 7500)
    assert r.samples == 3 and r.max_abs_error_n == pytest.approx(0.002)
    f_nan = f.copy()
    f_nan[1] = np.nan
    assert open_loop_error(v, f_nan, model, valid=v <= 7500).samples == 2


def test_open_loop_error_paths():
    v = np.array([0.0, 1.0])
    with pytest.raises(ValueError, match='equal length'):
        open_loop_error(v, np.zeros(3), model)
    with pytest.raises(ValueError, match='shape'):
        open_loop_error(v, v, model, valid=np.array([True]))
    with pytest.raises(ValueError, match='no finite'):
        open_loop_error(np.array([np.nan]), np.array([1.0]), model)
    with pytest.raises(ValueError, match='model returned no finite'):
        open_loop_error(v, v, lambda x: np.full(np.shape(x), np.nan))


def test_ramp_run_from_a_bag(tmp_path):
    bag = write_ramp_run(tmp_path / 'ramp', duration_s=12.0, rate_hz=100.0, v_max_v=7500.0)
    run = load_run(bag)
    v, f = ramp_samples(run)
    # The synthetic recorder receives the force 10 µs and the HV monitor 40 µs after each
    # 10 ms tick, so the monitor interpolated at a force sample lags it by 30 µs of a
    # 625 V/s ramp, and the first force sample precedes every monitor sample (NaN).
    assert len(v) == len(f) == 1200 and math.isnan(v[0])
    ticks = np.arange(1200) / 100.0
    assert np.allclose(v[1:], 625.0 * (ticks[1:] - 30e-6), rtol=0, atol=1e-6)
    assert np.allclose(f, 4.5 - K * (625.0 * ticks) ** 2, rtol=0, atol=1e-12)
    r = open_loop_error(v, f, toy_force_model)
    top = 625.0 * ticks[-1]
    assert r.samples == 1199
    assert r.max_abs_error_n == pytest.approx(K * (top ** 2 - (top - 625.0 * 30e-6) ** 2), rel=1e-6)
    assert r.voltage_at_max_error_v == pytest.approx(top - 625.0 * 30e-6)
    assert K_N_PER_V2 == pytest.approx(K)
    # a model 1 % too stiff in V² is wrong by about 1 % of K V² at the top of the ramp
    r = open_loop_error(v, f, lambda x: 4.5 - 1.01 * K * np.asarray(x) ** 2)
    assert r.max_abs_error_n == pytest.approx(0.01 * K * top ** 2, rel=2e-3)


def test_ramp_samples_needs_force_and_voltage(tmp_path):
    bag = write_ramp_run(tmp_path / 'ramp', duration_s=1.0, rate_hz=50.0)
    run = load_run(bag)
    run.hv_voltage = type(run.hv_voltage).empty()
    with pytest.raises(ValueError, match='hv_amplifier/voltage'):
        ramp_samples(run)
