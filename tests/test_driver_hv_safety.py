"""Tests of the HV amplifier safety core (deap_driver.hv_safety): every rule, no sleeping."""

import dataclasses
import math
import random
import re

import pytest

from deap_driver.hv_safety import (AMPLIFIER_MODEL, FIXED_WHILE_ARMED, HV_SAFETY_PARAMS,
                                   LOWER_IS_SAFER, FaultCode, HvSafety, HvSafetySettings, HvState,
                                   changed_settings, limits_in_force, loosened)

# Defaults used below, by hand: slew 10 V/s (set explicitly), command timeout 0.5 s, sensor
# timeout 0.2 s, breakdown 0.5 N within 0.01 s, Eq. 12 with C10 = 1071,
# C11 = 210 V and a 7 kV limit -> V_sig limit (7000 - 210) / 1071.
LIMIT_V = (7000.0 - 210.0) / 1071.0


def armed_core(settings=None, t=0.0, force_n=1.0):
    core = HvSafety(settings or HvSafetySettings(slew_rate_v_per_s=10.0, v_kv_max_v=7000.0), now_s=t)
    core.force_sample(force_n, t)
    ok, reason = core.arm(t)
    assert ok, reason
    return core


def drive(core, t0, t1, dt, v_sig_v, force_n=1.0):
    """Feed a command and a force every dt from t0 (exclusive) to t1; return last output."""
    n = round((t1 - t0) / dt)
    out = core.output_v
    for k in range(1, n + 1):
        t = t0 + k * dt
        core.force_sample(force_n, t)
        core.command(v_sig_v, t)
        out = core.update(t)
    return out


def hold(core, t0, t1, dt, force_n=1.0):
    """Feed a force and run the update every dt from t0 (exclusive) to t1, no command."""
    n = round((t1 - t0) / dt)
    out = core.output_v
    for k in range(1, n + 1):
        t = t0 + k * dt
        core.force_sample(force_n, t)
        out = core.update(t)
    return out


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
    assert core.update(0.1) == pytest.approx(1.0)       # 10 V/s * 0.1 s
    core.force_sample(1.0, 0.3)
    core.command(5.0, 0.3)
    assert core.update(0.3) == pytest.approx(3.0)
    core.force_sample(1.0, 0.45)
    assert core.update(0.45) == pytest.approx(4.5)
    core.force_sample(1.0, 0.6)
    core.command(5.0, 0.6)
    assert core.update(0.6) == pytest.approx(5.0)       # would be 6 V: target reached
    core.command(1.0, 0.6)
    core.force_sample(1.0, 0.7)
    assert core.update(0.7) == pytest.approx(4.0)       # down, also slew-limited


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


# --------------------------------------------------------------------- faults
def test_command_timeout_latches_and_zeroes_in_the_same_update():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.01, 3.0)                  # output 3 V after 0.3 s
    assert core.output_v == pytest.approx(3.0)
    assert hold(core, 0.5, 1.0, 0.01) == pytest.approx(3.0)  # 0.5 s since the last command: not yet
    core.force_sample(1.0, 1.01)
    assert core.update(1.01) == 0.0                     # 0.51 s > 0.5 s
    assert core.fault.code is FaultCode.COMMAND_TIMEOUT
    assert 'no command' in core.fault.reason
    assert core.fault_time_s == 1.01 and core.zero_time_s == 1.01   # fault-to-zero: 0 s
    assert core.state is HvState.FAULT and not core.amplifier_enabled


def test_command_watchdog_starts_with_the_first_command():
    # Armed before any command came: the output is 0 and stays so, no fault
    # (a bench armed before its controller starts must not trip) ...
    core = armed_core(t=2.0)
    assert hold(core, 2.0, 4.0, 0.01) == 0.0
    assert core.fault is None
    # ... and the watchdog runs from the first command on.
    core.command(1.0, 4.0)
    hold(core, 4.0, 4.5, 0.01)
    assert core.fault is None
    core.force_sample(1.0, 4.51)
    core.update(4.51)
    assert core.fault.code is FaultCode.COMMAND_TIMEOUT


