"""The controller's safety parameters loosen only while the amplifier is not live (pure)."""

from deap_control import settings

DEFAULTS = {spec.name: spec.default for spec in settings.NODE_LAW_PARAMS}


def _with(**changes):
    return {**DEFAULTS, **changes}


def test_each_safety_parameter_has_a_direction_and_is_declared():
    assert set(settings.SAFETY_PARAMS_SAFER) <= set(DEFAULTS)
    assert set(settings.SAFETY_PARAMS_SAFER.values()) <= {'higher', 'lower'}


def test_loosening_while_live_is_refused_with_the_way_out():
    for change in ({'setpoint_max_n': 6.0}, {'setpoint_min_n': 1.0}, {'breakdown_margin': 0.0},
                   {'sensor_timeout_s': 0.5}):
        reason = settings.live_refusal(DEFAULTS, _with(**change), actuator_live=True)
        name, = change
        assert name in reason and 'disarm first: ros2 lifecycle set /hv_amplifier deactivate' in reason


def test_tightening_while_live_and_anything_while_not_live_is_accepted():
    tighter = _with(setpoint_max_n=4.5, setpoint_min_n=2.5, breakdown_margin=0.05,
                    sensor_timeout_s=0.1)
    assert settings.live_refusal(DEFAULTS, tighter, actuator_live=True) is None
    assert settings.live_refusal(tighter, DEFAULTS, actuator_live=False) is None
    assert settings.loosened(tighter, DEFAULTS) == [
        'setpoint_min_n 2.5 -> 2', 'setpoint_max_n 4.5 -> 5', 'breakdown_margin 0.05 -> 0.01',
        'sensor_timeout_s 0.1 -> 0.15']


def test_the_output_shaping_stays_free():
    # the HV driver enforces the output's safety limits: the law's own clamp is not one
    looser = _with(command_max_v=10.0, command_rate_limit_v_per_s=0.0)
    assert settings.live_refusal(_with(command_max_v=0.5), looser, actuator_live=True) is None


def test_the_sensor_timeout_is_at_most_a_second():
    spec = next(s for s in settings.NODE_LAW_PARAMS if s.name == 'sensor_timeout_s')
    assert spec.max == 1.0
