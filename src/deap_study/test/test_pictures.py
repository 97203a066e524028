"""The study's pictures and worst cases, from a small synthetic results table
(deap_study.pictures, deap_study.results, deap_study.worst_cases)."""

from __future__ import annotations

import csv
import itertools
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from deap_study import pictures
from deap_study.pictures import write_pictures
from deap_study.results import ResultsError, axis_label, load_results
from deap_study.worst_cases import worst_cases

THICKNESS_M = (0.4e-3, 0.5e-3, 0.6e-3)
DELAY_SAMPLES = (1, 4)
PID_KP = (1.0, 3.0)
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def synthetic_table(*, draws: int = 4, grid: tuple[str, ...] = ('thickness', 'delay', 'kp')) -> pa.Table:
    """Rows as the study writes them: pid and nonlinear over a grid, ``draws`` Monte-Carlo draws of C11.

    pid gets worse with delay and a thinner film and faults (OSCILLATION) at 4 samples and 0.4 mm;
    nonlinear stays stable everywhere; draw 1 never settles.
    """
    axes = {'thickness': THICKNESS_M, 'delay': DELAY_SAMPLES, 'kp': PID_KP}
    rows: list[dict] = []
    for law in ('pid', 'nonlinear'):
        points = list(itertools.product(*(axes[g] for g in grid)))
        if law == 'nonlinear' and 'kp' in grid:   # a law without controller.pid.kp collapses that axis
            k = grid.index('kp')
            points = list(dict.fromkeys(p[:k] + (math.nan,) + p[k + 1:] for p in points))
        for grid_index, point in enumerate(points):
            values = dict(zip(grid, point))
            for draw in range(draws):
                thickness = values.get('thickness', 0.5e-3)
                delay = values.get('delay', 1)
                bad = (0.5e-3 - thickness) * 1e4 + delay   # 0 ... 5
                overshoot = (0.5 + 2.0 * bad + 0.1 * draw) if law == 'pid' else 0.3 + 0.01 * draw
                fault = 'OSCILLATION' if law == 'pid' and delay == 4 and thickness < 0.45e-3 else ''
                settled = draw != 1 and not fault
                stable = settled and overshoot < 8.0
                row = {'case_id': len(rows), 'law': law, 'controller_type': law, 'grid_index': grid_index,
                       'draw': draw, 'seed': 1000 + draw}
                if 'thickness' in grid:
                    row['plant.film_thickness_m'] = thickness
                if 'delay' in grid:
                    row['loop.delay_samples'] = float(delay)
                if 'kp' in grid:
                    row['controller.pid.kp'] = values['kp'] if law == 'pid' else math.nan
                if draws > 1:
                    row['plant.amplifier_offset_c11_v'] = 200.0 + 5.0 * draw
                row.update({
                    'steps': 2, 'settled_steps': 2 if settled else 1, 'overshoot_pct_max': overshoot,
                    'overshoot_pct_mean': overshoot / 2, 'settling_time_s_max': 0.2 + 0.01 * draw if settled
                    else math.inf, 'settling_time_s_mean': 0.15, 'steady_state_error_n_max': 1e-3,
                    'oscillation_amplitude_n_max': 0.0, 'ring_growth_per_s_max': math.nan,
                    'stability': 'undecided', 'hv_peak_v': 6000.0 + 10 * draw, 'fault': fault,
                    'fault_time_s': 1.0 if fault else math.nan, 'fault_reason': 'ring' if fault else '',
                    'breakdown': False, 'stable': stable, 'sim_wall_s': 0.02})
                rows.append(row)
    return pa.Table.from_pylist(rows)


def test_grid_and_monte_carlo_parameters_come_from_the_table_without_a_spec():
    res = load_results(synthetic_table())
    assert res.grid == ('plant.film_thickness_m', 'loop.delay_samples', 'controller.pid.kp')
    assert res.monte_carlo == ('plant.amplifier_offset_c11_v',)
    assert res.draws == 4 and res.laws == ['pid', 'nonlinear']
    assert pictures.law_axes(res, 'pid') == list(res.grid)
    assert pictures.law_axes(res, 'nonlinear') == ['plant.film_thickness_m', 'loop.delay_samples']


def test_the_spec_in_the_results_folder_gives_the_grid_order(tmp_path):
    pq.write_table(synthetic_table(), tmp_path / 'results.parquet')
    spec = {'study': 't', 'grid': {'loop.delay_samples': [1, 4], 'plant.film_thickness_m': {'scale': [0.8, 1, 1.2]}},
            'monte_carlo': {'draws': 4, 'vary': {'plant.amplifier_offset_c11_v': {'normal': [210.0, 5.0]}}}}
    (tmp_path / 'spec.yaml').write_text(yaml.safe_dump(spec, sort_keys=False), encoding='utf-8')
    res = load_results(tmp_path)
    assert res.grid == ('loop.delay_samples', 'plant.film_thickness_m')
    assert res.results_dir == tmp_path
    assert res.replay_command(7) == f'ros2 run deap_bench replay_case {tmp_path} 7'


