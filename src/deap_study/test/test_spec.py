"""The study spec (deap_study.spec): the YAML form, its canonical form and digest, and its refusals."""

from __future__ import annotations

import copy
import pickle
import re

import pytest
import yaml

from deap_model import DEFAULT_PARAMETERS
from deap_sim.closed_loop import PAPER_STAIRCASE
from deap_study.names import NOMINAL_LOOP
from deap_study.spec import SpecError, StudySpec, load_spec

CONTRACT_SPEC = """\
study: film-tolerance
seed: 2026
laws:
  - controller_type: pid
  - controller_type: nonlinear
    label: nonlinear-stiff
    params: {nonlinear.kp: 2.0}
profile: {levels_n: [4.3, 4.0, 3.7], dwell_s: 2.5, lead_in_s: 2.0}
grid:
  plant.film_thickness_m: {scale: [0.8, 1.0, 1.2]}
  loop.delay_samples: [1, 2, 4]
  controller.pid.kp: {geomspace: [0.5, 4.0, 4]}
monte_carlo:
  draws: 100
  vary:
    plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}
    plant.prestretch_x: {uniform: [0.95, 1.05], relative: true}
    plant.load_cell_noise_rms_v: {lognormal: [9.0e-7, 0.5]}
"""

SMALL = {'study': 'small', 'seed': 3, 'laws': ['pid'],
         'profile': {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6}}


def spec_of(**changes) -> StudySpec:
    return StudySpec.from_mapping({**copy.deepcopy(SMALL), **changes}, source='small.yaml')


def test_the_contracts_example_loads_with_the_values_it_says(tmp_path):
    path = tmp_path / 'film.yaml'
    path.write_text(CONTRACT_SPEC)
    spec = load_spec(path)
    assert spec.study == 'film-tolerance' and spec.seed == 2026 and spec.source == str(path)
    assert [(law.label, law.controller_type) for law in spec.laws] == [
        ('pid', 'pid'), ('nonlinear-stiff', 'nonlinear')]
    assert spec.law('nonlinear-stiff').params == {'nonlinear.kp': 2.0}
    assert spec.profile.levels_n == (4.3, 4.0, 3.7) and spec.profile.dwell_s == 2.5
    thickness, delay, kp = spec.grid
    assert thickness.values == pytest.approx((0.4e-3, 0.5e-3, 0.6e-3))
    assert delay.values == (1, 2, 4) and all(type(v) is int for v in delay.values)
    assert kp.values == pytest.approx((0.5, 1.0, 2.0, 4.0))
    assert spec.draws == 100
    assert spec.varied_names == ('plant.film_thickness_m', 'loop.delay_samples', 'controller.pid.kp',
                                 'plant.amplifier_offset_c11_v', 'plant.prestretch_x',
                                 'plant.load_cell_noise_rms_v')


def test_the_canonical_form_round_trips_and_its_digest_follows_the_meaning(tmp_path):
    spec = StudySpec.from_mapping(yaml.safe_load(CONTRACT_SPEC), source='a')
    again = StudySpec.from_mapping(spec.to_mapping(), source='b')
    assert again == spec and again.digest() == spec.digest()
    assert re.fullmatch(r'[0-9a-f]{64}', spec.digest())
    (tmp_path / 'spec.yaml').write_text(spec.to_yaml())
    assert load_spec(tmp_path / 'spec.yaml') == spec
    # the order of the grid's axes decides the cases: another order is another study
    m = yaml.safe_load(CONTRACT_SPEC)
    m['grid'] = dict(reversed(list(m['grid'].items())))
    assert StudySpec.from_mapping(m).digest() != spec.digest()
    m = yaml.safe_load(CONTRACT_SPEC)
    m['seed'] = 2027
    assert StudySpec.from_mapping(m).digest() != spec.digest()
    # the defaults written out or left out are the same study
    bare = StudySpec.from_mapping({'study': 'x', 'laws': ['pid']})
    explicit = StudySpec.from_mapping({'study': 'x', 'seed': 0, 'laws': [{'controller_type': 'pid', 'label': 'pid'}],
                                       'profile': {'levels_n': list(PAPER_STAIRCASE.levels_n),
                                                   'dwell_s': PAPER_STAIRCASE.dwell_s,
                                                   'lead_in_s': PAPER_STAIRCASE.lead_in_s}})
    assert bare.profile == PAPER_STAIRCASE and bare.digest() == explicit.digest()


def test_axis_forms_give_their_values_and_integer_names_give_ints():
    spec = spec_of(grid={
        'loop.delay_samples': {'geomspace': [1, 8, 4]},
        'plant.layers': {'scale': [0.5, 1, 2]},
        'plant.prestretch_x': {'linspace': [0.9, 1.1, 3], 'relative': True},
        'controller.pid.ti_s': {'values': [0.05, 0.1]},
        'plant.load_cell_noise_rms_v': ['1e-6'],      # YAML 1.1 reads 1e-6 as a string
    })
    delay, layers, prestretch, ti, noise = spec.grid
    assert delay.values == (1, 2, 4, 8) and all(type(v) is int for v in delay.values)
    assert layers.values == (1, 2, 4) and all(type(v) is int for v in layers.values)
    assert prestretch.values == pytest.approx(tuple(f * DEFAULT_PARAMETERS.prestretch_x for f in (0.9, 1.0, 1.1)))
    assert ti.values == (0.05, 0.1)
    assert noise.values == (1e-6,)


