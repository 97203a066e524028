"""The nonlinear law (deap_control.laws.nonlinear): the factor of Eqs. 16-17 and Eq. 18."""

from __future__ import annotations

import math

import pytest

from deap_control.laws import (
    NonlinearController,
    NonlinearSettings,
    OutputLimits,
    PidController,
    PidGains,
    ThicknessTable,
)

H = 1e-3
Z = 2.0e-5          # constant thickness [m]
C10, C11 = 1071.0, 210.0
SETTINGS = NonlinearSettings(mechanical_force_n=5.0, calibration_force_n=4.0,
                             amplifier_gain_c10=C10, amplifier_offset_c11_v=C11)


def wide() -> OutputLimits:
    return OutputLimits(min_v=-100.0, max_v=100.0)


def test_factor_uses_the_electrostatic_force_and_is_one_at_calibration():
    law = NonlinearController(PidGains(kp=1.0), SETTINGS, Z, wide())
    # at the calibration force F_es = 5 - 4 = 1 N
    g, raw, z, f_es = law.gain_factor(4.0)
    assert (g, raw, z, f_es) == pytest.approx((1.0, math.sqrt(Z / 1.0), Z, 1.0))
    # measured 3 N -> F_es = 2 N: raw = sqrt(z/2), normalised sqrt(1/2)
    g, raw, _, f_es = law.gain_factor(3.0)
    assert f_es == pytest.approx(2.0)
    assert raw == pytest.approx(math.sqrt(Z / 2.0))
    assert g == pytest.approx(math.sqrt(0.5))
    # the factor falls as the measured force falls (voltage, plant gain rise)
    assert law.gain_factor(2.5)[0] < law.gain_factor(3.5)[0] < law.gain_factor(4.2)[0]


def test_factor_is_bounded_near_zero_volts():
    law = NonlinearController(PidGains(kp=1.0), SETTINGS, Z, wide())
    # a force above F_mech (noise at 0 V) floors F_es at 0.05 N
    g, raw, _, f_es = law.gain_factor(5.3)
    assert f_es == 0.05
    assert raw == pytest.approx(math.sqrt(Z / 0.05))
    assert g == pytest.approx(math.sqrt(1.0 / 0.05))


def test_thickness_model_enters_the_factor():
    # z falls from 22 um at F_es = 0 to 20 um at F_es = 2 N (linear table)
    table = ThicknessTable([0.0, 2.0], [22e-6, 20e-6])
    assert table(1.0) == pytest.approx(21e-6)
    assert table(-1.0) == 22e-6 and table(3.0) == 20e-6
    law = NonlinearController(PidGains(kp=1.0), SETTINGS, table, wide())
    g, raw, z, _ = law.gain_factor(3.5)          # F_es = 1.5 N -> z = 20.5 um
    assert z == pytest.approx(20.5e-6)
    assert raw == pytest.approx(math.sqrt(20.5e-6 / 1.5))
    assert g == pytest.approx(math.sqrt(20.5e-6 / 1.5) / math.sqrt(21e-6 / 1.0))


def test_step_output_and_eq18_compensation():
    kp = 2.0
    law = NonlinearController(PidGains(kp=kp), SETTINGS, Z, wide())
    out = law.update(2.5, 3.0, 0.0)      # e = +0.5 N, F_es = 2 N
    q = kp * 0.5
    g = math.sqrt(0.5)
    assert out.p_term_v == pytest.approx(q)
    assert out.gain_factor == pytest.approx(g)
    assert out.raw_gain_factor == pytest.approx(math.sqrt(Z / 2.0))
    assert out.thickness_estimate_m == Z
    assert out.electrostatic_force_estimate_n == pytest.approx(2.0)
    # Eq. 18: V_Nsig = (g q - C11/1000)/(C10/1000)
    assert out.command_v == pytest.approx((g * q - 0.21) / 1.071)
    # ... so that the amplifier (Eq. 12) gives V_kv = 1000 * (g q)
    assert C10 * out.command_v + C11 == pytest.approx(1000.0 * g * q)
    assert out.controller_type == 'nonlinear'


