"""Tests of the HV amplifier safety core (deap_driver.hv_safety), no sleeping:
changing the settings live: loosening refused while armed, tightening applied.
"""

import dataclasses

import pytest
from hv_safety_helpers import armed_core, drive

from deap_driver.hv_safety import (
    AMPLIFIER_MODEL,
    FIXED_WHILE_ARMED,
    HV_SAFETY_PARAMS,
    LOWER_IS_SAFER,
    FaultCode,
    HvSafety,
    HvSafetySettings,
    changed_settings,
    limits_in_force,
    loosened,
)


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
    drive(core, 0.0, 0.1, 0.01, 5.0)                    # 20 V/s: 2.0 V
    core.reconfigure(HvSafetySettings(slew_rate_v_per_s=5.0))
    assert drive(core, 0.1, 0.2, 0.01, 5.0) == pytest.approx(2.5)   # 5 V/s from here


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