def test_a_cell_counts_its_stable_cases_faults_and_median_overshoot():
    res = load_results(synthetic_table())
    c = res.columns
    rows = np.flatnonzero((c['law'] == 'pid') & (c['plant.film_thickness_m'] == 0.4e-3)
                          & (c['loop.delay_samples'] == 4))
    cell = pictures.cell_of(res, rows)
    assert cell.cases == 8 and cell.stable_fraction == 0.0 and cell.faulted == 8
    assert cell.faults == {'OSCILLATION': 8}
    rows = np.flatnonzero((c['law'] == 'nonlinear') & (c['loop.delay_samples'] == 1))
    cell = pictures.cell_of(res, rows)
    assert cell.stable_fraction == pytest.approx(0.75) and cell.faulted == 0     # draw 1 never settles
    assert cell.overshoot_pct_median == pytest.approx(0.315)


def test_write_pictures_draws_both_maps_per_law_the_distribution_and_the_worst_cases(tmp_path):
    lines: list[str] = []
    paths = write_pictures(synthetic_table(), tmp_path, n_worst=3, say=lines.append)
    names = {p.name for p in paths}
    assert names == {'stability_pid.png', 'overshoot_pid.png', 'stability_nonlinear.png', 'overshoot_nonlinear.png',
                     'settling_times.png', 'worst_cases.md', 'worst_cases.csv', 'pictures.md'}
    for path in paths:
        if path.suffix == '.png':
            assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000
    assert lines == []   # nothing left out
    page = (tmp_path / 'pictures.md').read_text(encoding='utf-8')
    assert '![pid: stability map](stability_pid.png)' in page and 'Notes' not in page


def test_the_map_labels_its_axes_with_units_and_facets_the_third_grid_parameter():
    res = load_results(synthetic_table())
    fig = pictures._draw_map(res, 'pid', ['plant.film_thickness_m', 'loop.delay_samples', 'controller.pid.kp'],
                             pictures._STABILITY)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ['controller.pid.kp = 1', 'controller.pid.kp = 3']
    assert panels[0].get_xlabel() == 'plant.film_thickness_m [m]'
    assert panels[0].get_ylabel() == 'loop.delay_samples [samples]'
    texts = [t.get_text() for t in panels[0].texts]
    assert '0 %\n4/4 faulted' in texts          # 0.4 mm, 4 samples: every draw faults
    assert '4 draws' in fig.get_suptitle()


def test_a_cell_whose_film_cannot_hold_the_levels_says_so_on_the_map():
    table = synthetic_table()
    thin = np.asarray(table.column('plant.film_thickness_m').to_pylist()) == 0.6e-3
    table = table.append_column('levels_out_of_reach', pa.array(np.where(thin, 1, 0)))
    res = load_results(table)
    c = res.columns
    assert pictures.cell_of(res, np.flatnonzero(thin & (c['law'] == 'pid'))).out_of_reach == int(
        np.sum(thin & (c['law'] == 'pid')))
    fig = pictures._draw_map(res, 'nonlinear', ['plant.film_thickness_m', 'loop.delay_samples'], pictures._OVERSHOOT)
    (panel,) = [ax for ax in fig.axes if ax.get_xlabel()]
    assert sum('4/4 out of reach' in t.get_text() for t in panel.texts) == 2   # 0.6 mm at both delays
    assert 'the film cannot hold every level (out of reach)' in [t.get_text() for t in fig.legends[0].texts]


def test_the_settling_legend_counts_the_unsettled_cases():
    res = load_results(synthetic_table())
    fig = pictures._draw_settling(res)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    # pid: 12 grid points x 4 draws = 48 cases, draw 1 (12) and the faulted cell's other draws (2 x 3) unsettled
    assert labels[0].startswith('pid: 30/48 settled, 18 unsettled') and '12 grid points x 4 draws' in labels[0]
    assert labels[1].startswith('nonlinear: 18/24 settled, 6 unsettled') and '6 grid points' in labels[1]


