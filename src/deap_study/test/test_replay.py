"""Replaying one case of a study offline, and its files for the simulated bench (deap_study.replay)."""

from __future__ import annotations

import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from deap_model import load_parameters_yaml
from deap_study import replay
from deap_study.case_run import run_cases
from deap_study.cases import case_plant, expand
from deap_study.spec import StudySpec
from deap_study.store import rows_table

#: A tiny study: two laws, two delays, two Monte-Carlo draws of C11 (8 cases, ~20 ms each).
SPEC = {
    'study': 'replay-test', 'seed': 7,
    'laws': [{'controller_type': 'pid'}, {'controller_type': 'nonlinear', 'params': {'nonlinear.kp': 0.5}}],
    'profile': {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6},
    'grid': {'loop.delay_samples': [1, 3]},
    'monte_carlo': {'draws': 2, 'vary': {'plant.amplifier_offset_c11_v': {'normal': [210.0, 20.0]}}},
}


@pytest.fixture(scope='module')
def study():
    spec = StudySpec.from_mapping(SPEC, source='test')
    return spec, expand(spec), run_cases(expand(spec), spec)


def _folder(path, spec, rows):
    path.mkdir(parents=True, exist_ok=True)
    (path / 'spec.yaml').write_text(spec.to_yaml(), encoding='utf-8')
    pq.write_table(rows_table(rows), path / 'results.parquet')
    return path


def test_the_replay_matches_the_table_and_draws_the_case(study, tmp_path, capsys):
    spec, cases, rows = study
    folder = _folder(tmp_path / 'results', spec, rows)
    assert replay.main([str(folder), '6', '-o', str(tmp_path / 'out')]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f'case 6 of {folder} (study replay-test): nonlinear (nonlinear), grid point 1, draw 0')
    assert '  loop.delay_samples = 3' in out
    assert 'the replay matches the table (results.parquet): all' in out
    picture = tmp_path / 'out' / 'case-6.png'
    assert f'time series: {picture}' in out
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_study_not_finished_is_read_from_its_parts(study, tmp_path, capsys):
    spec, cases, rows = study
    folder = tmp_path / 'results'
    (folder / 'parts').mkdir(parents=True)
    (folder / 'spec.yaml').write_text(spec.to_yaml(), encoding='utf-8')
    pq.write_table(rows_table(rows[:4]), folder / 'parts' / 'batch-00000.parquet')
    assert replay.main([str(folder), '2']) == 0
    assert 'the replay matches the table (batch-00000.parquet)' in capsys.readouterr().out
    assert replay.main([str(folder), '6']) == 0
    out = capsys.readouterr().out
    assert 'case 6 is in no results file' in out and 'nothing to compare' in out
    assert (folder / 'replay' / 'case-6.png').is_file()


def test_a_metric_that_differs_is_named_and_exits_1(study, tmp_path, capsys):
    spec, cases, rows = study
    changed = [dict(r) for r in rows]
    changed[2]['overshoot_pct_max'] += 1.0
    folder = _folder(tmp_path / 'results', spec, changed)
    assert replay.main([str(folder), '2']) == 1
    out = capsys.readouterr().out
    assert 'the replay does NOT match the table: 1 column(s) differ (overshoot_pct_max)' in out
    assert (folder / 'replay' / 'case-2.png').is_file()   # default OUT: RESULTS/replay


def test_a_table_of_another_spec_is_refused_in_one_line(study, tmp_path, capsys):
    spec, cases, rows = study
    changed = [dict(r) for r in rows]
    changed[1]['plant.amplifier_offset_c11_v'] = 150.0
    folder = _folder(tmp_path / 'results', spec, changed)
    assert replay.main([str(folder), '1']) == 1
    err = capsys.readouterr().err
    assert err.startswith('replay_case: error: case 1: the table has plant.amplifier_offset_c11_v = 150.0')
    assert 'not of this spec' in err and err.count('\n') == 1