def test_eq19_force_is_linear_in_the_pid_output():
    """With F_es = A V_kv^2 / z (Eq. 13), the fixed point of the factor gives
    F_es = 1000 q sqrt(A) / raw_cal, linear in q (Eq. 19)."""
    area = 3.7e-12                       # A = x0 eps_r eps_0 [F/m * m]
    raw_cal = math.sqrt(Z / 1.0)
    for q in (0.5, 1.0, 2.0):
        f_es = 1000.0 * q * math.sqrt(area) / raw_cal
        law = NonlinearController(PidGains(kp=1.0), SETTINGS, Z, wide())
        law.reset(command_v=None)
        # drive the law at that state: measured = F_mech - F_es, error chosen so P = q
        out = law.update(5.0 - f_es - q, 5.0 - f_es, 0.0)
        assert out.p_term_v == pytest.approx(q)
        v_kv = C10 * out.command_v + C11
        assert area * v_kv ** 2 / Z == pytest.approx(f_es)


def test_anti_windup_against_zero_volts():
    # far too little force: the law wants a negative command; 0 V means
    # g q = C11/1000 (Eq. 18), so the integral is pulled towards that q
    law = NonlinearController(PidGains(kp=1.0, ti_s=0.05, tracking_time_s=0.01), SETTINGS, Z)
    outs = [law.update(5.0, 4.0, k * H) for k in range(3000)]
    assert outs[-1].command_v == 0.0 and outs[-1].saturated
    q_at_zero = 0.21 / outs[-1].gain_factor          # F_es = 1 N -> g = 1
    # fixed point: I = b(1-a)/a + q0 - P, b = kp h/ti e = -0.02, a = h/Tt = 0.1, P = -1
    assert outs[-1].i_term_v == pytest.approx(-0.02 * 0.9 / 0.1 + q_at_zero + 1.0, abs=1e-6)
    out = law.update(5.0, 5.5, 3000 * H)             # force now too high: leaves 0 V at once
    assert out.command_v > 0.0 and not out.saturated


def test_force_filter_on_the_factor():
    settings = NonlinearSettings(mechanical_force_n=5.0, calibration_force_n=4.0,
                                 force_filter_s=0.004)
    law = NonlinearController(PidGains(kp=1.0), settings, Z, wide())
    assert law.update(4.0, 4.0, 0.0).electrostatic_force_estimate_n == pytest.approx(1.0)
    out = law.update(4.0, 3.0, H)                      # raw F_es 2 N, low-passed
    assert out.electrostatic_force_estimate_n == pytest.approx(1.0 + 0.2 * (2.0 - 1.0))
    out = law.update(4.0, 3.0, 2 * H)
    assert out.electrostatic_force_estimate_n == pytest.approx(1.2 + 0.2 * 0.8)
    assert out.gain_factor == pytest.approx(math.sqrt(1.0 / 1.36))


def test_bumpless_gain_and_settings_change():
    law = NonlinearController(PidGains(kp=1.0, ti_s=0.2), SETTINGS, Z)
    outs = [law.update(3.0, 3.3, k * H) for k in range(40)]
    last = outs[-1].command_v
    assert 0.0 < last < 10.0
    law.set_gains(PidGains(kp=4.0, ti_s=0.1))
    law.set_settings(NonlinearSettings(mechanical_force_n=5.2, calibration_force_n=4.1))
    out = law.update(3.0, 3.3, 40 * H)
    # the only change is the new integral increment, scaled like the rest of q
    g = out.gain_factor
    assert g == pytest.approx(math.sqrt(1.1 / 1.9))
    assert out.command_v == pytest.approx(last + g * 4.0 * H / 0.1 * 0.3 / 1.071)


