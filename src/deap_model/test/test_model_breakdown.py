"""Stretch-dependent dielectric breakdown field and the breakdown voltage of the default film."""

import math

import pytest

from deap_model import (
    DEFAULT_PARAMETERS,
    breakdown_field_v_per_m,
    breakdown_voltage_v,
    is_breakdown,
    prestretched_film,
    thickness_m,
)


def test_breakdown_field_by_hand():
    assert breakdown_field_v_per_m(1.0, 18e6, 0.942) == pytest.approx(18e6)  # Kofod 2001, unstretched
    # 18 MV/m * 23^0.942 = 18e6 * exp(0.942 ln 23) = 345.2 MV/m
    assert breakdown_field_v_per_m(23.0, 18e6, 0.942) == pytest.approx(18e6 * math.exp(0.942 * math.log(23)),
                                                                      rel=1e-12)
    assert 344e6 < breakdown_field_v_per_m(23.0, 18e6, 0.942) < 346e6
    assert breakdown_field_v_per_m(23.0, 18e6, 0.0) == pytest.approx(18e6)


def test_breakdown_field_rises_with_stretch():
    fields = [breakdown_field_v_per_m(a, 18e6, 0.942) for a in (1.0, 4.0, 16.0, 23.0, 36.0)]
    assert fields == sorted(fields)


def test_default_breakdown_voltage_is_about_7_5_kv():
    v = breakdown_voltage_v(DEFAULT_PARAMETERS)
    assert 7.4e3 < v < 7.6e3  # paper Sec. 5.2: approximately 7.5 kV
    z = thickness_m(v, DEFAULT_PARAMETERS)
    eb = breakdown_field_v_per_m(0.5e-3 / z, 18e6, 0.942)
    assert v / z == pytest.approx(eb, rel=1e-9)
    assert prestretched_film(DEFAULT_PARAMETERS).breakdown_field_v_per_m == pytest.approx(
        breakdown_field_v_per_m(23.0, 18e6, 0.942), rel=1e-12)


def test_breakdown_voltage_follows_the_field_model():
    stronger = DEFAULT_PARAMETERS.replace(breakdown_field_unstretched_v_per_m=20e6)
    assert breakdown_voltage_v(stronger) == pytest.approx(breakdown_voltage_v(DEFAULT_PARAMETERS) * 20 / 18,
                                                          rel=2e-3)


def test_pull_in_limits_breakdown_when_it_comes_first():
    soft = DEFAULT_PARAMETERS.replace(bulk_to_shear_ratio=100.0)  # nu = 0.44 at the pre-stretch
    film = prestretched_film(soft)
    assert 0.40 < film.poisson_ratio < 0.46
    assert film.pull_in_voltage_v < 7.5e3
    assert breakdown_voltage_v(soft) == film.pull_in_voltage_v


def test_is_breakdown():
    assert is_breakdown(7500.0, 2e-5, 345e6)  # 375 MV/m
    assert not is_breakdown(6000.0, 2e-5, 345e6)  # 300 MV/m
    assert is_breakdown(-7500.0, 2e-5, 345e6)


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match='area_stretch'):
        breakdown_field_v_per_m(0.9, 18e6, 0.942)
    with pytest.raises(ValueError, match='field_unstretched_v_per_m'):
        breakdown_field_v_per_m(2.0, 0.0, 0.942)
    with pytest.raises(ValueError, match='exponent'):
        breakdown_field_v_per_m(2.0, 18e6, -1.0)
    with pytest.raises(ValueError, match='thickness_m'):
        is_breakdown(100.0, 0.0, 1e8)
