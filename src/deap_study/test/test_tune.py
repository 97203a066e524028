"""The pure logic of ``tune``: the law's gains, the candidates of the grid and the compass
search, the Monte-Carlo cloud about an identified film, the round's study spec, the search on a
made-up cost landscape, and the printed ``ros2 param set`` lines and params file."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from deap_control import settings
from deap_control.laws import LawRegistry, PidController
from deap_model import DEFAULT_PARAMETERS
from deap_study.gain_search import Candidate, evaluate, grid_candidates, neighbours, search
from deap_study.spec import StudySpec
from deap_study.targets import parse_targets
from deap_study.tune import (
    DEFAULT_SPREADS,
    TuneError,
    cloud,
    default_gains,
    param_set_lines,
    params_snippet,
    study_mapping,
)

NONLINEAR = {'kp': 0.6, 'ti_s': 0.012, 'td_s': 0.0117}   # config/force_controller.yaml


class _Gainless(PidController):
    controller_type = 'gainless'

    @classmethod
    def param_specs(cls):
        return ()


def test_the_searched_gains_start_from_the_laws_declared_defaults():
    assert default_gains('nonlinear') == NONLINEAR
    assert default_gains('pid') == {'kp': 2.2, 'ti_s': 0.057, 'td_s': 0.0047}


def test_an_unknown_law_and_a_law_without_gains_are_refused():
    with pytest.raises(TuneError, match="no control law 'nope'"):
        default_gains('nope')
    lab = LawRegistry.of({'pid': PidController, 'gainless': _Gainless})
    with pytest.raises(TuneError, match="law 'gainless' has no PID gains to tune .lacks kp, ti_s"):
        default_gains('gainless', registry=lab)


def test_the_grid_spans_half_to_twice_each_default_gain():
    grid = grid_candidates(NONLINEAR, 3)
    assert len(set(grid)) == 27
    assert Candidate.of(**NONLINEAR) in grid
    kps = sorted({c.kp for c in grid})
    assert kps == [pytest.approx(0.3), pytest.approx(0.6), pytest.approx(1.2)]
    assert grid_candidates(NONLINEAR, 1) == [Candidate.of(**NONLINEAR)]
    assert len(set(grid_candidates(NONLINEAR, 2))) == 8


def test_the_neighbours_change_one_gain_by_the_factor():
    best = Candidate.of(**NONLINEAR)
    around = neighbours(best, 2.0)
    assert len(set(around)) == 6
    for c in around:
        ratios = np.array([c.kp / best.kp, c.ti_s / best.ti_s, c.td_s / best.td_s])
        changed = np.abs(np.log(ratios)) > 1e-3
        assert changed.sum() == 1
        assert ratios[changed][0] == pytest.approx(2.0 ** np.sign(np.log(ratios[changed][0])), rel=1e-3)


def test_candidates_carry_four_significant_digits_and_the_derivative_filter_follows_td():
    c = Candidate.of(0.123456, 0.0123456, 0.0117)
    assert (c.kp, c.ti_s, c.td_s, c.derivative_filter_s) == (0.1235, 0.01235, 0.0117, 0.00117)
    assert c.params('nonlinear') == {'nonlinear.kp': 0.1235, 'nonlinear.ti_s': 0.01235, 'nonlinear.td_s': 0.0117,
                                     'nonlinear.derivative_filter_s': 0.00117}


def test_the_cloud_is_centred_on_the_identified_film():
    film = DEFAULT_PARAMETERS.replace(relative_permittivity=4.9, amplifier_offset_c11_v=190.0,
                                      clamp_mode_frequency_hz=0.0)
    vary = cloud(film)
    assert vary['plant.relative_permittivity'] == {'lognormal': [4.9, DEFAULT_SPREADS['relative_permittivity'][1]]}
    assert vary['plant.amplifier_offset_c11_v'] == {'normal': [190.0, 10.0]}
    assert 'plant.clamp_mode_frequency_hz' not in vary     # a rigid mount: nothing to vary
    assert len(vary) == len(DEFAULT_SPREADS) - 1


def mapping(film=DEFAULT_PARAMETERS, draws=3, candidates=None):
    candidates = candidates or [('r0-000', Candidate.of(**NONLINEAR)), ('r0-001', Candidate.of(0.3, 0.012, 0.0117))]
    return study_mapping(name='tune-nonlinear-round-0', law='nonlinear', candidates=candidates, film=film,
                         vary=cloud(film), draws=draws, seed=7, levels_n=(4.3, 4.0), dwell_s=0.6, lead_in_s=0.6)


def test_a_round_is_a_valid_study_one_law_entry_per_candidate_with_the_identified_amplifier():
    film = DEFAULT_PARAMETERS.replace(amplifier_gain_c10=1050.0, amplifier_offset_c11_v=200.0)
    spec = StudySpec.from_mapping(mapping(film), source='tune round 0')
    assert [law.label for law in spec.laws] == ['r0-000', 'r0-001']
    assert spec.draws == 3
    first = spec.law('r0-001').params
    assert first['nonlinear.kp'] == 0.3 and first['nonlinear.derivative_filter_s'] == 0.00117
    assert first['amplifier_gain_c10'] == 1050.0 and first['amplifier_offset_c11_v'] == 200.0
    assert spec.profile.levels_n == (4.3, 4.0)
    assert {d.name for d in spec.vary} == set(cloud(film))
    assert spec.nominal_plant == film      # the laws' film model, as film_params_file on the bench


def test_every_candidate_meets_the_same_draws():
    from deap_study.cases import expand
    cases = expand(StudySpec.from_mapping(mapping(draws=4), source='tune round 0'))
    assert len(cases) == 8
    by_law = {}
    for c in cases:
        by_law.setdefault(c.law, []).append((c.draw, c.seed, tuple(sorted(c.plant.items()))))
    assert by_law['r0-000'] == by_law['r0-001']
    assert len({plant for _, _, plant in by_law['r0-000']}) == 4


# --------------------------------------------------------------------------- the search on a made-up landscape
OPTIMUM = {'kp': 0.6 * 2 ** 0.75, 'ti_s': 0.012 / 2 ** 0.5, 'td_s': 0.0117}


def landscape_rows(labels, draws=10):
    """Rows whose overshoot and settling grow with the log-distance of the gains from OPTIMUM; draw k
    adds k % of scatter, and a kp above 3x the default faults."""
    rows = []
    for label, c in labels.items():
        d2 = sum(np.log(getattr(c, g) / OPTIMUM[g]) ** 2 for g in OPTIMUM)
        for k in range(draws):
            rows.append({'law': label, 'overshoot_pct_max': 0.3 + 2.0 * d2 * (1 + 0.01 * k),
                         'settling_time_s_max': 0.3 + 0.5 * d2 + 0.005 * k, 'stability': 'undecided',
                         'fault': 'OSCILLATION' if c.kp > 1.8 else '', 'breakdown': False})
    return rows


def test_the_search_improves_on_the_grid_and_never_runs_a_candidate_twice():
    targets = parse_targets('overshoot<=1%,settling<=0.5s')
    ran: list[Candidate] = []
    sizes = []

    def run_round(r, labels):
        assert all(label.startswith(f'r{r}-') for label in labels)
        ran.extend(labels.values())
        sizes.append(len(labels))
        return landscape_rows(labels)

    said = []
    result = search(NONLINEAR, targets, points=3, rounds=6, q=0.9, run_round=run_round, say=said.append)
    assert len(ran) == len(set(ran)) == result.evaluated
    assert set(result.evaluations) == set(ran) and Candidate.of(**NONLINEAR) in result.evaluations
    assert sizes[0] == 27 and all(s <= 6 for s in sizes[1:])
    grid_best = min(evaluate(landscape_rows(dict(enumerate(grid_candidates(NONLINEAR, 3)))),
                             dict(enumerate(grid_candidates(NONLINEAR, 3))), targets, 0.9),
                    key=lambda e: e.rank())
    assert result.best.score < grid_best.score
    assert result.best.met and result.best.pass_fraction == 1.0
    best = result.best.candidate
    assert abs(math.log(best.kp / OPTIMUM['kp'])) < 0.2 and abs(math.log(best.ti_s / OPTIMUM['ti_s'])) < 0.2
    assert len(said) == 7 and said[0].startswith('round 0 done (27 candidates)')


def test_when_every_candidate_fails_the_one_with_most_passing_draws_wins():
    targets = parse_targets('settling<=0.5s')
    labels = {'a': Candidate.of(1, 1, 1), 'b': Candidate.of(2, 2, 2)}
    rows = [{'law': 'a', 'settling_time_s_max': s, 'stability': 'undecided', 'fault': '', 'breakdown': False}
            for s in (0.1, math.inf, math.inf, math.inf)]
    rows += [{'law': 'b', 'settling_time_s_max': s, 'stability': 'undecided', 'fault': '', 'breakdown': False}
             for s in (0.1, 0.2, 0.3, math.inf)]
    a, b = evaluate(rows, labels, targets, 1.0)
    assert a.score == b.score == math.inf and not a.met
    assert (a.pass_fraction, b.pass_fraction) == (0.25, 0.75)
    assert min((a, b), key=lambda e: e.rank()) is b
    assert evaluate(rows, labels, targets, 0.75)[1].met


# --------------------------------------------------------------------------- what is printed
def test_the_param_set_lines_and_the_params_file_are_force_controller_parameters(tmp_path):
    best = Candidate.of(1.0, 0.015, 0.0001)
    film = DEFAULT_PARAMETERS.replace(amplifier_gain_c10=1071.0, amplifier_offset_c11_v=201.25)
    lines = param_set_lines('nonlinear', best, film)
    assert lines[0] == 'ros2 param set /force_controller nonlinear.kp 1.0'    # a double, not the int 1
    assert 'ros2 param set /force_controller nonlinear.derivative_filter_s 1.0e-05' in lines
    assert lines[-2:] == ['ros2 param set /force_controller amplifier_gain_c10 1071.0',
                          'ros2 param set /force_controller amplifier_offset_c11_v 201.25']
    doc = yaml.safe_load(params_snippet('nonlinear', best, film, tmp_path / 'film.yaml'))
    params = doc['force_controller']['ros__parameters']
    assert params['film_params_file'] == str(tmp_path / 'film.yaml')
    specs = {s.name: s for s in settings.CONTROLLER_PARAMS}
    flat = {f'nonlinear.{k}': v for k, v in params.pop('nonlinear').items()}
    flat.update({k: v for k, v in params.items() if k not in ('film_params_file', 'controller_type')})
    assert len(flat) == 6
    for name, value in flat.items():
        assert type(value) is float and specs[name].check(value) == value, name
    assert flat['nonlinear.kp'] == 1.0 and flat['nonlinear.derivative_filter_s'] == 1e-05
    for line in lines:   # the same values as the file, read back as doubles
        _, _, _, _, name, value = line.split()
        assert yaml.safe_load(value) == flat[name] and type(yaml.safe_load(value)) is float


def test_the_levels_must_be_held_within_breakdown_and_the_hv_drivers_clamp():
    from deap_model import reachable_force_range_n, static_force_n
    from deap_study.tune import check_levels, level_range_n
    assert level_range_n(DEFAULT_PARAMETERS) == reachable_force_range_n(DEFAULT_PARAMETERS, 0.01)   # breakdown first
    weak = DEFAULT_PARAMETERS.replace(amplifier_gain_c10=900.0)   # the driver's 6.76 V clamp: 6294 V
    low, high = level_range_n(weak)
    assert low == pytest.approx(static_force_n(900.0 * (7450.0 - 210.0) / 1071.0 + 210.0, weak))
    assert 3.0 < low < 3.2
    check_levels((4.3, 4.0, 3.4, 3.1), weak)
    with pytest.raises(TuneError, match=r'--levels: 4.7, 3.05 N outside .* \(3\.\d{3}-4\.59\d N\)'):
        check_levels((4.7, 4.0, 3.05), weak)
