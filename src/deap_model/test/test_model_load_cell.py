"""Eq. 14 load cell: sensitivity, ADC quantisation, noise statistics."""

import math
import random
import statistics

import pytest

from deap_model import LoadCell, load_cell_signal_v, quantise_v

C2 = 3e-3 / 22.24


def test_eq14_by_hand():
    assert load_cell_signal_v(22.24, C2) == pytest.approx(3e-3, rel=1e-12)  # full scale: 3 mV
    assert load_cell_signal_v(4.6, C2) == pytest.approx(4.6 * 1.3489208633e-4, rel=1e-9)


def test_quantisation_by_hand():
    # 12 bits over +/-1 V: LSB = 2 / 4096 = 0.48828125 mV; 1 mV -> round(2.048) = 2 codes
    assert quantise_v(0.001, 12, 1.0) == 2 * 0.00048828125
    assert quantise_v(-0.001, 12, 1.0) == -2 * 0.00048828125
    assert quantise_v(5.0, 12, 1.0) == 2047 * 0.00048828125  # saturates at the top code
    assert quantise_v(-5.0, 12, 1.0) == -1.0  # bottom code -2048


def test_default_adc_lsb():
    cell = LoadCell(C2, 0.0)
    # 24 bits over +/-19.53125 mV: 39.0625 mV / 2^24 = 2.3283 nV
    assert cell.lsb_v == pytest.approx(0.0390625 / 2 ** 24, rel=1e-15)


def test_noise_free_reading_is_quantised_eq14():
    cell = LoadCell(C2, 0.0, adc_bits=12, adc_range_v=0.01)
    lsb = 0.02 / 4096
    v = cell.read_v(4.6)
    assert v == round(4.6 * C2 / lsb) * lsb
    assert abs(v - 4.6 * C2) <= lsb / 2


def test_offset_is_added():
    cell = LoadCell(C2, 0.0, offset_v=1e-4)
    assert cell.read_v(0.0) == pytest.approx(1e-4, abs=cell.lsb_v)


def test_noise_statistics():
    cell = LoadCell(C2, 9e-7, rng=random.Random(42))  # 0.03 % of 3 mV FS
    n = 20000
    samples = [cell.read_v(2.0) for _ in range(n)]
    mean = statistics.fmean(samples)
    assert mean == pytest.approx(2.0 * C2, abs=4 * 9e-7 / math.sqrt(n))
    assert statistics.stdev(samples) == pytest.approx(9e-7, rel=0.03)


def test_seeded_noise_is_reproducible():
    a = LoadCell(C2, 9e-7, rng=random.Random(7))
    b = LoadCell(C2, 9e-7, rng=random.Random(7))
    assert [a.read_v(1.0) for _ in range(10)] == [b.read_v(1.0) for _ in range(10)]


def test_errors_name_the_argument():
    for bits in (1, 33, 1.5, True):
        with pytest.raises(ValueError, match='adc_bits'):
            quantise_v(0.0, bits, 1.0)
    with pytest.raises(ValueError, match='adc_range_v'):
        quantise_v(0.0, 12, 0.0)
    with pytest.raises(ValueError, match='signal_v'):
        quantise_v(math.nan, 12, 1.0)
    with pytest.raises(ValueError, match='sensitivity_v_per_n'):
        LoadCell(0.0, 1e-6)
    with pytest.raises(ValueError, match='noise_rms_v'):
        LoadCell(C2, -1e-6)
    with pytest.raises(ValueError, match='force_n'):
        load_cell_signal_v(math.nan, C2)
