"""Tests of the load-cell processing (deap_driver.load_cell_logic): Eq. 14, tare, filter, checks."""

import math

import pytest

from deap_driver.load_cell_logic import (
    LoadCellLogic,
    LoadCellSettings,
    calibrate,
    lowpass_alpha,
)

C2 = 3.0e-3 / 22.24  # V/N, Eq. 14 of the paper


def test_eq14_calibration_by_hand():
    logic = LoadCellLogic()
    assert logic.settings.c2_v_per_n == pytest.approx(1.3489208633e-4, rel=1e-9)
    r = logic.process(0.0, 1.5e-3)
    assert r.force_n == pytest.approx(11.12)       # half of full scale
    assert r.raw_force_n == pytest.approx(11.12)
    assert r.signal_v == 1.5e-3 and r.stamp_s == 0.0 and r.in_range
    assert logic.process(0.001, 3.0e-3).force_n == pytest.approx(22.24)
    assert logic.process(0.002, 0.0).force_n == 0.0
    # With an offset: (1.5 mV - 0.1 mV) / (3 mV / 22.24 N) = 10.378666... N
    assert calibrate(1.5e-3, 1.0e-4, C2) == pytest.approx(1.4 * 22.24 / 3.0)
    offset = LoadCellLogic(LoadCellSettings(offset_v=1.0e-4))
    assert offset.process(0.0, 1.5e-3).force_n == pytest.approx(10.3786666667)


def test_negative_c2_flips_the_sign():
    logic = LoadCellLogic(LoadCellSettings(c2_v_per_n=-C2))
    assert logic.process(0.0, 1.5e-3).force_n == pytest.approx(-11.12)


# ----------------------------------------------------------------------- tare
def test_tare_uses_mean_of_last_n_samples():
    logic = LoadCellLogic(LoadCellSettings(tare_samples=4))
    for k, v in enumerate([9.0e-3, 1.0e-4, 3.0e-4, 2.0e-4, 4.0e-4]):  # first one falls out
        logic.process(0.001 * k, v)
    assert logic.tare() == pytest.approx(2.5e-4)
    assert logic.offset_v == pytest.approx(2.5e-4)
    assert logic.process(0.01, 2.5e-4).force_n == pytest.approx(0.0, abs=1e-12)
    assert logic.process(0.011, 2.5e-4 + C2).force_n == pytest.approx(1.0)


def test_tare_needs_enough_samples():
    logic = LoadCellLogic(LoadCellSettings(tare_samples=10))
    for k in range(9):
        logic.process(0.001 * k, 1.0e-4)
    with pytest.raises(ValueError, match='needs 10 samples, only 9'):
        logic.tare()
    assert logic.offset_v == 0.0


def test_tare_refused_when_stale():
    logic = LoadCellLogic(LoadCellSettings(tare_samples=1))
    logic.process(0.0, 1.0e-4)
    with pytest.raises(ValueError, match='stale'):
        logic.tare(now_s=1.0)
    assert logic.tare(now_s=0.05) == pytest.approx(1.0e-4)


def test_tare_takes_effect_on_the_filtered_force_at_once():
    logic = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=1.0, tare_samples=50))
    for k in range(50):
        logic.process(0.001 * k, 2.0e-4)
    logic.tare()
    assert logic.process(0.05, 2.0e-4).force_n == pytest.approx(0.0, abs=1e-12)


def test_reconfigure_offset_replaces_tare_and_keeps_buffer():
    logic = LoadCellLogic(LoadCellSettings(tare_samples=2))
    logic.process(0.0, 1.0e-4)
    logic.process(0.001, 3.0e-4)
    logic.tare()
    logic.reconfigure(LoadCellSettings(tare_samples=2, offset_v=5.0e-5))
    assert logic.offset_v == 5.0e-5
    logic.reconfigure(LoadCellSettings(tare_samples=3, offset_v=5.0e-5, lowpass_cutoff_hz=5.0))
    assert logic.offset_v == 5.0e-5               # unchanged offset setting: kept
    with pytest.raises(ValueError, match='needs 3'):
        logic.tare()


# --------------------------------------------------------------------- filter
def test_filter_off_passes_samples_through():
    logic = LoadCellLogic()
    logic.process(0.0, 0.0)
    assert logic.process(0.001, 1.0e-3).force_n == pytest.approx(1.0e-3 / C2)
    assert lowpass_alpha(0.0, 0.001) == 1.0


def test_first_order_step_response_by_hand():
    fc, dt, s = 10.0, 0.001, 1.0e-3
    logic = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=fc))
    logic.process(0.0, 0.0)
    first = logic.process(dt, s)
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * dt)     # 0.06089...
    assert alpha == pytest.approx(0.0608986, abs=1e-6)
    assert first.force_n == pytest.approx(alpha * s / C2)
    assert first.raw_force_n == pytest.approx(s / C2)
    r = first
    for k in range(2, 101):
        r = logic.process(k * dt, s)
    # After 0.1 s = one time constant times 2*pi: 1 - exp(-2*pi) of the step.
    assert r.force_n == pytest.approx((1.0 - math.exp(-2.0 * math.pi)) * s / C2, rel=1e-9)