def test_timeout_detection_latency_is_one_update_period():
    # Deadline at t = 0.5 s after the last command; with updates every 10 ms
    # the fault is seen at the first update after it, 0.51 s.
    core = armed_core()
    core.command(2.0, 0.0)
    t = 0.0
    while core.fault is None:
        t = round(t + 0.01, 10)
        core.force_sample(1.0, t)
        core.update(t)
    assert core.fault_time_s - 0.5 == pytest.approx(0.01)
    assert core.zero_time_s == core.fault_time_s


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, -0.1, 10.001, 1e300, None, 'abc'])
def test_invalid_command_rejected_output_zero_fault(bad):
    core = armed_core()
    drive(core, 0.0, 0.3, 0.01, 2.0)
    assert core.output_v == pytest.approx(2.0)
    fault = core.command(bad, 0.31)
    assert fault is not None and fault.code is FaultCode.INVALID_COMMAND
    assert core.output_v == 0.0                       # immediately, before any update
    assert core.zero_time_s == core.fault_time_s == 0.31
    assert core.rejected_commands == 1
    core.force_sample(1.0, 0.32)
    core.command(2.0, 0.32)
    assert core.update(0.32) == 0.0                   # latched


def test_negative_zero_is_a_valid_zero_command():
    core = armed_core()
    assert core.command(-0.0, 0.0) is None
    assert core.fault is None


def test_invalid_command_latches_even_when_disarmed():
    core = HvSafety(now_s=0.0)
    core.force_sample(1.0, 0.0)
    assert core.command(math.nan, 0.0).code is FaultCode.INVALID_COMMAND
    ok, reason = core.arm(0.0)
    assert not ok and 'reset' in reason


def test_sensor_stale_latches_while_armed():
    core = armed_core()
    core.force_sample(1.0, 0.1)
    for k in range(1, 31):                     # commands keep coming, forces stop at 0.1 s
        t = 0.01 * k
        core.command(2.0, t)
        core.update(t)
    assert core.fault is None                  # 0.3 - 0.1 s: not longer than 0.2 s
    core.command(2.0, 0.31)
    core.update(0.31)                          # 0.21 s > 0.2 s
    assert core.fault.code is FaultCode.SENSOR_STALE
    assert core.output_v == 0.0 and core.zero_time_s == 0.31


# A stall of the driver's own process: its 1 ms update runs 0.33 s (or 0.6 s, past the
# command timeout too) late, and the backlog of force samples (stamped 1 ms apart) and
# commands is delivered at once, in any order around the update.
@pytest.mark.parametrize('stall_s', [0.33, 0.6])
@pytest.mark.parametrize('first', [(), ('force',), ('command',), ('force', 'command'),
                                   ('command', 'force')])
def test_driver_stall_latches_whatever_callback_runs_first(first, stall_s):
    core = armed_core()
    drive(core, 0.0, 0.3, 0.001, 2.0)
    assert core.output_v == pytest.approx(2.0) and core.fault is None
    t = 0.3 + stall_s
    for callback in first:
        if callback == 'force':
            for k in range(1, round(stall_s / 0.001) + 1):
                assert core.force_sample(1.0, t, stamp_s=0.3 + k * 0.001) is None
        else:
            assert core.command(2.0, t) is None
    assert core.update(t) == 0.0
    fault = core.fault
    assert fault.code is FaultCode.DRIVER_STALL, fault
    assert f'not run for {stall_s:.3f} s' in fault.reason
    assert 'sensor_timeout_s 0.2 s' in fault.reason
    assert core.zero_time_s == core.fault_time_s == t and not core.amplifier_enabled
    # a reset restarts the clock of the rule: the next update on time is fine
    assert core.reset(t)[0]
    core.force_sample(1.0, t + 0.001)
    core.update(t + 0.001)
    assert core.fault is None