def test_the_film_is_the_nominal_plant_and_the_base_of_relative_values():
    spec = spec_of(film={'relative_permittivity': 5.0},
                   grid={'plant.relative_permittivity': {'scale': [1.0, 1.2]}})
    assert spec.nominal_plant == DEFAULT_PARAMETERS.replace(relative_permittivity=5.0)
    assert spec.grid[0].values == pytest.approx((5.0, 6.0))
    assert StudySpec.from_mapping(spec.to_mapping()) == spec
    assert spec.digest() != spec_of(grid={'plant.relative_permittivity': {'scale': [1.0, 1.2]}}).digest()


def test_the_nominal_loop_is_the_benchs_hv_driver():
    assert NOMINAL_LOOP.driver_v_sig_limit_v == pytest.approx((7450.0 - 210.0) / 1071.0)
    assert NOMINAL_LOOP.driver_slew_v_per_s == 20.0


BAD = [
    # (changes to the small spec, the key named, a fragment of what is allowed)
    ({'laws': ['pidd']}, 'laws[0].controller_type', 'known: pid, nonlinear'),
    ({'laws': ['pid', 'pid']}, 'laws[1].label', 'labels must be unique'),
    ({'laws': [{'controller_type': 'pid', 'label': 'a b'}]}, 'laws[0].label', '[A-Za-z0-9_.-]'),
    ({'laws': [{'controller_type': 'pid', 'params': {'pid.kpp': 1.0}}]}, 'laws[0].params.pid.kpp',
     'did you mean pid.kp'),
    ({'laws': [{'controller_type': 'pid', 'params': {'nonlinear.kp': 1.0}}]}, 'laws[0].params.nonlinear.kp',
     "a parameter of law 'nonlinear'"),
    ({'laws': [{'controller_type': 'pid', 'params': {'pid.kp': -1.0}}]}, 'laws[0].params.pid.kp',
     'below its minimum 0.0'),
    ({'laws': []}, 'laws', 'non-empty list'),
    ({'study': 'Film Tolerance'}, 'study', '[a-z0-9_-]'),
    ({'seed': -1}, 'seed', 'integer >= 0'),
    ({'sede': 1}, 'sede', 'allowed: study, seed'),
    ({'film': {'thickness': 1e-3}}, 'film.thickness', 'no plant parameter'),
    ({'film': {'film_thickness_m': -1.0}}, 'film', 'film_thickness_m must be >= 1e-06'),
    ({'grid': {'plant.film_thikness_m': [1e-3]}}, 'grid.plant.film_thikness_m', 'did you mean plant.film_thickness_m'),
    ({'grid': {'film_thickness_m': [1e-3]}}, 'grid.film_thickness_m', 'plant., loop., controller.'),
    ({'grid': {'loop.delay': [1]}}, 'grid.loop.delay', 'known: loop.sample_period_s, loop.delay_samples'),
    ({'grid': {'controller.pid.kq': [1.0]}}, 'grid.controller.pid.kq', 'did you mean controller.pid.kp'),
    ({'grid': {'loop.delay_samples': []}}, 'grid.loop.delay_samples', 'at least one value'),
    ({'grid': {'loop.delay_samples': [1, 1]}}, 'grid.loop.delay_samples', 'repeats a value'),
    ({'grid': {'loop.delay_samples': [1.5]}}, 'grid.loop.delay_samples', 'takes integers'),
    ({'grid': {'loop.delay_samples': [-1]}}, 'grid.loop.delay_samples', 'integer >= 0'),
    ({'grid': {'plant.film_thickness_m': {'scale': [0.5, 100.0]}}}, 'grid.plant.film_thickness_m',
     'scale[1] = 100.0: film_thickness_m must be <= 0.01 m'),
    ({'grid': {'plant.electrode_width_m': [0.5]}}, 'grid.plant.electrode_width_m', 'must not exceed film_width_m'),
    ({'grid': {'plant.film_thickness_m': {'geomspace': [0.0, 1e-3, 3]}}}, 'grid.plant.film_thickness_m.geomspace',
     'must be > 0'),
    ({'grid': {'plant.film_thickness_m': {'linspace': [1e-4, 1e-3, 2.5]}}}, 'grid.plant.film_thickness_m.linspace',
     'n must be an integer >= 1'),
    ({'grid': {'plant.film_thickness_m': {'scale': [1.0], 'values': [1e-3]}}}, 'grid.plant.film_thickness_m',
     'exactly one of'),
    ({'grid': {'controller.nonlinear.kp': [1.0]}}, 'grid.controller.nonlinear.kp', 'which the study does not run'),
    ({'grid': {'controller.setpoint_min_n': [1.0]}}, 'grid.controller.setpoint_min_n', 'changes nothing'),
    ({'grid': {'controller.pid.kp': ['fast']}}, 'grid.controller.pid.kp[0]', 'must be a number'),
    ({'monte_carlo': {'draws': 0}}, 'monte_carlo.draws', 'integer >= 1'),
    ({'monte_carlo': {'draws': 2, 'vary': {'plant.prestretch_x': {'normal': [5.0, -0.1]}}}},
     'monte_carlo.vary.plant.prestretch_x.normal', 'sd must be >= 0'),
    ({'monte_carlo': {'draws': 2, 'vary': {'plant.prestretch_x': {'uniform': [5.0, 4.0]}}}},
     'monte_carlo.vary.plant.prestretch_x.uniform', 'low must be below high'),
    ({'monte_carlo': {'draws': 2, 'vary': {'plant.prestretch_x': {'lognormal': [0.0, 0.1]}}}},
     'monte_carlo.vary.plant.prestretch_x.lognormal', 'median must be > 0'),
    ({'monte_carlo': {'draws': 2, 'vary': {'plant.prestretch_x': {'normal': [5.0]}}}},
     'monte_carlo.vary.plant.prestretch_x.normal', 'list of 2 numbers'),
    ({'monte_carlo': {'draws': 2, 'vary': {'plant.prestretch_x': {'gauss': [5.0, 0.1]}}}},
     'monte_carlo.vary.plant.prestretch_x.gauss', 'allowed: normal, uniform, lognormal, integers, choice'),
    ({'monte_carlo': {'draws': 2, 'vary': {'loop.delay_samples': {'normal': [2.0, 1.0]}}}},
     'monte_carlo.vary.loop.delay_samples', 'use {integers: [low, high]} or {choice: [...]}'),
    ({'monte_carlo': {'draws': 2, 'vary': {'loop.delay_samples': {'integers': [-1, 2]}}}},
     'monte_carlo.vary.loop.delay_samples.integers', 'integer >= 0'),
    ({'grid': {'plant.prestretch_x': [5.0]}, 'monte_carlo': {'draws': 2, 'vary': {
        'plant.prestretch_x': {'normal': [5.0, 0.1]}}}}, 'monte_carlo.vary.plant.prestretch_x', 'also a grid axis'),
    ({'grid': {'loop.lowpass_cutoff_hz': [3.0], 'controller.measurement_lowpass_hz': [5.0]}},
     'loop.lowpass_cutoff_hz', 'the same filter'),
    ({'laws': [{'controller_type': 'pid', 'params': {'pid.kp': 1.0}}], 'grid': {'controller.pid.kp': [2.0]}},
     'laws[0].params.pid.kp', 'set it in one place'),
    ({'profile': {'levels_n': [4.3, 6.0], 'dwell_s': 0.6, 'lead_in_s': 0.6}}, 'profile.levels_n[1]',
     'outside the set-point range 2-5 N'),
    ({'profile': {'levels_n': [4.3, 4.3], 'dwell_s': 0.6, 'lead_in_s': 0.6}}, 'profile.levels_n[1]', 'a step of 0 N'),
    ({'profile': {'levels_n': [4.3], 'dwell_s': 0.6, 'lead_in_s': 0.6}}, 'profile.levels_n', 'at least two levels'),
    ({'profile': {'levels_n': [4.3, 4.0], 'dwell_s': 0.0, 'lead_in_s': 0.6}}, 'profile', 'dwell_s'),
    ({'profile': {'levels_n': [4.3, 4.0], 'dwell': 0.6, 'lead_in_s': 0.6}}, 'profile.dwell', 'allowed: levels_n'),
]