def test_filter_uses_actual_sample_spacing():
    fc, s = 5.0, 1.0e-3
    a = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=fc))
    b = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=fc))
    a.process(0.0, 0.0)
    b.process(0.0, 0.0)
    a.process(0.003, s)
    ra = a.process(0.010, s)          # steps of 3 ms and 7 ms
    rb = b.process(0.010, s)          # one step of 10 ms
    expected = (1.0 - math.exp(-2.0 * math.pi * fc * 0.010)) * s / C2
    assert ra.force_n == pytest.approx(expected, rel=1e-12)
    assert rb.force_n == pytest.approx(expected, rel=1e-12)


def test_reset_filter_restarts_from_next_sample():
    logic = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=1.0))
    logic.process(0.0, 0.0)
    logic.reset_filter()
    assert logic.process(0.001, 1.0e-3).force_n == pytest.approx(1.0e-3 / C2)


# ------------------------------------------------------------- never a NaN
@pytest.mark.parametrize('stamp, signal', [(0.0, math.nan), (0.0, math.inf), (0.0, -math.inf),
                                           (math.nan, 1.0e-4), (math.inf, 1.0e-4)])
def test_non_finite_samples_are_dropped_and_counted(stamp, signal):
    logic = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=10.0))
    assert logic.process(stamp, signal) is None
    assert logic.counters.dropped == 1 and logic.counters.non_finite == 1
    assert logic.counters.samples == 0
    r = logic.process(1.0, 1.0e-4)                   # the filter was not poisoned
    assert math.isfinite(r.force_n) and r.force_n == pytest.approx(1.0e-4 / C2)


def test_non_increasing_stamps_are_dropped():
    logic = LoadCellLogic()
    logic.process(1.0, 1.0e-4)
    assert logic.process(1.0, 2.0e-4) is None
    assert logic.process(0.5, 2.0e-4) is None
    assert logic.counters.out_of_order == 2 and logic.counters.dropped == 2
    assert logic.process(1.001, 2.0e-4) is not None
    assert logic.counters.samples == 2


def test_received_non_finite_is_dropped():
    logic = LoadCellLogic()
    assert logic.process(0.0, 1.0e-4, received_s=math.nan) is None
    assert logic.counters.non_finite == 1


# --------------------------------------------------------------------- range
def test_out_of_rated_range_is_flagged_counted_and_returned():
    logic = LoadCellLogic()
    over = logic.process(0.0, 23.0 * C2)
    assert over is not None and not over.in_range and over.force_n == pytest.approx(23.0)
    under = logic.process(0.001, -22.5 * C2)
    assert not under.in_range
    edge = logic.process(0.002, 22.24 * C2 * (1 - 1e-12))
    assert edge.in_range
    assert logic.counters.out_of_range == 2 and logic.counters.samples == 3


def test_configured_range_and_rated_capacity_both_apply():
    logic = LoadCellLogic(LoadCellSettings(force_min_n=-1.0, force_max_n=5.0))
    assert logic.process(0.0, 6.0 * C2).in_range is False
    assert logic.process(0.001, -2.0 * C2).in_range is False
    assert logic.process(0.002, 4.0 * C2).in_range is True
    wide = LoadCellLogic(LoadCellSettings(force_min_n=-100.0, force_max_n=100.0,
                                          rated_capacity_n=22.24))
    assert wide.process(0.0, 30.0 * C2).in_range is False


def test_range_uses_raw_force_not_filtered():
    logic = LoadCellLogic(LoadCellSettings(lowpass_cutoff_hz=0.1))
    logic.process(0.0, 0.0)
    r = logic.process(0.001, 30.0 * C2)
    assert r.force_n < 1.0 and not r.in_range


# --------------------------------------------------------------------- stale
def test_staleness_and_transition_counter():
    # Binary-exact times, so "exactly the timeout" is exact.
    logic = LoadCellLogic(LoadCellSettings(stale_timeout_s=0.125))
    assert logic.is_stale(0.0)                     # nothing received yet
    logic.process(1.0, 1.0e-4)
    assert not logic.is_stale(1.125)               # exactly the timeout: fresh
    assert logic.is_stale(1.126)
    assert logic.is_stale(2.0)
    assert logic.counters.stale == 1               # one transition, not one per call
    logic.process(2.0, 1.0e-4, received_s=2.5)     # staleness uses the receive time
    assert not logic.is_stale(2.625)
    assert logic.is_stale(2.75)
    assert logic.counters.stale == 2


# ------------------------------------------------------------------ settings
@pytest.mark.parametrize('kwargs, name', [
    ({'c2_v_per_n': 0.0}, 'c2_v_per_n'),
    ({'c2_v_per_n': math.nan}, 'c2_v_per_n'),
    ({'force_min_n': 5.0, 'force_max_n': 5.0}, 'force_min_n'),
    ({'lowpass_cutoff_hz': -1.0}, 'lowpass_cutoff_hz'),
    ({'tare_samples': 0}, 'tare_samples'),
    ({'tare_samples': 2.5}, 'tare_samples'),
    ({'stale_timeout_s': math.inf}, 'stale_timeout_s'),
])
def test_settings_reject_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        LoadCellSettings(**kwargs)


def test_int_accepted_for_float_setting():
    s = LoadCellSettings(lowpass_cutoff_hz=5)
    assert isinstance(s.lowpass_cutoff_hz, float) and s.lowpass_cutoff_hz == 5.0