def test_late_update_just_under_the_sensor_timeout_does_not_latch():
    core = armed_core()
    drive(core, 0.0, 0.3, 0.001, 2.0)
    t = 0.3 + 0.199                             # the update 199 ms late, before its inputs
    assert core.update(t) == pytest.approx(2.0)
    core.force_sample(1.0, t)
    core.command(2.0, t)
    assert drive(core, t, t + 0.1, 0.001, 2.0) == pytest.approx(2.0)
    assert core.fault is None


def test_update_gap_while_disarmed_is_no_stall():
    core = HvSafety(now_s=0.0)
    core.update(0.0)
    core.force_sample(1.0, 5.0)
    core.update(5.0)                            # 5 s without an update, disarmed
    assert core.fault is None
    assert core.arm(5.0)[0]
    core.force_sample(1.0, 5.001)
    core.update(5.001)                          # arming starts the rule's clock
    assert core.fault is None


@pytest.mark.parametrize('silent, code, reason', [
    ('sensor', FaultCode.SENSOR_STALE, 'load cell stale'),
    ('controller', FaultCode.COMMAND_TIMEOUT, 'no command'),
])
def test_silent_input_with_a_running_update_is_not_a_stall(silent, code, reason):
    core = armed_core()
    core.command(2.0, 0.0)
    t = 0.0
    while core.fault is None and t < 2.0:      # the update runs every 1 ms
        t = round(t + 0.001, 9)
        if silent != 'sensor':
            core.force_sample(1.0, t)
        if silent != 'controller':
            core.command(2.0, t)
        core.update(t)
    assert core.fault.code is code and reason in core.fault.reason
    settings = core.settings
    timeout_s = settings.sensor_timeout_s if silent == 'sensor' else settings.command_timeout_s
    assert core.fault_time_s == pytest.approx(timeout_s + 0.001)


def test_breakdown_force_step_latches_within_the_window():
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=2.0)
    assert core.output_v == pytest.approx(3.0)
    fault, t = None, 0.5
    while fault is None and t < 0.52:                  # the force steps by 1.3 N and stays
        t = round(t + 0.001, 9)
        fault = core.force_sample(3.3, t)
    assert fault.code is FaultCode.BREAKDOWN and 'stepped by' in fault.reason
    assert t <= 0.5 + 0.005                            # within breakdown_window_s (5 ms)
    assert core.output_v == 0.0 and core.zero_time_s == t


def test_short_spike_is_not_a_breakdown():
    # one sample 0.6 N off (a spread the detector of the spread called a breakdown)
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=2.0)
    assert core.force_sample(2.6, 0.501) is None
    for k in range(2, 60):
        assert core.force_sample(2.0, 0.5 + 0.001 * k) is None
    assert core.fault is None


def test_fastest_slew_limited_force_change_is_not_a_breakdown():
    # 10 N/s: about the fastest the film's force changes at the default 20 V/s slew
    # (dF/dV below 0.5 N/kV, 21 kV/s): the two windows' means differ by 0.15 N.
    core = armed_core(force_n=0.0)
    for k in range(1, 301):
        t = 0.001 * k
        core.command(1.0, t)
        assert core.force_sample(0.01 * k, t) is None
        core.update(t)
    assert core.fault is None


def ring(core, t0, t1, amplitude_n, frequency_hz=40.0, mean_n=3.0, v_sig_v=3.0, dt=0.001,
         noise_n=0.0, seed=0):
    """Feed a ring of the force with commands and updates every dt; return the first fault."""
    rng = random.Random(seed)
    for k in range(1, round((t1 - t0) / dt) + 1):
        t = t0 + k * dt
        force = mean_n + amplitude_n * math.sin(2 * math.pi * frequency_hz * t)
        fault = core.force_sample(force + rng.gauss(0.0, noise_n), t)
        core.command(v_sig_v, t)
        core.update(t)
        if fault is not None:
            return fault, t
    return None, t1