def test_same_gains_same_first_command_at_calibration_as_offset_free_pid():
    """At the calibration force the factor is 1: only Eq. 18 separates the laws."""
    gains = PidGains(kp=3.0)
    pid = PidController(gains, wide())
    nonlinear = NonlinearController(gains, SETTINGS, Z, wide())
    p = pid.update(3.8, 4.0, 0.0)
    n = nonlinear.update(3.8, 4.0, 0.0)
    assert n.gain_factor == pytest.approx(1.0)
    assert n.command_v == pytest.approx((p.command_v - 0.21) / 1.071)


def test_settings_validation():
    with pytest.raises(ValueError, match='calibration_force_n'):
        NonlinearSettings(mechanical_force_n=4.0, calibration_force_n=4.0)
    with pytest.raises(ValueError, match='mechanical_force_n'):
        NonlinearSettings(mechanical_force_n=math.nan, calibration_force_n=4.0)
    with pytest.raises(ValueError, match='amplifier_gain_c10'):
        NonlinearSettings(5.0, 4.0, amplifier_gain_c10=0.0)
    with pytest.raises(ValueError, match='amplifier_offset_c11_v'):
        NonlinearSettings(5.0, 4.0, amplifier_offset_c11_v=math.inf)
    with pytest.raises(ValueError, match='min_electrostatic_force_n'):
        NonlinearSettings(5.0, 4.0, min_electrostatic_force_n=-0.1)
    with pytest.raises(ValueError, match='force_filter_s'):
        NonlinearSettings(5.0, 4.0, force_filter_s=-1.0)
    with pytest.raises(ValueError, match='thickness'):
        NonlinearController(PidGains(kp=1.0), SETTINGS, -1.0)
    with pytest.raises(ValueError, match='settings'):
        NonlinearController(PidGains(kp=1.0), None, Z)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='strictly increasing'):
        ThicknessTable([0.0, 0.0], [2e-5, 2e-5])
    with pytest.raises(ValueError, match='thickness_m'):
        ThicknessTable([0.0, 1.0], [2e-5, 0.0])
    with pytest.raises(ValueError, match='measured_force_n'):
        NonlinearController(PidGains(kp=1.0), SETTINGS, Z).gain_factor(math.nan)


def test_set_thickness_is_bumpless():
    law = NonlinearController(PidGains(kp=1.0, ti_s=0.2), SETTINGS, Z)
    outs = [law.update(3.0, 3.3, k * H) for k in range(20)]
    law.set_thickness(ThicknessTable([0.0, 5.0], [1.0e-5, 3.0e-5]))   # z(1.7 N) = 1.68e-5 m
    out = law.update(3.0, 3.3, 20 * H)
    assert out.thickness_estimate_m == pytest.approx(1.0e-5 + 1.7 / 5.0 * 2.0e-5)
    g = out.gain_factor
    assert out.command_v == pytest.approx(outs[-1].command_v + g * 1.0 * H / 0.2 * 0.3 / 1.071)


def test_thickness_table_from_the_film_model():
    from deap_control.laws.film_model import mechanical_force_n, thickness_table
    from deap_model import DEFAULT_PARAMETERS as P
    from deap_model import breakdown_voltage_v

    table = thickness_table(P, points=16)
    z_p = P.film_thickness_m / (P.prestretch_x * P.prestretch_y)        # 21.74 um
    assert table(0.0) == pytest.approx(z_p, rel=1e-12)
    # Eq. 13 summed over the layers at the breakdown voltage, z ~ z_p (the
    # film thins by well under 0.1 %): c V^2 / z with c = n x0 eps_r eps_0
    c = P.layers * P.electrode_width_m * P.relative_permittivity * 8.8541878128e-12
    f_top = c * breakdown_voltage_v(P) ** 2 / z_p
    assert table(f_top) == pytest.approx(z_p, rel=1e-3)
    assert table(f_top) < z_p                       # it does thin, a little
    assert mechanical_force_n(P) > 4.0
    with pytest.raises(ValueError, match='points'):
        thickness_table(P, points=1)