@pytest.mark.parametrize('changes, key, allowed', BAD, ids=[b[1] + ':' + b[2][:20] for b in BAD])
def test_a_bad_spec_is_refused_naming_the_file_the_key_and_what_is_allowed(changes, key, allowed):
    with pytest.raises(SpecError) as caught:
        spec_of(**changes)
    message = str(caught.value)
    assert message.startswith(f'small.yaml: {key}: '), message
    assert allowed in message, message
    assert caught.value.key == key and caught.value.source == 'small.yaml'
    assert isinstance(caught.value, ValueError)


def test_a_missing_or_broken_file_is_a_spec_error_naming_it(tmp_path):
    with pytest.raises(SpecError, match=re.escape(str(tmp_path / 'none.yaml')) + ': cannot read the spec'):
        load_spec(tmp_path / 'none.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('study: x\nlaws: [pid\n')
    with pytest.raises(SpecError, match=r'broken\.yaml: not valid YAML at line \d+'):
        load_spec(broken)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    with pytest.raises(SpecError, match=r'empty\.yaml: must be a mapping, got nothing'):
        load_spec(empty)


def test_a_spec_error_survives_pickling_with_its_parts():
    error = pickle.loads(pickle.dumps(SpecError('a.yaml', 'seed', 'must be an integer >= 0, got -1')))
    assert str(error) == 'a.yaml: seed: must be an integer >= 0, got -1'
    assert (error.source, error.key) == ('a.yaml', 'seed')