def test_a_ring_is_not_a_breakdown_but_an_oscillation_that_ramps_down():
    # 0.4 N amplitude at 40 Hz: a 10 ms spread of 0.8 N, no step of the mean
    core = armed_core(force_n=3.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=3.0)
    fault, t = ring(core, 0.5, 5.0, 0.4)
    assert fault.code is FaultCode.OSCILLATION
    assert re.search(r'0\.(3[6-9]|4[0-4])\d N amplitude at (39|40|41)\.\d Hz', fault.reason), fault.reason
    assert 1.0 <= t - 0.5 <= 1.6                         # persistence 1 s (+ the RMS's rise)
    assert core.output_v >= 3.0 - 0.02 and core.amplifier_enabled   # ramps (one update), no step
    outputs, start = [], core.output_v
    while core.output_v > 0.0:
        t = round(t + 0.001, 9)
        core.force_sample(3.0, t)
        outputs.append(core.update(t))
    assert all(a - b <= core.settings.slew_rate_v_per_s * 0.001 + 1e-12
               for a, b in zip([start] + outputs, outputs))
    assert core.zero_time_s == t and not core.amplifier_enabled
    assert core.fault.code is FaultCode.OSCILLATION


def test_breakdown_during_the_oscillation_ramp_steps_to_zero():
    core = armed_core(force_n=3.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=3.0)
    fault, t = ring(core, 0.5, 5.0, 0.4)
    assert fault.code is FaultCode.OSCILLATION and core.output_v > 0.0
    fault = None
    while fault is None:
        t = round(t + 0.001, 9)
        fault = core.force_sample(4.5, t)
    assert fault.code is FaultCode.BREAKDOWN and core.fault is fault
    assert core.output_v == 0.0 and not core.amplifier_enabled


def test_noise_and_set_point_steps_are_no_oscillation():
    # the load cell's noise (0.015 N RMS) and a 0.3 N step of the force every 2.5 s
    core = armed_core(force_n=4.0)
    rng = random.Random(3)
    for k in range(1, 20001):
        t = 0.001 * k
        level = 4.0 - 0.3 * (k // 2500)
        assert core.force_sample(level + rng.gauss(0.0, 0.015), t) is None
        core.command(3.0, t)
        core.update(t)
    assert core.fault is None


def test_small_ring_holds():
    core = armed_core(force_n=3.0)
    fault, _t = ring(core, 0.0, 10.0, 0.1, noise_n=0.015)    # 0.071 N RMS, below 0.1 N
    assert fault is None


def test_force_jump_while_disarmed_at_zero_is_ignored():
    core = HvSafety(now_s=0.0)
    core.force_sample(0.0, 0.0)
    assert core.force_sample(5.0, 0.001) is None
    assert core.fault is None


def test_force_jump_during_disarm_ramp_is_a_breakdown():
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.01, 3.0, force_n=2.0)
    core.disarm(0.5)
    assert core.force_sample(3.0, 0.505).code is FaultCode.BREAKDOWN


def test_nonfinite_force_neither_feeds_nor_refreshes():
    core = armed_core()
    assert core.force_sample(math.nan, 0.1) is None
    assert not core.sensor_fresh(0.21)         # the 0.0 s sample is the last one


@pytest.mark.parametrize('kwargs', [{'over_current': True}, {'current_a': 3.0e-4}])
def test_over_current_latches(kwargs):
    core = armed_core()
    drive(core, 0.0, 0.2, 0.01, 1.0)
    fault = core.monitor(0.2, **kwargs)
    assert fault.code is FaultCode.OVER_CURRENT
    assert core.output_v == 0.0


@pytest.mark.parametrize('current_a', [math.nan, math.inf, -math.inf, -3.0e-4, -2.0e-6])
def test_a_current_that_is_not_one_is_a_monitor_fault(current_a):
    core = HvSafety(now_s=0.0)                        # armed or not
    fault = core.monitor(0.0, current_a=current_a)
    assert fault.code is FaultCode.MONITOR_INVALID and 'current monitor' in fault.reason
    ok, reason = core.arm(0.0)
    assert not ok and 'MONITOR_INVALID' in reason


def test_current_below_limit_is_fine():
    core = armed_core()
    assert core.monitor(0.0, current_a=1.0e-4) is None
    assert core.monitor(0.0, current_a=-0.5e-6) is None     # a monitor's offset
    assert core.fault is None


