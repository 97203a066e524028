"""The cases of a study (deap_study.cases): their order, their values, their common random numbers."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from deap_model import DEFAULT_PARAMETERS
from deap_study.cases import build_law, case_loop, case_plant, case_values, draw_values, expand, noise_seed
from deap_study.names import NOMINAL_LOOP
from deap_study.spec import SpecError, StudySpec

PROFILE = {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6}
STUDY = {
    'study': 'cases', 'seed': 11, 'profile': PROFILE,
    'laws': ['pid', {'controller_type': 'nonlinear', 'label': 'nl'}],
    'grid': {'plant.film_thickness_m': {'scale': [0.9, 1.0, 1.1]}, 'controller.pid.kp': [1.0, 2.0]},
    'monte_carlo': {'draws': 4, 'vary': {
        'plant.amplifier_offset_c11_v': {'normal': [210.0, 20.0]},
        'plant.prestretch_x': {'uniform': [0.98, 1.02], 'relative': True},
        'loop.delay_samples': {'integers': [1, 3]},
        'controller.pid.td_s': {'lognormal': [0.005, 0.2]}}},
}


def spec_of(**changes) -> StudySpec:
    return StudySpec.from_mapping({**copy.deepcopy(STUDY), **changes}, source='cases.yaml')


def test_cases_come_law_then_grid_point_then_draw_and_a_law_ignores_another_laws_axis():
    spec = spec_of()
    cases = expand(spec)
    # pid: 3 thicknesses x 2 gains x 4 draws; nl ignores pid.kp: 3 x 1 x 4
    assert len(cases) == 24 + 12
    assert [c.case_id for c in cases] == list(range(36))
    keys = [(c.law, c.grid_index, c.draw) for c in cases]
    assert keys == sorted(keys, key=lambda k: (['pid', 'nl'].index(k[0]), k[1], k[2]))
    pid = [c for c in cases if c.law == 'pid']
    assert [c.grid_index for c in pid[::4]] == [0, 1, 2, 3, 4, 5]
    # the first axis is the slowest: grid point 1 is the first thickness with the second gain
    assert pid[4].plant['film_thickness_m'] == pytest.approx(0.9 * 0.5e-3) and pid[4].controller['pid.kp'] == 2.0
    nl = [c for c in cases if c.law == 'nl']
    # the ignored axis collapses to its first point: the grid indices of kp's first value
    assert sorted({c.grid_index for c in nl}) == [0, 2, 4]
    assert all(c.controller == {} and c.controller_type == 'nonlinear' for c in nl)
    assert all('controller.pid.kp' not in c.values() for c in nl)
    # the same grid_index is the same plant point for both laws
    for c in nl:
        twin = next(p for p in pid if p.grid_index == c.grid_index and p.draw == c.draw)
        assert twin.plant == c.plant and twin.loop == c.loop


def test_a_draw_has_the_same_values_for_every_law_and_grid_point_from_its_seed_sequence():
    spec = spec_of()
    cases = expand(spec)
    for k in range(4):
        rng = np.random.default_rng(np.random.SeedSequence([11, k]))
        offset = rng.normal(210.0, 20.0)
        prestretch = DEFAULT_PARAMETERS.prestretch_x * rng.uniform(0.98, 1.02)
        delay = int(rng.integers(1, 3, endpoint=True))
        td = rng.lognormal(math.log(0.005), 0.2)
        of_draw = [c for c in cases if c.draw == k]
        assert len(of_draw) == 9
        for c in of_draw:
            assert c.plant['amplifier_offset_c11_v'] == offset
            assert c.plant['prestretch_x'] == prestretch
            assert c.loop['delay_samples'] == delay and type(c.loop['delay_samples']) is int
            assert c.seed == noise_seed(11, k)
            if c.law == 'pid':
                assert c.controller['pid.td_s'] == td
            else:
                assert 'pid.td_s' not in c.controller   # drawn (the stream stays common) but not applied
    assert len({noise_seed(11, k) for k in range(4)}) == 4
    assert noise_seed(12, 0) != noise_seed(11, 0)
    assert draw_values(spec, 2) == draw_values(spec, 2)


def test_expansion_is_deterministic_and_independent_of_other_draws():
    a, b = expand(spec_of()), expand(spec_of())
    assert a == b
    more = spec_of(monte_carlo={**STUDY['monte_carlo'], 'draws': 6})
    first = [c for c in expand(more) if c.draw < 4]
    assert [(c.law, c.grid_index, c.draw, c.seed, c.plant, c.loop, c.controller) for c in first] == \
        [(c.law, c.grid_index, c.draw, c.seed, c.plant, c.loop, c.controller) for c in a]


def test_without_monte_carlo_one_draw_with_the_nominal_values():
    spec = spec_of(monte_carlo=None, grid=None)
    cases = expand(spec)
    assert [(c.law, c.grid_index, c.draw) for c in cases] == [('pid', 0, 0), ('nl', 0, 0)]
    assert all(c.plant == {} and c.loop == {} and c.controller == {} for c in cases)
    assert case_plant(cases[0], spec) == DEFAULT_PARAMETERS
    assert cases[0].seed == cases[1].seed == noise_seed(11, 0)


def test_a_case_applies_the_law_values_the_loop_and_the_drivers_limits():
    spec = spec_of(laws=[{'controller_type': 'pid', 'params': {'measurement_lowpass_hz': 5.0, 'pid.ti_s': 0.1}}],
                   grid={'loop.delay_samples': [3]}, monte_carlo=None)
    case, = expand(spec)
    values = case_values(case, spec)
    assert values['controller_type'] == 'pid' and values['pid.ti_s'] == 0.1
    elements = case_loop(case, values)
    # the node's low-pass is the loop's; the driver's clamp and slew are the bench's
    assert elements.lowpass_cutoff_hz == 5.0 and elements.delay_samples == 3
    assert elements.driver_v_sig_limit_v == NOMINAL_LOOP.driver_v_sig_limit_v
    law = build_law(values, elements, spec.nominal_plant)
    assert law.limits.max_v == pytest.approx(NOMINAL_LOOP.driver_v_sig_limit_v)
    assert law.limits.max_rate_v_per_s == NOMINAL_LOOP.driver_slew_v_per_s
    lowpass = spec_of(grid={'loop.lowpass_cutoff_hz': [1.0]}, monte_carlo=None)
    assert case_loop(expand(lowpass)[0], case_values(expand(lowpass)[0], lowpass)).lowpass_cutoff_hz == 1.0


def test_a_grid_point_and_draw_that_cannot_run_together_is_refused_when_expanded():
    # each width is valid against the nominal film; an electrode wider than the film is not
    spec = spec_of(grid={'plant.electrode_width_m': [0.01, 0.05], 'plant.film_width_m': [0.1, 0.02]},
                   monte_carlo=None)
    with pytest.raises(SpecError, match=r'cases\.yaml: plant\.electrode_width_m, plant\.film_width_m: grid point 3, '
                                        r'draw 0 \(pid\): .*must not exceed film_width_m'):
        expand(spec)
    wide = spec_of(grid=None, monte_carlo={'draws': 50, 'vary': {'plant.prestretch_x': {'normal': [1.5, 1.0]}}})
    with pytest.raises(SpecError, match=r'plant\.prestretch_x: grid point 0, draw \d+ \(pid\): prestretch_x=.*'
                                        r'must be >= 1\.0'):
        expand(wide)
    gains = spec_of(grid=None, monte_carlo={'draws': 50, 'vary': {'controller.pid.kp': {'normal': [0.5, 1.0]}}})
    with pytest.raises(SpecError, match=r'controller\.pid\.kp: grid point 0, draw \d+ \(pid\): pid\.kp=.* '
                                        r'is below its minimum 0\.0'):
        expand(gains)
