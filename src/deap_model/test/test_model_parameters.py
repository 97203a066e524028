"""Parameters: defaults and sources, validation, dict round trip, config/plant.yaml agreement."""

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from deap_model import DEFAULT_PARAMETERS, Parameters, load_parameters_yaml, parameter_specs, prestretched_film

YAML = Path(__file__).resolve().parents[3] / 'src' / 'deap_sim' / 'config' / 'plant.yaml'


def test_paper_values():
    p = DEFAULT_PARAMETERS
    assert p.layers == 2
    assert p.film_thickness_m == 0.5e-3
    assert (p.prestretch_x, p.prestretch_y) == (5.0, 4.6)  # 400 % x 360 %
    assert (p.amplifier_gain_c10, p.amplifier_offset_c11_v, p.amplifier_max_output_v) == (1071.0, 210.0, 10_000.0)
    assert p.load_cell_sensitivity_v_per_n == pytest.approx(3e-3 / 22.24, rel=1e-15)
    assert p.load_cell_noise_rms_v == pytest.approx(0.0003 * 3e-3)  # 0.03 % FS


def test_every_field_is_documented_and_default_in_range():
    names = [f.name for f in dataclasses.fields(Parameters)]
    specs = parameter_specs()
    assert [s.name for s in specs] == names
    for s in specs:
        assert s.description and s.unit and s.source
        assert s.type in ('float', 'int')
        if s.minimum is not None:
            assert s.default > s.minimum if s.exclusive_minimum else s.default >= s.minimum
        if s.maximum is not None:
            assert s.default <= s.maximum


@pytest.mark.parametrize('name, value', [
    ('film_thickness_m', 0.0), ('film_thickness_m', -1e-3), ('prestretch_x', 0.9), ('layers', 0),
    ('layers', 1.5), ('relative_permittivity', math.nan), ('amplifier_tau_s', -1.0), ('adc_bits', 40),
    ('electrode_width_m', math.inf), ('prony_g1', 1.5), ('breakdown_residual_force_fraction', 2.0),
    ('amplifier_slew_v_per_s', 0.0), ('ogden_alpha1', 0.0), ('film_width_m', True),
])
def test_invalid_value_names_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        Parameters(**{name: value})


#: Positive but implausible: each would make a field, a force or a step infinite or absurd
#: (docs/physics.md, "Parameter ranges", gives each floor with its reason).
IMPLAUSIBLY_SMALL = ('film_thickness_m', 'film_width_m', 'electrode_width_m', 'bulk_to_shear_ratio',
                     'prony_tau1_s', 'prony_tau2_s', 'prony_tau3_s',
                     'breakdown_field_unstretched_v_per_m', 'amplifier_gain_c10',
                     'amplifier_max_output_v', 'amplifier_slew_v_per_s',
                     'load_cell_sensitivity_v_per_n', 'load_cell_capacity_n', 'adc_range_v')


@pytest.mark.parametrize('name', IMPLAUSIBLY_SMALL)
def test_a_positive_value_of_an_absurd_magnitude_is_refused(name):
    with pytest.raises(ValueError, match=name):
        Parameters(**{name: 1e-320})
    spec = next(s for s in parameter_specs() if s.name == name)
    assert spec.minimum > 0.0 and not spec.exclusive_minimum
    # the floor itself is valid (with what the cross-field checks ask of the others)
    companions = {'film_width_m': {'electrode_width_m': spec.minimum},
                  'amplifier_max_output_v': {'amplifier_offset_c11_v': 0.0}}
    Parameters(**{name: spec.minimum, **companions.get(name, {})})


def test_the_breakdown_field_has_a_ceiling_of_a_real_polymer():
    with pytest.raises(ValueError, match='breakdown_field_unstretched_v_per_m'):
        Parameters(breakdown_field_unstretched_v_per_m=1e10)


