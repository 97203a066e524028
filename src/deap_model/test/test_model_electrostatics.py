"""Eq. 1 (Maxwell pressure) and Eq. 13 (electrostatic force) against hand values."""

import math

import pytest

from deap_model import VACUUM_PERMITTIVITY_F_PER_M, capacitive_force_n, electric_field_v_per_m, maxwell_pressure_pa

EPS0 = 8.8541878188e-12  # F/m, CODATA 2022
Z_P = 0.5e-3 / (5.0 * 4.6)  # 21.739 µm: VHB 4905 stretched 5 x 4.6


def test_vacuum_permittivity_is_codata():
    assert VACUUM_PERMITTIVITY_F_PER_M == pytest.approx(EPS0, rel=1e-9)


def test_eq1_by_hand():
    # P = 4.7 * 8.854e-12 * (7500 V / 21.739 µm)^2 = 4.7 * 8.854e-12 * (3.45e8)^2 = 4.953e6 Pa
    assert maxwell_pressure_pa(7500.0, Z_P, 4.7) == pytest.approx(4.7 * EPS0 * 3.45e8 ** 2, rel=1e-9)
    assert maxwell_pressure_pa(1000.0, 1e-4, 1.0) == pytest.approx(EPS0 * 1e14, rel=1e-12)


def test_eq1_scales_with_square_of_voltage_and_inverse_square_of_thickness():
    p = maxwell_pressure_pa(1000.0, 1e-4, 3.0)
    assert maxwell_pressure_pa(2000.0, 1e-4, 3.0) == pytest.approx(4.0 * p, rel=1e-12)
    assert maxwell_pressure_pa(1000.0, 2e-4, 3.0) == pytest.approx(0.25 * p, rel=1e-12)
    assert maxwell_pressure_pa(-1000.0, 1e-4, 3.0) == pytest.approx(p, rel=1e-12)


def test_zero_voltage_gives_no_pressure_and_no_force():
    assert maxwell_pressure_pa(0.0, Z_P, 4.7) == 0.0
    assert capacitive_force_n(0.0, Z_P, 0.01, 4.7, layers=2) == 0.0


def test_field_of_design_note():
    # docs/architecture.md, physics notes: 7.5 kV on 21.7 µm is about 345 MV/m
    assert electric_field_v_per_m(7500.0, Z_P) == pytest.approx(345.0e6, rel=1e-9)
    assert electric_field_v_per_m(-7500.0, Z_P) == pytest.approx(345.0e6, rel=1e-9)


def test_eq13_design_scale():
    # 2 layers * 0.010 m * 4.7 * 8.854e-12 * 7000^2 / 21.739e-6 m = 1.877 N (docs/architecture.md: about 1.9 N)
    force = capacitive_force_n(7000.0, Z_P, 0.010, 4.7, layers=2)
    assert force == pytest.approx(2 * 0.010 * 4.7 * EPS0 * 49e6 / 21.739130434782608e-6, rel=1e-9)
    assert 1.87 < force < 1.88


def test_eq13_is_pressure_times_cross_section():
    z, x, v = 3e-5, 0.02, 4000.0
    assert capacitive_force_n(v, z, x, 4.7, layers=3) == pytest.approx(
        3 * x * z * maxwell_pressure_pa(v, z, 4.7), rel=1e-12)


@pytest.mark.parametrize('thickness', [0.0, -1e-5, math.nan, math.inf])
def test_bad_thickness_is_named(thickness):
    with pytest.raises(ValueError, match='thickness_m'):
        maxwell_pressure_pa(1000.0, thickness, 4.7)
    with pytest.raises(ValueError, match='thickness_m'):
        electric_field_v_per_m(1000.0, thickness)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match='voltage_v'):
        maxwell_pressure_pa(math.nan, 1e-5, 4.7)
    with pytest.raises(ValueError, match='relative_permittivity'):
        maxwell_pressure_pa(1000.0, 1e-5, 0.0)
    with pytest.raises(ValueError, match='electrode_width_m'):
        capacitive_force_n(1000.0, 1e-5, 0.0, 4.7)
    for layers in (0, 1.5, True):
        with pytest.raises(ValueError, match='layers'):
            capacitive_force_n(1000.0, 1e-5, 0.01, 4.7, layers=layers)
