"""Tests of the HV amplifier safety core (deap_driver.hv_safety), no sleeping:
reset, the ramp down at disarm and shutdown, and the time argument.
"""

import math

import pytest
from hv_safety_helpers import LIMIT_V, armed_core, drive, hold

from deap_driver.hv_safety import FaultCode, HvSafety, HvState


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
    assert drive(core, 1.1, 1.2, 0.01, 5.0) == pytest.approx(1.0)   # ramps from 0 at 10 V/s
    assert drive(core, 1.2, 1.3, 0.01, 5.0) == pytest.approx(2.0)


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
    # 0.1 s at 10 V/s from the latest time seen (1.0), not from 0.5
    assert drive(core, 1.0, 1.1, 0.01, 5.0) == pytest.approx(1.0)
