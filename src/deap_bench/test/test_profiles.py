"""Experiment profiles (deap_bench.profiles): sampling, YAML round trip, validation errors.

Pure: no ROS. Expected values are worked out by hand from the definitions in the
module docstring.
"""

import math
from pathlib import Path

import pytest
import yaml

from deap_bench.profiles import (
    SETPOINT,
    VOLTAGE,
    ProfileError,
    builtin_profile_names,
    load_builtin_profile,
    load_profile,
    profile_from_mapping,
    profile_from_yaml,
)

STAIRCASE = {'type': 'staircase', 'name': 'stairs', 'levels_n': [4.3, 4.0, 3.7], 'dwell_s': 2.0,
             'lead_in_s': 5.0}


def test_staircase_levels_in_time():
    p = profile_from_mapping(STAIRCASE)
    assert p.kind == SETPOINT and p.topic == '/force_setpoint' and p.unit == 'N'
    # 4.3 N for the 5 s lead-in, then 4.0 N and 3.7 N for 2 s each: 9 s
    assert p.duration_s == 9.0
    assert p.change_times_s == (5.0, 7.0)
    assert p.levels == (4.3, 4.0, 3.7)
    expected = {-1.0: 4.3, 0.0: 4.3, 4.999: 4.3, 5.0: 4.0, 6.999: 4.0, 7.0: 3.7, 9.0: 3.7, 100.0: 3.7}
    for t_s, value in expected.items():
        assert p.value_at(t_s) == value, t_s


def test_staircase_lead_in_defaults_to_the_dwell():
    p = profile_from_mapping({'type': 'staircase', 'levels_n': [1.0, 2.0], 'dwell_s': 3.0, 'name': 'x'})
    assert p.fields['lead_in_s'] == 3.0
    assert p.duration_s == 6.0 and p.change_times_s == (3.0,)


def test_single_level_staircase_is_a_hold():
    p = profile_from_mapping({'type': 'staircase', 'levels_n': [4.0], 'dwell_s': 1.0, 'lead_in_s': 2.5,
                              'name': 'hold'})
    assert p.duration_s == 2.5 and p.change_times_s == ()
    assert p.value_at(1.0) == 4.0


def test_step():
    p = profile_from_mapping({'type': 'step', 'name': 's', 'from_n': 4.3, 'to_n': 3.7, 'step_at_s': 1.5,
                              'hold_s': 4.0})
    assert p.duration_s == 5.5
    assert p.change_times_s == (1.5,)
    assert (p.value_at(1.49), p.value_at(1.5), p.value_at(5.5)) == (4.3, 3.7, 3.7)


def test_ramp_interpolates_linearly():
    p = profile_from_mapping({'type': 'ramp', 'name': 'r', 'from_n': 4.3, 'to_n': 3.0, 'hold_before_s': 2.0,
                              'duration_s': 8.0, 'hold_after_s': 1.0})
    assert p.duration_s == 11.0
    assert p.change_times_s == ()  # continuous: no jump
    assert p.value_at(1.0) == 4.3
    # a quarter of the way: 4.3 + (3.0 - 4.3) / 4 = 3.975
    assert p.value_at(2.0 + 2.0) == pytest.approx(3.975, abs=1e-12)
    assert p.value_at(10.0) == 3.0 and p.value_at(10.5) == 3.0


def test_ramp_without_holds():
    p = profile_from_mapping({'type': 'ramp', 'name': 'r', 'from_n': 1.0, 'to_n': 2.0, 'duration_s': 4.0})
    assert len(p.segments) == 1 and p.duration_s == 4.0
    assert p.value_at(1.0) == pytest.approx(1.25)


def test_voltage_ramp():
    p = profile_from_mapping({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 8.0, 'duration_s': 40.0})
    assert p.kind == VOLTAGE and p.topic == '/hv_amplifier/command' and p.unit == 'V'
    assert p.stop_on_breakdown  # the default
    assert p.fields['v_sig_from_v'] == 0.0
    assert p.value_at(10.0) == pytest.approx(2.0)  # 8 V * 10/40
    off = profile_from_mapping({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 1.0, 'duration_s': 1.0,
                                'stop_on_breakdown': False})
    assert not off.stop_on_breakdown


def test_scaled_scales_durations_only():
    p = profile_from_mapping(STAIRCASE).scaled(0.5)
    assert (p.fields['dwell_s'], p.fields['lead_in_s']) == (1.0, 2.5)
    assert p.levels == (4.3, 4.0, 3.7)
    assert p.duration_s == 4.5 and p.change_times_s == (2.5, 3.5)
    v = profile_from_mapping({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 8.0, 'duration_s': 40.0,
                              'hold_after_s': 2.0}).scaled(0.25)
    assert (v.fields['duration_s'], v.fields['hold_after_s'], v.fields['v_sig_to_v']) == (10.0, 0.5, 8.0)
    original = profile_from_mapping(STAIRCASE)
    assert original.scaled(1.0) is original
    for bad in (0.0, -1.0, math.nan, math.inf, 'fast'):
        with pytest.raises(ValueError, match='time_scale'):
            original.scaled(bad)


def test_yaml_round_trip():
    p = profile_from_mapping({**STAIRCASE, 'description': 'three levels'})
    text = p.to_yaml()
    again = profile_from_yaml(text)
    assert again.to_mapping() == p.to_mapping()
    assert yaml.safe_load(text) == {'name': 'stairs', 'type': 'staircase', 'description': 'three levels',
                                    'levels_n': [4.3, 4.0, 3.7], 'dwell_s': 2.0, 'lead_in_s': 5.0}
    assert [again.value_at(t) for t in (0.0, 5.0, 8.0)] == [4.3, 4.0, 3.7]


