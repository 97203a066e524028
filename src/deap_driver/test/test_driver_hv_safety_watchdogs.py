"""Tests of the HV amplifier safety core (deap_driver.hv_safety), no sleeping:
the command and sensor watchdogs, invalid commands and a stall of the driver.
"""

import math

import pytest
from hv_safety_helpers import armed_core, drive, hold

from deap_driver.hv_safety import FaultCode, HvSafety, HvState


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