def test_hv_collapse_with_the_output_held_is_a_breakdown():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 5.0)
    assert core.monitor(0.50, hv_v=5500.0) is None
    assert core.monitor(0.51, hv_v=5480.0) is None
    fault = core.monitor(0.52, hv_v=300.0)
    assert fault.code is FaultCode.BREAKDOWN and 'collapsed' in fault.reason
    assert core.output_v == 0.0


def test_hv_falling_with_the_output_is_no_collapse():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 5.0)
    core.monitor(0.5, hv_v=5500.0)
    core.disarm(0.5)
    t, hv = 0.5, 5500.0
    while core.output_v > 0.0:
        t = round(t + 0.01, 9)
        core.force_sample(1.0, t)
        core.update(t)
        hv = core.output_kv_v
        assert core.monitor(t, hv_v=hv) is None
    assert core.fault is None


def test_hv_collapse_below_the_watched_level_is_ignored():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 0.7)
    assert core.monitor(0.50, hv_v=900.0) is None
    assert core.monitor(0.51, hv_v=100.0) is None


def test_board_faults_map_to_codes():
    a = armed_core()
    assert a.board_fault('OC', '900 uA', 0.0).code is FaultCode.OVER_CURRENT
    b = armed_core()
    fault = b.board_fault('WD', 'no V', 0.0)
    assert fault.code is FaultCode.BACKEND and 'WD' in fault.reason


def test_first_cause_stays_latched():
    core = armed_core()
    core.command(math.nan, 0.1)
    assert core.monitor(0.2, over_current=True) is None
    assert core.fault.code is FaultCode.INVALID_COMMAND and core.fault_time_s == 0.1


def test_raise_fault_from_node_and_none_code_refused():
    core = armed_core()
    assert core.raise_fault(FaultCode.BACKEND, 'port lost', 0.0).code is FaultCode.BACKEND
    with pytest.raises(ValueError):
        core.raise_fault(FaultCode.NONE, 'x', 0.0)


def test_fault_codes_are_stable_integers():
    assert [c.value for c in FaultCode] == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert FaultCode.DRIVER_STALL == 8
    assert FaultCode.OSCILLATION == 9 and FaultCode.MONITOR_INVALID == 10


# ---------------------------------------------------------------------- reset
def test_only_reset_clears_and_it_does_not_re_energise():
    core = armed_core()
    drive(core, 0.0, 0.6, 0.01, 5.0)
    assert core.output_v == pytest.approx(5.0)
    core.monitor(0.6, over_current=True)
    drive(core, 0.6, 1.0, 0.01, 5.0)                  # commands while latched: still 0
    assert core.output_v == 0.0 and core.fault is not None
    ok, reason = core.arm(1.0)
    assert not ok
    ok, reason = core.reset(1.0)
    assert ok and 'OVER_CURRENT' in reason
    assert core.fault is None and core.armed          # arm state kept
    core.force_sample(1.0, 1.1)
    assert core.update(1.1) == 0.0                    # the old 5 V target is gone
    core.command(5.0, 1.1)
    core.force_sample(1.0, 1.2)
    assert core.update(1.2) == pytest.approx(1.0)     # ramps from 0 at 10 V/s
    assert core.update(1.3) == pytest.approx(2.0)


def test_reset_restarts_the_command_watchdog():
    core = armed_core()
    core.raise_fault(FaultCode.EXTERNAL, 'test', 0.0)
    core.reset(10.0)
    hold(core, 10.0, 11.0, 0.01)
    assert core.fault is None                          # no command since the reset yet
    core.command(1.0, 11.0)
    hold(core, 11.0, 11.5, 0.01)
    assert core.fault is None
    core.force_sample(1.0, 11.51)
    core.update(11.51)
    assert core.fault.code is FaultCode.COMMAND_TIMEOUT


def test_reset_without_fault_is_harmless():
    core = armed_core()
    ok, reason = core.reset(0.0)
    assert ok and reason == 'no fault latched'


