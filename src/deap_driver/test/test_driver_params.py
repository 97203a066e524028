"""Tests of the driver settings' parameter specs (deap_common.params) and the driver's YAML defaults."""

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from deap_common.params import (
    ParamSpec,
    param_specs,
    settings_from_mapping,
    settings_to_mapping,
)
from deap_driver.backends.serial_amplifier import SerialAmplifierSettings
from deap_driver.backends.serial_load_cell import SerialLoadCellSettings
from deap_driver.hv_safety import HV_SAFETY_PARAMS, HvSafetySettings
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS, LoadCellSettings

CONFIG = Path(__file__).resolve().parents[1] / 'config'
ALL_SETTINGS = [HvSafetySettings, LoadCellSettings, SerialLoadCellSettings,
                SerialAmplifierSettings]


@pytest.mark.parametrize('cls', ALL_SETTINGS)
def test_every_field_is_a_described_tunable(cls):
    specs = param_specs(cls)
    assert [s.name for s in specs] == [f.name for f in dataclasses.fields(cls)]
    for spec in specs:
        assert spec.description and spec.value_type in (bool, int, float, str)
        if spec.value_type in (int, float):
            assert spec.min is not None and spec.max is not None and spec.min < spec.max
            assert spec.min <= spec.default <= spec.max
            assert spec.unit, spec.name
        spec.check(spec.default)


def test_module_level_spec_tuples():
    assert HV_SAFETY_PARAMS == param_specs(HvSafetySettings)
    assert LOAD_CELL_PARAMS == param_specs(LoadCellSettings)
    assert 'slew_rate_v_per_s' in {s.name for s in HV_SAFETY_PARAMS}


def test_spec_check_types_and_ranges():
    spec = ParamSpec('slew_rate_v_per_s', 10.0, 'slew', 'V/s', 0.01, 1000.0)
    assert spec.check(5) == 5.0 and isinstance(spec.check(5), float)
    assert spec.full_description == 'slew [V/s]'
    for bad, match in [(True, 'number'), ('5', 'number'), (math.nan, 'finite'),
                       (math.inf, 'finite'), (0.0, 'below its minimum 0.01 V/s'),
                       (2000.0, 'above its maximum')]:
        with pytest.raises(ValueError, match=match):
            spec.check(bad)
    count = ParamSpec('tare_samples', 100, 'n', 'samples', 1, 10)
    with pytest.raises(ValueError, match='integer'):
        count.check(2.0)
    assert ParamSpec('flag', False, 'f').check(True) is True
    with pytest.raises(ValueError, match='bool'):
        ParamSpec('flag', False, 'f').check(1)
    with pytest.raises(ValueError, match='string'):
        ParamSpec('port', '/dev/x', 'p').check(3)


def test_mapping_round_trip_with_prefix():
    s = SerialLoadCellSettings(port='/dev/ttyUSB3', adc_gain=64.0)
    flat = settings_to_mapping(s, prefix='serial.')
    assert flat['serial.port'] == '/dev/ttyUSB3' and flat['serial.adc_gain'] == 64.0
    flat['other.thing'] = 1                      # ignored: not this prefix
    assert settings_from_mapping(SerialLoadCellSettings, flat, prefix='serial.') == s
    with pytest.raises(ValueError, match='unknown parameter'):
        settings_from_mapping(SerialLoadCellSettings, {'serial.nope': 1}, prefix='serial.')
    with pytest.raises(ValueError, match='adc_gain'):
        settings_from_mapping(SerialLoadCellSettings, {'adc_gain': -1.0})


def test_live_change_pattern_rejects_with_reason():
    # What a node's on_set_parameters callback does: replace and catch ValueError.
    s = HvSafetySettings()
    with pytest.raises(ValueError, match='v_kv_max_v'):
        dataclasses.replace(s, v_kv_max_v=100.0)
    assert dataclasses.replace(s, slew_rate_v_per_s=2.0).slew_rate_v_per_s == 2.0


def _flatten(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out


@pytest.mark.parametrize('node, main, serial', [
    ('load_cell', LoadCellSettings, SerialLoadCellSettings),
    ('hv_amplifier', HvSafetySettings, SerialAmplifierSettings),
])
def test_yaml_defaults_match_the_specs(node, main, serial):
    doc = yaml.safe_load((CONFIG / f'{node}.yaml').read_text())
    params = _flatten(doc[node]['ros__parameters'])
    expected = {**settings_to_mapping(main()), **settings_to_mapping(serial(), 'serial.')}
    for name, value in expected.items():
        assert name in params, name
        assert params[name] == value and type(params[name]) is type(value), name
    # Every key of the file is known (the node may add its own keys to these files).
    assert set(expected) <= set(params)