def test_one_grid_parameter_gives_a_curve_and_none_a_line_saying_why(tmp_path):
    lines: list[str] = []
    paths = write_pictures(synthetic_table(grid=('kp',)), tmp_path, say=lines.append)
    names = {p.name for p in paths}
    assert 'stability_overshoot_pid.png' in names and 'stability_pid.png' not in names
    assert not any('nonlinear' in n and n.endswith('.png') for n in names)
    assert any(line.startswith('pid: one grid parameter varies (controller.pid.kp)') for line in lines)
    assert any(line.startswith('nonlinear: no grid parameter') for line in lines)
    assert 'nonlinear: no grid parameter' in (tmp_path / 'pictures.md').read_text(encoding='utf-8')


def test_without_monte_carlo_there_is_no_distribution_and_it_says_so(tmp_path):
    lines: list[str] = []
    paths = write_pictures(synthetic_table(draws=1), tmp_path, say=lines.append)
    assert 'settling_times.png' not in {p.name for p in paths}
    assert 'stability_pid.png' in {p.name for p in paths}
    assert any('no Monte-Carlo draws' in line for line in lines)


def test_worst_cases_put_faults_first_then_unstable_then_overshoot(tmp_path):
    table = synthetic_table()
    rows = worst_cases(table, n=10)
    assert [r['fault'] for r in rows[:8]] == ['OSCILLATION'] * 8
    assert all(not r['stable'] for r in rows[8:])
    overshoots = [r['overshoot_pct_max'] for r in rows[:8]]
    assert overshoots == sorted(overshoots, reverse=True)
    assert rows[0]['parameters']['plant.film_thickness_m'] == 0.4e-3
    assert rows[0]['replay'] == f'ros2 run deap_bench replay_case RESULTS {rows[0]["case_id"]}'
    nonlinear = worst_cases(table, n=2, law='nonlinear')
    assert [r['law'] for r in nonlinear] == ['nonlinear'] * 2
    assert 'controller.pid.kp' not in nonlinear[0]['parameters']   # NaN: the law ignores it
    by_hv = worst_cases(table, n=3, by='hv_peak_v')
    assert [r['hv_peak_v'] for r in by_hv] == [6030.0] * 3
    with pytest.raises(ResultsError, match='cannot rank by'):
        worst_cases(table, by='law')
    with pytest.raises(ResultsError, match="no law 'lqr'"):
        worst_cases(table, law='lqr')


def test_the_worst_case_files_hold_each_law_with_its_replay_command(tmp_path):
    pq.write_table(synthetic_table(), tmp_path / 'results.parquet')
    paths = write_pictures(tmp_path, tmp_path / 'pictures', n_worst=2)
    with open(tmp_path / 'pictures' / 'worst_cases.csv', encoding='utf-8') as stream:
        rows = list(csv.DictReader(stream))
    assert [r['law'] for r in rows] == ['pid', 'pid', 'nonlinear', 'nonlinear']
    assert rows[0]['fault'] == 'OSCILLATION' and rows[0]['controller.pid.kp'] in ('1.0', '3.0')
    assert rows[2]['controller.pid.kp'] == ''
    assert rows[0]['replay'] == f'ros2 run deap_bench replay_case {tmp_path} {rows[0]["case_id"]}'
    md = (tmp_path / 'pictures' / 'worst_cases.md').read_text(encoding='utf-8')
    assert '## pid' in md and '## nonlinear' in md and '| overshoot_pct_max [%] |' in md
    assert f'`ros2 run deap_bench replay_case {tmp_path} {rows[0]["case_id"]}`' in md
    assert tmp_path / 'pictures' / 'pictures.md' in paths


def test_axis_labels_take_the_unit_from_the_suffix():
    assert axis_label('plant.film_thickness_m') == 'plant.film_thickness_m [m]'
    assert axis_label('plant.ogden_mu1_pa') == 'plant.ogden_mu1_pa [Pa]'
    assert axis_label('plant.breakdown_field_unstretched_v_per_m') == 'plant.breakdown_field_unstretched_v_per_m [V/m]'
    assert axis_label('controller.pid.ti_s') == 'controller.pid.ti_s [s]'
    assert axis_label('plant.prestretch_x') == 'plant.prestretch_x'
    assert axis_label('overshoot_pct_max') == 'overshoot_pct_max [%]'
    assert [pictures.pct_text(v) for v in (172.87, 12.4, 0.77, math.nan)] == ['173 %', '12 %', '0.77 %', 'n/a']


def test_a_missing_folder_or_column_is_one_line_and_exit_1(tmp_path, capsys):
    assert pictures.main([str(tmp_path / 'nowhere')]) == 1
    err = capsys.readouterr().err
    assert err.startswith('pictures: error: ') and err.count('\n') == 1 and 'no such results file' in err
    with pytest.raises(ResultsError, match='lacks the column'):
        load_results(synthetic_table().drop_columns(['stable']))
