"""Eqs. 2–9: rectangular actuator and clamped (force-control) film, pull-in, limits."""

import math

import pytest

from deap_model import (
    PullInError,
    force_control_strain_z,
    force_control_stresses_pa,
    force_control_thickness_m,
    maxwell_pressure_pa,
    pull_in_voltage_v,
    rectangular_actuator,
    rectangular_force_y_n,
    rectangular_strain_y,
    rectangular_strain_z,
)
from deap_model.thickness_solver import stable_thickness_ratio

EPS0 = 8.8541878188e-12  # F/m, CODATA 2022
Z_P = 0.5e-3 / 23.0

# Hand case for Eqs. 4-6: P = 1000 Pa, F = 0.1 N, x = 0.05 m, z = 1e-4 m, E = 1e5 Pa, nu = 0.4
# F/(xz) = 0.1 / 5e-6 = 20000 Pa
P, F, X, Z, E, NU = 1000.0, 0.1, 0.05, 1e-4, 1e5, 0.4


def test_eq4_by_hand():
    # eps_y = [20000 (1 - 0.16) + 500 (1.4)] / 1e5 = (16800 + 700) / 1e5 = 0.175
    assert rectangular_strain_y(P, F, X, Z, E, NU) == pytest.approx(0.175, rel=1e-12)


def test_eq5_by_hand():
    # eps_z = -(1.4 / 1e5) (500 + 0.4 * 20000) = -1.4e-5 * 8500 = -0.119
    assert rectangular_strain_z(P, F, X, Z, E, NU) == pytest.approx(-0.119, rel=1e-12)


def test_eq6_by_hand_and_inverts_eq4():
    # F = 1e5 * 5e-6 * 0.175 / 0.84 - 500 * 5e-6 / 0.6 = 0.1041667 - 0.0041667 = 0.1 N
    assert rectangular_force_y_n(0.175, P, X, Z, E, NU) == pytest.approx(0.1, rel=1e-12)


def test_rectangular_actuator_solves_coupled_eqs_1_and_5():
    v, z0, y0 = 1000.0, 1e-4, 0.02
    s = rectangular_actuator(v, 0.1, width_x_m=X, thickness0_m=z0, length0_y_m=y0, relative_permittivity=4.7,
                             youngs_modulus_pa=E, poisson_ratio=NU)
    p = 4.7 * EPS0 * (v / s.thickness_m) ** 2
    assert s.maxwell_pressure_pa == pytest.approx(p, rel=1e-12)
    # z = z0 exp(eps_z) with eps_z from Eq. 5 at the final z and P
    eps_z = -(1 + NU) / E * (p / 2 + NU * 0.1 / (X * s.thickness_m))
    assert s.strain_z == pytest.approx(eps_z, rel=1e-9)
    assert s.thickness_m == pytest.approx(z0 * math.exp(eps_z), rel=1e-12)
    eps_y = (0.1 / (X * s.thickness_m) * (1 - NU ** 2) + p / 2 * (1 + NU)) / E
    assert s.strain_y == pytest.approx(eps_y, rel=1e-9)
    assert s.length_y_m == pytest.approx(y0 * math.exp(eps_y), rel=1e-12)
    assert s.stress_z_pa == pytest.approx(-p / 2, rel=1e-12)
    assert s.stress_y_pa == pytest.approx(p / 2 + 0.1 / (X * s.thickness_m), rel=1e-12)
    assert s.stress_x_pa == pytest.approx(NU * 0.1 / (X * s.thickness_m), rel=1e-12)  # isotropic Eq. 3


def test_rectangular_anisotropic_changes_only_sigma_x():
    kwargs = dict(width_x_m=X, thickness0_m=1e-4, length0_y_m=0.02, relative_permittivity=4.7,
                  youngs_modulus_pa=E, poisson_ratio=NU)
    iso = rectangular_actuator(2000.0, 0.1, **kwargs)
    aniso = rectangular_actuator(2000.0, 0.1, modulus_x_pa=3 * E, **kwargs)
    assert aniso.thickness_m == iso.thickness_m
    assert aniso.strain_y == iso.strain_y
    assert aniso.stress_x_pa == pytest.approx(3 * iso.stress_x_pa, rel=1e-12)  # Eq. 3: sigma_x ∝ E_x/E


def test_rectangular_at_rest_keeps_its_shape():
    s = rectangular_actuator(0.0, 0.0, width_x_m=X, thickness0_m=1e-4, length0_y_m=0.02,
                             relative_permittivity=4.7, youngs_modulus_pa=E, poisson_ratio=NU)
    assert s.thickness_m == 1e-4
    assert s.strain_y == 0.0
    assert s.length_y_m == 0.02


def test_rectangular_pull_in_raises():
    with pytest.raises(PullInError):
        rectangular_actuator(20000.0, 0.0, width_x_m=X, thickness0_m=1e-4, length0_y_m=0.02,
                             relative_permittivity=4.7, youngs_modulus_pa=E, poisson_ratio=NU)


def test_eq8_by_hand():
    # k = -P/2 nu/(1-nu) = -5e5 * 0.4/0.6 = -333333.3 Pa
    sx, sy, sz = force_control_stresses_pa(1e6, 0.4, 3e6, 2e6, 1e6)
    assert sx == pytest.approx(-1e6, rel=1e-12)
    assert sy == pytest.approx(-2e6 / 3, rel=1e-12)
    assert sz == pytest.approx(-5e5, rel=1e-12)


