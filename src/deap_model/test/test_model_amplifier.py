"""Eq. 12 amplifier: static map, saturation, first-order response, slew limit, enable."""

import math

import pytest

from deap_model import (
    DEFAULT_PARAMETERS,
    HighVoltageAmplifier,
    amplifier_input_for_output_v,
    amplifier_output_v,
    v_sig_for_voltage,
)


def test_eq12_by_hand():
    # 1071 * 5 V + 210 V = 5565 V
    assert amplifier_output_v(5.0, 1071.0, 210.0, 10_000.0) == pytest.approx(5565.0, rel=1e-12)
    assert amplifier_output_v(0.0, 1071.0, 210.0, 10_000.0) == pytest.approx(210.0)


def test_eq12_saturates_at_0_and_10_kv():
    assert amplifier_output_v(10.0, 1071.0, 210.0, 10_000.0) == 10_000.0  # 10920 V clipped
    assert amplifier_output_v(-1.0, 1071.0, 210.0, 10_000.0) == 0.0  # -861 V clipped


def test_inverse_by_hand():
    assert amplifier_input_for_output_v(5565.0, 1071.0, 210.0) == pytest.approx(5.0, rel=1e-12)
    assert v_sig_for_voltage(7000.0, DEFAULT_PARAMETERS) == pytest.approx((7000 - 210) / 1071, rel=1e-12)
    assert v_sig_for_voltage(0.0, DEFAULT_PARAMETERS) == pytest.approx(-210 / 1071, rel=1e-12)
    with pytest.raises(ValueError, match='v_kv'):
        v_sig_for_voltage(10_001.0, DEFAULT_PARAMETERS)
    with pytest.raises(ValueError, match='v_kv'):
        v_sig_for_voltage(-1.0, DEFAULT_PARAMETERS)


def test_first_order_response_without_slew_limit():
    amp = HighVoltageAmplifier(tau_s=0.01, slew_v_per_s=1e12)
    dt = 1e-3
    out = [amp.step(5.0, True, dt) for _ in range(50)]
    for n in (1, 10, 50):  # V(n dt) = 5565 (1 - e^(-n dt / tau))
        assert out[n - 1] == pytest.approx(5565.0 * (1 - math.exp(-n * dt / 0.01)), rel=1e-12)


def test_slew_limit():
    amp = HighVoltageAmplifier(tau_s=0.0, slew_v_per_s=20_000.0)
    out = [amp.step(5.0, True, 1e-3) for _ in range(300)]
    assert out[0] == pytest.approx(20.0)  # 20 kV/s * 1 ms
    assert out[9] == pytest.approx(200.0)
    assert all(b - a <= 20.0 + 1e-9 for a, b in zip(out, out[1:]))
    assert out[-1] == pytest.approx(5565.0)  # reached after 278 steps and held


def test_slew_limits_the_lag_for_large_steps():
    amp = HighVoltageAmplifier(tau_s=0.01, slew_v_per_s=20_000.0)
    first = amp.step(9.0, True, 1e-3)
    assert first == pytest.approx(20.0)  # the lag alone would give 9849 (1 - e^-0.1) = 937 V


def test_saturation_of_the_dynamic_output():
    amp = HighVoltageAmplifier(tau_s=0.005, slew_v_per_s=1e6)
    for _ in range(2000):
        v = amp.step(50.0, True, 1e-3)
    assert v == pytest.approx(10_000.0)
    assert v <= 10_000.0


def test_disabled_output_decays_to_zero_whatever_the_input():
    amp = HighVoltageAmplifier(tau_s=0.01, slew_v_per_s=20_000.0)
    for _ in range(1000):
        amp.step(5.0, True, 1e-3)
    assert amp.output_v == pytest.approx(5565.0)
    out = [amp.step(5.0, False, 1e-3) for _ in range(1000)]
    assert all(b <= a for a, b in zip(out, out[1:]))
    assert out[-1] == pytest.approx(0.0, abs=1e-9)


def test_disabled_bench_is_never_energised_by_the_offset():
    amp = HighVoltageAmplifier()
    assert all(amp.step(0.0, False, 1e-3) == 0.0 for _ in range(100))
    for _ in range(1000):
        amp.step(0.0, True, 1e-3)
    assert amp.output_v == pytest.approx(210.0)  # enabled: the C11 offset appears


def test_collapse_and_reset():
    amp = HighVoltageAmplifier()
    for _ in range(500):
        amp.step(3.0, True, 1e-3)
    amp.collapse()
    assert amp.output_v == 0.0
    amp.step(3.0, True, 1e-3)
    amp.reset()
    assert amp.output_v == 0.0


def test_errors_name_the_argument():
    amp = HighVoltageAmplifier()
    with pytest.raises(ValueError, match='dt_s'):
        amp.step(1.0, True, 0.0)
    with pytest.raises(ValueError, match='v_sig_v'):
        amp.step(math.nan, True, 1e-3)
    with pytest.raises(ValueError, match='gain_c10'):
        HighVoltageAmplifier(gain_c10=0.0)
    with pytest.raises(ValueError, match='tau_s'):
        HighVoltageAmplifier(tau_s=-1.0)
    with pytest.raises(ValueError, match='slew_v_per_s'):
        HighVoltageAmplifier(slew_v_per_s=0.0)
    with pytest.raises(ValueError, match='v_sig_v'):
        amplifier_output_v(math.inf, 1071.0, 210.0, 1e4)
