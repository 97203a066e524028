"""Tests of the HV amplifier safety core (deap_driver.hv_safety), no sleeping:
settings, arming, the absolute limit and the slew limit.
"""

import math
import random

import pytest
from hv_safety_helpers import LIMIT_V, armed_core, drive

from deap_driver.hv_safety import RISE_INTERVAL_MAX_S, HvSafety, HvSafetySettings, HvState


# ----------------------------------------------------------------- settings
def test_settings_defaults_and_limit_from_eq12():
    s = HvSafetySettings(slew_rate_v_per_s=10.0, v_kv_max_v=7000.0)
    assert s.c10_v_per_v == 1071.0 and s.c11_v == 210.0
    assert s.v_sig_limit_v == pytest.approx(6.3398692810, abs=1e-9)
    assert s.v_kv_of(s.v_sig_limit_v) == pytest.approx(7000.0)
    assert s.v_kv_of(0.0) == 0.0
    # A tighter V_sig limit wins over the kV limit.
    assert HvSafetySettings(v_sig_max_v=2.0).v_sig_limit_v == 2.0


@pytest.mark.parametrize('kwargs, name', [
    ({'slew_rate_v_per_s': 0.0}, 'slew_rate_v_per_s'),
    ({'slew_rate_v_per_s': math.nan}, 'slew_rate_v_per_s'),
    ({'command_timeout_s': math.inf}, 'command_timeout_s'),
    ({'v_sig_max_v': 10.5}, 'v_sig_max_v'),
    ({'v_kv_max_v': 200.0}, 'v_kv_max_v'),       # below C11 = 210 V
    ({'breakdown_window_s': -1.0}, 'breakdown_window_s'),
    ({'c10_v_per_v': True}, 'c10_v_per_v'),
])
def test_settings_reject_bad_values_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        HvSafetySettings(**kwargs)


# ------------------------------------------------------------ arm / disarmed
def test_output_is_zero_unless_armed():
    core = HvSafety(now_s=0.0)
    core.force_sample(1.0, 0.0)
    assert core.command(5.0, 0.0) is None
    for k in range(1, 11):
        assert core.update(0.1 * k) == 0.0
    assert core.state is HvState.DISARMED
    assert core.amplifier_enabled is False


def test_arm_refused_without_fresh_load_cell():
    core = HvSafety(now_s=0.0)
    ok, reason = core.arm(0.0)
    assert not ok and 'stale' in reason
    core.force_sample(1.0, 0.25)
    ok, reason = core.arm(0.5)   # sample 0.25 s old > 0.2 s
    assert not ok and 'stale' in reason
    ok, _ = core.arm(0.45)       # 0.45 - 0.25 == 0.2 exactly in binary: still fresh
    assert ok and core.state is HvState.ARMED and core.amplifier_enabled


def test_command_before_arming_never_energises():
    core = HvSafety(now_s=0.0)
    core.force_sample(1.0, 0.0)
    core.command(5.0, 0.0)
    core.arm(0.05)
    core.force_sample(1.0, 0.1)
    assert core.update(0.1) == 0.0  # the pre-arm 5 V was dropped at arming
    assert core.target_v == 0.0


# ---------------------------------------------------------- limits and slew
def test_slew_limit_up_and_down():
    core = armed_core()
    core.command(5.0, 0.0)
    assert drive(core, 0.0, 0.1, 0.01, 5.0) == pytest.approx(1.0)    # 10 V/s * 0.1 s
    assert drive(core, 0.1, 0.3, 0.01, 5.0) == pytest.approx(3.0)
    assert drive(core, 0.3, 0.45, 0.005, 5.0) == pytest.approx(4.5)
    assert drive(core, 0.45, 0.6, 0.01, 5.0) == pytest.approx(5.0)   # would be 6 V: target reached
    assert drive(core, 0.6, 0.7, 0.01, 1.0) == pytest.approx(4.0)    # down, also slew-limited


def test_a_stalled_update_resumes_the_ramp_instead_of_stepping_up():
    """A gap between updates (a stalled process) rises by at most slew * RISE_INTERVAL_MAX_S;
    a fall (the safe direction) still covers the whole gap."""
    core = armed_core()
    core.command(5.0, 0.0)
    assert drive(core, 0.0, 0.1, 0.01, 5.0) == pytest.approx(1.0)
    core.force_sample(1.0, 0.25)
    core.command(5.0, 0.25)
    assert core.update(0.25) == pytest.approx(1.0 + 10.0 * RISE_INTERVAL_MAX_S)   # not 2.5 V
    assert drive(core, 0.25, 0.35, 0.01, 5.0) == pytest.approx(2.2)               # the ramp goes on
    core.force_sample(1.0, 0.5)
    core.command(0.0, 0.5)
    assert core.update(0.5) == pytest.approx(0.7)                                # 10 V/s * 0.15 s down


def test_clamp_to_absolute_limit_in_vsig_and_kv():
    core = armed_core()
    assert drive(core, 0.0, 1.0, 0.01, 9.5) == pytest.approx(LIMIT_V)
    assert core.clamped
    assert core.output_kv_v == pytest.approx(7000.0)
    core.command(3.0, 1.0)
    assert not core.clamped
    tight = armed_core(HvSafetySettings(v_sig_max_v=2.0))
    assert drive(tight, 0.0, 1.0, 0.01, 9.5) == pytest.approx(2.0)


def test_slew_and_limit_hold_for_any_command_sequence():
    rng = random.Random(1)
    s = HvSafetySettings(slew_rate_v_per_s=7.0, command_timeout_s=1.0)
    core = armed_core(s)
    t, prev = 0.0, 0.0
    for _ in range(3000):
        dt = rng.choice([0.0, 0.0005, 0.001, 0.01, 0.1])
        t += dt
        core.force_sample(1.0, t)
        core.command(rng.uniform(0.0, 10.0), t)
        out = core.update(t)
        assert abs(out - prev) <= 7.0 * dt + 1e-12
        assert 0.0 <= out <= s.v_sig_limit_v
        prev = out
    assert core.fault is None


def test_reconfigure_lower_limit_clamps_at_once():
    core = armed_core()
    drive(core, 0.0, 1.0, 0.01, 5.0)
    core.reconfigure(HvSafetySettings(v_sig_max_v=2.0))
    assert core.output_v == 2.0
    core.force_sample(1.0, 1.01)
    core.command(5.0, 1.01)
    assert core.update(1.01) == 2.0