# ------------------------------------------------------------------ ramp-down
def test_disarm_ramps_down_at_the_slew_limit():
    core = armed_core()
    drive(core, 0.0, 0.6, 0.01, 5.0)
    assert core.output_v == pytest.approx(5.0)
    assert core.ramp_down_time_s == pytest.approx(0.5)    # 5 V / 10 V/s
    core.disarm(0.6)
    assert core.state is HvState.DISARMED and core.zero_time_s is None
    outs = []
    for k in range(1, 6):
        outs.append(core.update(0.6 + 0.1 * k))
        assert core.amplifier_enabled == (outs[-1] > 0.0)
    assert outs == pytest.approx([4.0, 3.0, 2.0, 1.0, 0.0])
    assert core.zero_time_s - 0.6 == pytest.approx(0.5)
    assert core.fault is None


def test_ramp_down_steps_for_shutdown():
    core = armed_core()
    drive(core, 0.0, 0.6, 0.01, 5.0)
    assert core.ramp_down_steps(0.1) == pytest.approx([4.0, 3.0, 2.0, 1.0, 0.0])
    assert core.ramp_down_steps(0.15)[-1] == 0.0
    assert core.ramp_down_steps(0.15)[:3] == pytest.approx([3.5, 2.0, 0.5])
    drive(core, 0.6, 0.63, 0.01, 4.75)                    # 4.75 V: last step is partial
    assert core.output_v == pytest.approx(4.75)
    assert core.ramp_down_steps(1.0) == [0.0]             # one step of 10 V covers it
    with pytest.raises(ValueError, match='period_s'):
        core.ramp_down_steps(0.0)


def test_ramp_down_from_the_limit_takes_limit_over_slew():
    core = armed_core()
    drive(core, 0.0, 1.0, 0.01, 10.0)
    steps = core.ramp_down_steps(0.01)
    assert len(steps) == math.ceil(LIMIT_V / 0.1)         # 64 steps of 10 ms
    assert core.ramp_down_time_s == pytest.approx(LIMIT_V / 10.0)


def test_ramp_down_steps_empty_at_zero():
    assert HvSafety().ramp_down_steps(0.01) == []


def test_nonfinite_time_is_refused():
    core = HvSafety()
    with pytest.raises(ValueError, match='now_s'):
        core.update(math.nan)
    with pytest.raises(ValueError, match='now_s'):
        core.command(1.0, math.inf)


def test_time_going_backwards_does_not_slew():
    core = armed_core(t=1.0)
    core.command(5.0, 1.0)
    assert core.update(0.5) == 0.0
    core.force_sample(1.0, 1.1)
    assert core.update(1.1) == pytest.approx(1.0)


# ---------------------------------------------------------------- live limits
def _tighter(spec):
    """A value of ``spec`` that is safer than its default, inside its range."""
    return max(spec.min, spec.default * 0.7)


def _tight_settings(spec):
    """The defaults with ``spec`` tightened: its default is then a loosening."""
    return dataclasses.replace(HvSafetySettings(), **{spec.name: _tighter(spec)})


LOOSENABLE = [spec for spec in HV_SAFETY_PARAMS if spec.name in LOWER_IS_SAFER]


def test_every_safety_setting_has_a_live_rule():
    ruled = set(LOWER_IS_SAFER) | set(FIXED_WHILE_ARMED) | set(AMPLIFIER_MODEL)
    assert {spec.name for spec in HV_SAFETY_PARAMS} == ruled


@pytest.mark.parametrize('spec', LOOSENABLE, ids=lambda spec: spec.name)
def test_loosening_while_armed_is_refused_with_the_way_out(spec):
    core = armed_core(_tight_settings(spec))
    drive(core, 0.0, 0.3, 0.001, 3.0)
    reason = core.change_refusal(HvSafetySettings())
    assert reason is not None and spec.name in reason
    assert 'ros2 lifecycle set /hv_amplifier deactivate' in reason
    assert core.settings == _tight_settings(spec)           # nothing applied