@pytest.mark.parametrize('args, message', [
    (['{folder}', '8'], "no case 8: the study 'replay-test' has cases 0..7"),
    (['{tmp}/nowhere', '0'], 'no spec.yaml'),
])
def test_no_such_case_or_folder_is_one_line_and_exit_1(study, tmp_path, capsys, args, message):
    spec, cases, rows = study
    folder = _folder(tmp_path / 'results', spec, rows)
    argv = [a.format(folder=folder, tmp=tmp_path) for a in args]
    assert replay.main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith('replay_case: error: ') and message in err and err.count('\n') == 1


def test_bench_files_carry_the_case_plant_law_and_profile(study, tmp_path, capsys):
    spec, cases, rows = study
    folder = _folder(tmp_path / 'results', spec, rows)
    out_dir = tmp_path / 'out'
    assert replay.main([str(folder), '7', '--bench', '-o', str(out_dir)]) == 0
    printed = capsys.readouterr().out
    params_path = out_dir / 'case-7.params.yaml'
    assert (f'ros2 run deap_bench bench --controller --recorder --ros-args --params-file {params_path.resolve()}'
            in printed)
    assert f'ros2 run deap_bench experiment --ros-args --params-file {params_path.resolve()}' in printed
    assert 'note: loop.delay_samples 3: the graph has its own transport delay' in printed
    case = cases[7]
    assert load_parameters_yaml(params_path, 'plant') == case_plant(case, spec)   # the case's plant, every field
    params = yaml.safe_load(params_path.read_text(encoding='utf-8'))
    assert params['plant']['ros__parameters']['seed'] == case.seed % 2**31
    controller = params['force_controller']['ros__parameters']
    assert controller['controller_type'] == 'nonlinear' and controller['nonlinear']['kp'] == 0.5
    assert 'pid' not in controller and controller['measurement_lowpass_hz'] == 3.0
    hv = params['hv_amplifier']['ros__parameters']
    assert hv['auto_activate'] is True and hv['slew_rate_v_per_s'] == 20.0
    assert hv['v_kv_max_v'] == pytest.approx(7450.0)   # the study's nominal loop: the driver's default clamp
    assert params['load_cell']['ros__parameters']['c2_v_per_n'] == case_plant(case, spec).load_cell_sensitivity_v_per_n
    assert Path(params['experiment']['ros__parameters']['profile_file']) == (out_dir / 'case-7.profile.yaml').resolve()
    assert params['recorder']['ros__parameters']['bag'] == str((out_dir / 'case-7-bag').resolve())


def test_same_takes_nan_as_nan_and_compare_skips_the_wall_time():
    assert replay.same(math.nan, math.nan) and replay.same(math.inf, math.inf) and not replay.same(math.nan, 0.0)
    assert replay.same(1.0, 1.0 + 1e-12) and not replay.same(1.0, 1.0 + 1e-6)
    assert replay.same(True, True) and not replay.same(True, 1.5) and replay.same('', '')
    assert replay.compare({'a': 1.0, 'sim_wall_s': 0.1}, {'a': 1.0, 'sim_wall_s': 0.2}) == []
    assert replay.compare({'a': 1.0}, {'a': 2.0, 'b': ''}) == [('a', 1.0, 2.0), ('b', '<missing>', '')]


def test_a_study_with_its_own_film_gives_the_controller_that_film(tmp_path):
    spec = StudySpec.from_mapping({**SPEC, 'film': {'relative_permittivity': 4.9}}, source='test')
    case = expand(spec)[0]
    params, film, notes = replay.bench_parameters(spec, case, tmp_path)
    controller = params['force_controller']['ros__parameters']
    assert controller['film_params_file'] == str((tmp_path / 'case-0.film.yaml').resolve())
    assert film['plant']['ros__parameters']['relative_permittivity'] == 4.9
    assert params['plant']['ros__parameters']['relative_permittivity'] == 4.9   # the plant's nominal too
    replay.write_bench_files(spec, case, tmp_path)
    assert load_parameters_yaml(tmp_path / 'case-0.film.yaml') == spec.nominal_plant