def test_eq9_by_hand():
    # eps_z = 1e6/1e6 * (0.16/0.6 - 0.5) = -0.233333
    assert force_control_strain_z(1e6, 0.4, 1e6) == pytest.approx(0.16 / 0.6 - 0.5, rel=1e-12)
    assert force_control_strain_z(1e6, 0.4, 1e6) == pytest.approx(-0.2333333333, rel=1e-9)


def test_eq9_incompressible_limit_gives_no_thinning():
    assert force_control_strain_z(5e6, 0.5, 1e6) == 0.0
    assert force_control_thickness_m(7500.0, Z_P, 4.7, 1e6, 0.5) == Z_P
    assert pull_in_voltage_v(Z_P, 4.7, 1e6, 0.5) == math.inf


def test_eq9_zero_voltage_gives_prestretched_thickness():
    assert force_control_thickness_m(0.0, Z_P, 4.7, 5e4, 0.49) == Z_P


def test_coupled_eqs_1_and_9_root_is_stable_and_consistent():
    nu, ez, v = 0.49, 5e4, 1500.0
    z = force_control_thickness_m(v, Z_P, 4.7, ez, nu)
    p = 4.7 * EPS0 * (v / z) ** 2
    assert math.log(z / Z_P) == pytest.approx(p / ez * (nu ** 2 / (1 - nu) - 0.5), rel=1e-9)
    assert z < Z_P
    # stable branch: above the minimum of g(u) = ln u + a/u^2, u* = sqrt(2a)
    a = -(nu ** 2 / (1 - nu) - 0.5) * 4.7 * EPS0 * v ** 2 / (ez * Z_P ** 2)
    assert z / Z_P > math.sqrt(2 * a)


def test_pull_in_with_small_strain_values_raises():
    # docs/architecture.md, physics notes: nu = 0.49 and tens of kPa have no equilibrium at a few kV.
    nu, ez = 0.49, 5e4
    k = (0.5 - nu ** 2 / (1 - nu)) * 4.7 * EPS0 / (ez * Z_P ** 2)
    v_pi = math.sqrt(1 / (2 * math.e * k))  # k V^2 = 1/(2e)
    assert 1.85e3 < v_pi < 1.95e3
    assert pull_in_voltage_v(Z_P, 4.7, ez, nu) == pytest.approx(v_pi, rel=1e-12)
    with pytest.raises(PullInError) as info:
        force_control_thickness_m(3000.0, Z_P, 4.7, ez, nu)
    assert isinstance(info.value, ValueError)
    assert info.value.voltage_v == 3000.0
    assert info.value.critical_voltage_v == pytest.approx(v_pi, rel=1e-12)
    # just below pull-in the root approaches u = exp(-1/2)
    z = force_control_thickness_m(v_pi * (1 - 1e-6), Z_P, 4.7, ez, nu)
    assert z / Z_P == pytest.approx(math.exp(-0.5), abs=5e-3)


def test_solver_by_hand_small_a():
    # ln u + a/u^2 = 0 with a = 1e-3: u ~ 1 - a - ... ; check the residual
    u = stable_thickness_ratio(1e-3)
    assert math.log(u) + 1e-3 / u ** 2 == pytest.approx(0.0, abs=1e-14)
    assert u == pytest.approx(1 - 1e-3, rel=3e-6)
    with pytest.raises(PullInError):
        stable_thickness_ratio(1 / (2 * math.e) * 1.0001)
    with pytest.raises(ValueError, match='a must be'):
        stable_thickness_ratio(-1.0)


def test_mechanics_errors_name_argument():
    with pytest.raises(ValueError, match='poisson_ratio'):
        force_control_strain_z(1e6, 0.6, 1e6)
    with pytest.raises(ValueError, match='poisson_ratio'):
        force_control_strain_z(1e6, -0.1, 1e6)
    with pytest.raises(ValueError, match='maxwell_pressure_pa'):
        force_control_strain_z(-1.0, 0.4, 1e6)
    with pytest.raises(ValueError, match='modulus_z_pa'):
        force_control_strain_z(1.0, 0.4, 0.0)
    with pytest.raises(ValueError, match='prestretched_thickness_m'):
        force_control_thickness_m(100.0, 0.0, 4.7, 1e6, 0.45)
    with pytest.raises(ValueError, match='voltage_v'):
        force_control_thickness_m(math.nan, Z_P, 4.7, 1e6, 0.45)
    with pytest.raises(ValueError, match='thickness0_m'):
        rectangular_actuator(0.0, 0.0, width_x_m=X, thickness0_m=-1e-4, length0_y_m=0.02,
                             relative_permittivity=4.7, youngs_modulus_pa=E, poisson_ratio=NU)
    with pytest.raises(ValueError, match='thickness_m'):
        rectangular_strain_y(P, F, X, 0.0, E, NU)
    with pytest.raises(ValueError, match='width_x_m'):
        rectangular_force_y_n(0.1, P, 0.0, Z, E, NU)


def test_maxwell_pressure_used_by_mechanics_is_eq1():
    z = force_control_thickness_m(2000.0, Z_P, 4.7, 1e6, 0.45)
    assert maxwell_pressure_pa(2000.0, z, 4.7) == pytest.approx(4.7 * EPS0 * (2000.0 / z) ** 2, rel=1e-12)