def test_value_at_refuses_non_finite_time():
    p = profile_from_mapping(STAIRCASE)
    with pytest.raises(ValueError, match='t_s'):
        p.value_at(math.nan)


@pytest.mark.parametrize('data, match', [
    ([1, 2], 'must be a mapping'),
    ({'levels_n': [1.0], 'dwell_s': 1.0}, 'missing key "type"'),
    ({'type': 'sine'}, "unknown type 'sine'"),
    ({**STAIRCASE, 'dwel_s': 1.0}, 'unknown key.*dwel_s'),
    ({'type': 'staircase', 'levels_n': [4.0]}, 'missing key "dwell_s"'),
    ({**STAIRCASE, 'dwell_s': -1.0}, 'dwell_s must be > 0'),
    ({**STAIRCASE, 'dwell_s': 0}, 'dwell_s must be > 0'),
    ({**STAIRCASE, 'levels_n': []}, 'levels_n must be a non-empty list'),
    ({**STAIRCASE, 'levels_n': 4.0}, 'levels_n must be a non-empty list'),
    ({**STAIRCASE, 'levels_n': [4.0, float('nan')]}, r'levels_n\[1\] must be finite'),
    ({**STAIRCASE, 'levels_n': [4300, 4000]}, r'levels_n\[0\] = 4300.*newtons'),
    ({**STAIRCASE, 'levels_n': [4.0, -1.0]}, r'levels_n\[1\] = -1.0 N is outside'),
    ({**STAIRCASE, 'levels_n': [4.0, '3.7']}, r'levels_n\[1\] must be a number'),
    ({**STAIRCASE, 'dwell_s': True}, 'dwell_s must be a number'),
    ({**STAIRCASE, 'name': ''}, 'name must be a non-empty string'),
    ({**STAIRCASE, 'description': 3}, 'description must be a string'),
    ({'type': 'ramp', 'name': 'r', 'from_n': 4.0, 'to_n': 3.0, 'duration_s': 1.0, 'hold_after_s': -1},
     'hold_after_s must be >= 0'),
    ({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 12.0, 'duration_s': 1.0}, 'v_sig_to_v = 12.0 V'),
    ({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 7500.0, 'duration_s': 1.0}, 'not kV'),
    ({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 8.0, 'duration_s': 1.0, 'stop_on_breakdown': 'yes'},
     'stop_on_breakdown must be true or false'),
    ({'type': 'voltage_ramp', 'name': 'v', 'v_sig_to_v': 8.0, 'duration_s': 1.0, 'levels_n': [1.0]},
     'unknown key.*levels_n'),
])
def test_validation_errors_name_the_key(data, match):
    with pytest.raises(ProfileError, match=match):
        profile_from_mapping(data, source='test.yaml')
    with pytest.raises(ValueError, match='profile test.yaml'):  # a ProfileError is a ValueError naming its source
        profile_from_mapping(data, source='test.yaml')


def test_yaml_file_errors(tmp_path: Path):
    with pytest.raises(ProfileError, match='cannot read'):
        load_profile(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('type: staircase\nlevels_n: [4.0, 3.0\n')
    with pytest.raises(ProfileError, match=f'{bad}: not valid YAML'):
        load_profile(bad)
    good = tmp_path / 'my_stairs.yaml'
    good.write_text('type: staircase\nlevels_n: [4.0, 3.0]\ndwell_s: 1.0\n')
    p = load_profile(good)
    assert p.name == 'my_stairs'  # the file's stem when the file names none
    assert p.duration_s == 2.0


def test_builtin_profiles_load_and_match_the_paper():
    names = builtin_profile_names()
    assert {'staircase', 'step', 'ramp', 'voltage_ramp', 'voltage_ramp_paper'} <= set(names)
    for name in names:
        assert load_builtin_profile(name).name == name
    stairs = load_builtin_profile('staircase')
    # 0.3 N steps down from 4.3 N through the paper's 3.1 N limit of the PID
    assert stairs.levels[0] == 4.3 and 3.1 in stairs.levels and min(stairs.levels) < 3.1
    assert all(a - b == pytest.approx(0.3) for a, b in zip(stairs.levels, stairs.levels[1:]))
    ramp = load_builtin_profile('voltage_ramp')
    # Eq. 12 inverted: breakdown near 7.5 kV is V_sig = (7500 - 210) / 1071 = 6.807 V,
    # inside the ramp, reached at 6.807 / 8 * 47 s = 40 s
    v_sig_breakdown = (7500.0 - 210.0) / 1071.0
    assert ramp.segments[-1].end > v_sig_breakdown and ramp.stop_on_breakdown
    t_breakdown = v_sig_breakdown / ramp.fields['v_sig_to_v'] * ramp.fields['duration_s']
    assert 35.0 < t_breakdown < 45.0
    paper = load_builtin_profile('voltage_ramp_paper')
    t_paper = v_sig_breakdown / paper.fields['v_sig_to_v'] * paper.fields['duration_s']
    assert 110.0 < t_paper < 130.0  # "after 2 minutes of testing"


def test_unknown_builtin_lists_the_known_ones(tmp_path: Path):
    (tmp_path / 'a.yaml').write_text('type: step\nfrom_n: 1.0\nto_n: 2.0\nstep_at_s: 1.0\nhold_s: 1.0\n')
    assert builtin_profile_names(tmp_path) == ['a']
    with pytest.raises(ProfileError, match=r"no built-in profile 'b'.*there are: a"):
        load_builtin_profile('b', tmp_path)
    with pytest.raises(ProfileError, match='plain name'):
        load_builtin_profile('../a', tmp_path)
    assert load_builtin_profile('a', tmp_path).change_times_s == (1.0,)