@pytest.mark.parametrize('spec', LOOSENABLE, ids=lambda spec: spec.name)
def test_tightening_while_armed_is_accepted_and_applied(spec):
    core = armed_core(HvSafetySettings())
    drive(core, 0.0, 0.3, 0.001, 3.0)
    tighter = dataclasses.replace(core.settings, **{spec.name: _tighter(spec)})
    assert core.change_refusal(tighter) is None
    core.reconfigure(tighter)
    assert getattr(core.settings, spec.name) == _tighter(spec)


@pytest.mark.parametrize('spec', LOOSENABLE, ids=lambda spec: spec.name)
def test_loosening_while_disarmed_is_accepted(spec):
    core = HvSafety(_tight_settings(spec), now_s=0.0)
    assert core.change_refusal(HvSafetySettings()) is None


def test_loosening_during_the_disarm_ramp_is_refused():
    core = armed_core(HvSafetySettings())
    drive(core, 0.0, 0.3, 0.001, 3.0)
    core.disarm(0.3)
    assert core.output_v > 0.0
    assert core.change_refusal(HvSafetySettings(v_kv_max_v=9000.0)) is not None


def test_an_amplifier_model_that_raises_the_v_sig_limit_is_refused_while_armed():
    core = armed_core(HvSafetySettings())
    lower_gain = dataclasses.replace(core.settings, c10_v_per_v=900.0)     # more V_sig per kV
    reason = core.change_refusal(lower_gain)
    assert 'c10_v_per_v 1071 -> 900 V/V' in reason and 'raises the V_sig limit' in reason
    lower_offset = dataclasses.replace(core.settings, c11_v=0.0)
    assert 'c11_v' in core.change_refusal(lower_offset)
    higher_gain = dataclasses.replace(core.settings, c10_v_per_v=1200.0)   # a lower limit
    assert core.change_refusal(higher_gain) is None


def test_the_reference_window_is_fixed_while_armed():
    core = armed_core(HvSafetySettings())
    assert 'breakdown_reference_s' in core.change_refusal(
        HvSafetySettings(breakdown_reference_s=0.02))


def test_a_tighter_slew_applies_from_the_next_update():
    core = armed_core(HvSafetySettings())
    core.command(5.0, 0.0)
    core.update(0.1)                                    # 20 V/s: 2.0 V
    core.reconfigure(HvSafetySettings(slew_rate_v_per_s=5.0))
    assert core.update(0.2) == pytest.approx(2.5)       # 5 V/s from here


def test_a_shorter_timeout_applies_from_the_next_update():
    core = armed_core(HvSafetySettings())
    core.command(1.0, 0.0)
    core.force_sample(1.0, 0.05)
    core.update(0.05)
    core.reconfigure(HvSafetySettings(command_timeout_s=0.04))
    core.force_sample(1.0, 0.06)
    core.update(0.06)
    assert core.fault.code is FaultCode.COMMAND_TIMEOUT


def test_the_current_trip_may_not_exceed_the_amplifier_rating():
    with pytest.raises(ValueError, match='amplifier_rated_current_a'):
        HvSafetySettings(over_current_limit_a=6.0e-4)
    assert HvSafetySettings(over_current_limit_a=6.0e-4,
                            amplifier_rated_current_a=1.0e-3).over_current_limit_a == 6.0e-4


@pytest.mark.parametrize('name, value', [('command_timeout_s', 1.5), ('sensor_timeout_s', 2.0),
                                         ('slew_rate_v_per_s', 200.0), ('v_kv_max_v', 10500.0),
                                         ('breakdown_force_jump_n', 2.0)])
def test_ranges_a_safety_engineer_signs(name, value):
    with pytest.raises(ValueError, match=f'{name} = .* is above its maximum'):
        HvSafetySettings(**{name: value})


def test_changes_are_described_old_to_new():
    old, new = HvSafetySettings(), HvSafetySettings(v_kv_max_v=6000.0, slew_rate_v_per_s=10.0)
    assert changed_settings(old, new) == ['v_kv_max_v 7450 -> 6000 V',
                                          'slew_rate_v_per_s 20 -> 10 V/s']
    assert loosened(old, new) == [] and loosened(new, old) == changed_settings(new, old)
    assert 'HV 7450 V (V_sig 6.7600 V)' in limits_in_force(old)
