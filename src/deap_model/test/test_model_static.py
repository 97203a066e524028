"""Static helpers and the default set hitting the paper's targets (Figs. 7-9, Sec. 5.2)."""

import math

import pytest

from deap_model import (
    DEFAULT_PARAMETERS,
    PullInError,
    breakdown_voltage_v,
    electrostatic_force_n,
    lowest_reachable_force_n,
    prestretched_film,
    pretension_force_n,
    reachable_force_range_n,
    static_force_n,
    thickness_for_electrostatic_force_m,
    thickness_m,
    v_sig_for_voltage,
    voltage_for_electrostatic_force_v,
    voltage_for_force_v,
)
from deap_model.film import spread_pressure_coefficient_per_v2

EPS0 = 8.8541878188e-12
P = DEFAULT_PARAMETERS
Z_P = 0.5e-3 / 23


def test_force_is_highest_at_zero_volts():
    f0 = static_force_n(0.0, P)
    assert 4.5 < f0 <= 4.6  # brief: ~4.2-4.6 N
    assert f0 == pretension_force_n(P)
    assert thickness_m(0.0, P) == Z_P


def test_force_at_7_kv_is_about_2_7_n():
    # Fig. 7: about 2.7 N measured at 7 kV. F = F_mech - 2 * 0.01 * 4.7 eps0 V^2 / z
    z = thickness_m(7000.0, P)
    assert z == pytest.approx(Z_P, rel=1e-3)  # nearly incompressible: barely thinner
    assert z < Z_P
    hand = pretension_force_n(P) - 2 * 0.010 * 4.7 * EPS0 * 7000.0 ** 2 / z
    assert static_force_n(7000.0, P) == pytest.approx(hand, rel=1e-12)
    assert 2.65 < static_force_n(7000.0, P) < 2.75


def test_force_falls_monotonically_with_voltage():
    forces = [static_force_n(v, P) for v in range(0, 7501, 500)]
    assert all(b < a for a, b in zip(forces, forces[1:]))


def test_set_points_2_5_to_4_2_n_reachable_below_breakdown():
    v_bd = breakdown_voltage_v(P)
    low, high = reachable_force_range_n(P, margin_fraction=0.01)
    assert low <= 2.5 and high >= 4.2
    assert voltage_for_force_v(2.5, P) < 0.99 * v_bd
    assert high == pytest.approx(static_force_n(210.0, P))  # V_sig = 0 gives C11 = 210 V
    assert lowest_reachable_force_n(P, 0.0) == pytest.approx(static_force_n(v_bd, P))
    assert lowest_reachable_force_n(P, 0.05) > lowest_reachable_force_n(P, 0.01)


def test_voltage_for_force_inverts_static_force():
    for f in (2.5, 3.1, 4.0, 4.5):
        assert static_force_n(voltage_for_force_v(f, P), P) == pytest.approx(f, abs=1e-9)
    assert voltage_for_force_v(pretension_force_n(P), P) == 0.0
    with pytest.raises(ValueError, match='force_n'):
        voltage_for_force_v(5.0, P)
    with pytest.raises(ValueError, match='force_n'):
        voltage_for_force_v(1.0, P)  # below the force at breakdown


def test_electrostatic_force_helper_by_hand():
    assert electrostatic_force_n(7000.0, Z_P, P) == pytest.approx(2 * 0.01 * 4.7 * EPS0 * 49e6 / Z_P, rel=1e-9)
    assert electrostatic_force_n(0.0, Z_P, P) == 0.0


def test_thickness_for_electrostatic_force():
    v = voltage_for_electrostatic_force_v(2.0, P)
    assert electrostatic_force_n(v, thickness_m(v, P), P) == pytest.approx(2.0, rel=1e-9)
    assert thickness_for_electrostatic_force_m(2.0, P) == pytest.approx(thickness_m(v, P), rel=1e-12)
    assert thickness_for_electrostatic_force_m(0.0, P) == Z_P


def test_v_sig_for_voltage_by_hand():
    assert v_sig_for_voltage(7500.0, P) == pytest.approx((7500 - 210) / 1071, rel=1e-12)  # 6.807 V


def test_pull_in_in_static_helpers():
    soft = P.replace(bulk_to_shear_ratio=100.0)
    with pytest.raises(PullInError):
        thickness_m(8000.0, soft)
    with pytest.raises(PullInError):
        static_force_n(8000.0, soft)


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match='v_kv'):
        thickness_m(math.nan, P)
    with pytest.raises(ValueError, match='thickness_m'):
        electrostatic_force_n(1000.0, 0.0, P)
    with pytest.raises(ValueError, match='thickness_m'):
        electrostatic_force_n(1000.0, -1e-5, P)
    with pytest.raises(ValueError, match='margin_fraction'):
        lowest_reachable_force_n(P, 1.5)
    with pytest.raises(ValueError, match='force_es_n'):
        voltage_for_electrostatic_force_v(-1.0, P)
    with pytest.raises(ValueError, match='params'):
        thickness_m(1000.0, {'layers': 2})


# ---------------------------------------------------------------- the spreading strip (film.py)
SPREAD = P.replace(electrode_spread_modulus_pa=28e6, electrode_width_m=0.00772)


def slope_n_per_v(force_n: float, params) -> float:
    """dF/dV at the static operating point of ``force_n`` (central difference) [N/V]."""
    v = voltage_for_force_v(force_n, params)
    return (static_force_n(v + 1.0, params) - static_force_n(v - 1.0, params)) / 2.0


def test_the_spreading_strip_is_off_by_default_and_adds_to_eq_9():
    assert P.electrode_spread_modulus_pa == 0.0
    confined, spread = prestretched_film(P), prestretched_film(SPREAD)
    assert spread.pressure_coefficient_per_v2 == pytest.approx(
        confined.pressure_coefficient_per_v2 + 4.7 * EPS0 / (28e6 * Z_P ** 2), rel=1e-9)
    assert spread_pressure_coefficient_per_v2(Z_P, 4.7, 28e6) == pytest.approx(4.7 * EPS0 / (28e6 * Z_P ** 2))
    # the same ln u + k V²/u² = 0: pull-in where k V² = 1/(2e)
    assert spread.pull_in_voltage_v == pytest.approx(math.sqrt(1 / (2 * math.e * spread.pressure_coefficient_per_v2)))


def test_the_spreading_strip_thins_and_steepens_the_force_near_breakdown():
    """28 MPa with 7.72 mm electrodes: Fig. 7's 2.7 N at 7 kV kept, pull-in just above breakdown (film.py)."""
    assert 7.55e3 < prestretched_film(SPREAD).pull_in_voltage_v < 7.7e3
    assert breakdown_voltage_v(SPREAD) < prestretched_film(SPREAD).pull_in_voltage_v
    assert static_force_n(7000.0, SPREAD) == pytest.approx(static_force_n(7000.0, P), abs=0.01)
    assert 0.75 < thickness_m(7000.0, SPREAD) / Z_P < 0.8         # 23 % thinner (0.06 % confined)
    assert thickness_m(7000.0, P) / Z_P > 0.999
    gain = {f: slope_n_per_v(f, SPREAD) for f in (4.0, 3.1, 2.5)}
    confined = {f: slope_n_per_v(f, P) for f in (4.0, 3.1, 2.5)}
    assert gain[3.1] / gain[4.0] > 2.0 > 1.6 > confined[3.1] / confined[4.0]
    assert gain[2.5] / gain[4.0] > 3.4 > 1.9 > confined[2.5] / confined[4.0]