def test_cross_field_checks():
    with pytest.raises(ValueError, match='electrode_width_m'):
        Parameters(electrode_width_m=0.2, film_width_m=0.1)
    with pytest.raises(ValueError, match='prony_g1'):
        Parameters(prony_g1=0.5, prony_g2=0.3, prony_g3=0.2)
    with pytest.raises(ValueError, match='amplifier_offset_c11_v'):
        Parameters(amplifier_offset_c11_v=20_000.0)
    with pytest.raises(ValueError, match='ogden_mu1_pa'):
        Parameters(ogden_mu1_pa=0.0, ogden_mu2_pa=0.0)


def test_dict_round_trip_with_plain_types():
    d = DEFAULT_PARAMETERS.to_dict()
    assert Parameters.from_dict(d) == DEFAULT_PARAMETERS
    for s in parameter_specs():
        assert type(d[s.name]) is (int if s.type == 'int' else float)


def test_from_dict_converts_and_rejects():
    p = Parameters.from_dict({'film_width_m': 0.2, 'layers': 3, 'amplifier_gain_c10': 1000})
    assert p.film_width_m == 0.2 and p.layers == 3
    assert type(p.amplifier_gain_c10) is float
    assert p.prestretch_x == 5.0  # missing names keep their defaults
    with pytest.raises(ValueError, match='unknown parameter'):
        Parameters.from_dict({'rate_hz': 1000.0})
    assert Parameters.from_dict({'rate_hz': 1000.0}, ignore_unknown=True) == DEFAULT_PARAMETERS
    with pytest.raises(ValueError, match='layers'):
        Parameters.from_dict({'layers': 'two'})


def test_config_yaml_agrees_with_defaults():
    document = yaml.safe_load(YAML.read_text(encoding='utf-8'))
    values = document['plant']['ros__parameters']
    for s in parameter_specs():
        assert s.name in values, s.name
        assert type(values[s.name]) is (int if s.type == 'int' else float), s.name  # ROS typing is strict
        assert values[s.name] == getattr(DEFAULT_PARAMETERS, s.name), s.name
    assert load_parameters_yaml(YAML) == DEFAULT_PARAMETERS


def test_load_yaml_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('other:\n  ros__parameters: {}\n', encoding='utf-8')
    with pytest.raises(ValueError, match='plant'):
        load_parameters_yaml(bad)


def test_frozen_and_hashable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_PARAMETERS.layers = 3
    assert hash(DEFAULT_PARAMETERS) == hash(Parameters())
    assert prestretched_film(DEFAULT_PARAMETERS) is prestretched_film(Parameters())


def test_poisson_ratio_and_modulus_from_ogden_at_prestretch():
    film = prestretched_film(DEFAULT_PARAMETERS)
    # a_i = sum mu_p alpha_p lambda_i^alpha_p ; E_z = a_z + a_x a_y / (a_x + a_y)
    a = [39400 * 2 * lam ** 2 + 500 * 4 * lam ** 4 for lam in (5.0, 4.6, 1 / 23)]
    ez = a[2] + a[0] * a[1] / (a[0] + a[1])
    assert film.modulus_z_pa == pytest.approx(ez, rel=1e-12)
    assert film.modulus_z_pa > 10 * 3 * film.shear_modulus_pa  # far stiffer than at rest
    assert film.bulk_modulus_pa == pytest.approx(1e5 * 0.5 * (39400 * 2 + 500 * 4), rel=1e-12)
    assert film.poisson_ratio == pytest.approx(0.5 - ez / (6 * film.bulk_modulus_pa), rel=1e-12)
    assert 0.4999 < film.poisson_ratio < 0.5
    assert film.thickness_m == pytest.approx(21.739e-6, rel=1e-4)


def test_impossible_bulk_modulus_is_reported():
    with pytest.raises(ValueError, match='bulk_to_shear_ratio'):
        prestretched_film(Parameters(bulk_to_shear_ratio=1.0))
