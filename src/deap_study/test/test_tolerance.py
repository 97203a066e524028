"""The tolerated range of one varied parameter per law (deap_study.tolerance), from synthetic tables."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from deap_study import tolerance
from deap_study.reach import film_reach_n
from deap_study.results import ResultsError, load_results
from deap_study.tolerance import (
    Criterion,
    Tolerance,
    folder_tolerances,
    reach_check,
    table_lines,
    tolerances,
)

C11_V = (160.0, 185.0, 210.0, 235.0, 260.0, 285.0)
PARAM = 'plant.amplifier_offset_c11_v'


def _table(outcomes: dict[str, dict[float, tuple[str, float]]], draws: int = 1) -> pa.Table:
    """One row per law, value and draw; ``outcomes[law][value]`` is (fault, overshoot %)."""
    rows = []
    for law, by_value in outcomes.items():
        for grid_index, (value, (fault, overshoot)) in enumerate(sorted(by_value.items())):
            for draw in range(draws):
                rows.append({'case_id': len(rows), 'law': law, 'grid_index': grid_index, 'draw': draw,
                             PARAM: value, 'stable': not fault, 'fault': fault, 'breakdown': False,
                             'overshoot_pct_max': overshoot + (1.0 if draw else 0.0),
                             'settling_time_s_max': 0.5, 'steps': 6,
                             'settled_steps': 5 if value >= 285.0 else 6})
    return pa.Table.from_pylist(rows)


def test_the_range_ends_before_the_first_failing_value_on_each_side():
    pid = {160.0: ('', 9.0), 185.0: ('', 3.0), 210.0: ('', 1.0), 235.0: ('', 2.0),
           260.0: ('OSCILLATION', 2.0), 285.0: ('', 1.0)}   # passes again beyond a failure: not tolerated
    nonlinear = {v: ('', 0.5) for v in C11_V}
    res = load_results(_table({'pid': pid, 'nonlinear': nonlinear}))
    got = {t.law: t for t in tolerances(res, PARAM, 210.0)}
    assert got['pid'] == Tolerance('pid', PARAM, 210.0, 185.0, 235.0, 160.0, 260.0,
                                   'overshoot up to 9.0 %', 'OSCILLATION')
    assert got['nonlinear'] == Tolerance('nonlinear', PARAM, 210.0, 160.0, 285.0)


def test_a_failing_nominal_tolerates_nothing_and_the_limit_is_a_parameter():
    outcomes = {'pid': {v: ('', 6.0) for v in C11_V}}
    res = load_results(_table(outcomes))
    (t,) = tolerances(res, PARAM, 210.0)
    assert (t.low, t.high, t.why_below) == (None, None, 'overshoot up to 6.0 %')
    assert 'nothing: the nominal fails' in table_lines([t])[2]
    (t,) = tolerances(res, PARAM, 210.0, Criterion(overshoot_limit_pct=10.0))
    assert (t.low, t.high, t.fails_below, t.fails_above) == (160.0, 285.0, None, None)


def test_a_point_fails_when_any_of_its_cases_fails_and_says_how_many():
    res = load_results(_table({'pid': {v: ('', 4.5 if v == 235.0 else 1.0) for v in C11_V}}, draws=3))
    (t,) = tolerances(res, PARAM, 210.0)   # draws 1 and 2 overshoot by 5.5 % at 235 V
    assert (t.high, t.fails_above, t.why_above) == (210.0, 235.0, 'overshoot up to 5.5 % (2 of 3 cases)')


def test_the_table_gives_values_with_units_and_factors_of_the_nominal():
    t = Tolerance('pid', 'plant.ogden_mu1_pa', 39.4e3, 31.52e3, 47.28e3, 27.58e3, None, 'BREAKDOWN', '')
    (line,) = table_lines([t])[2:]
    assert line == ('| `plant.ogden_mu1_pa` | 39400 Pa | pid | 31520 Pa (×0.80) … 47280 Pa (×1.20) '
                    '| 27580 Pa (×0.70): BREAKDOWN | none on the grid |')


def test_a_grid_without_the_nominal_or_a_missing_column_is_refused():
    res = load_results(_table({'pid': {v: ('', 1.0) for v in C11_V}}))
    with pytest.raises(ResultsError, match='does not hold the nominal 200'):
        tolerances(res, PARAM, 200.0)
    with pytest.raises(ResultsError, match="no column 'loop.delay_samples'"):
        tolerances(res, 'loop.delay_samples', 1)


def _folder(tmp_path, name: str, grid: dict) -> str:
    folder = tmp_path / name
    folder.mkdir()
    table = _table({'pid': {v: ('', 1.0) for v in C11_V}})
    for name in grid:
        if name not in table.column_names:
            table = table.append_column(name, pa.array([1.0] * table.num_rows))
    pq.write_table(table, folder / 'results.parquet')
    spec = {'study': 'tol', 'seed': 1, 'laws': [{'controller_type': 'pid'}], 'grid': grid,
            'profile': {'levels_n': [4.3, 4.0, 3.7, 3.4], 'dwell_s': 2.5, 'lead_in_s': 2.0}}
    (folder / 'spec.yaml').write_text(yaml.safe_dump(spec), encoding='utf-8')
    return str(folder)


def test_the_command_prints_the_table_of_a_folder_and_refuses_two_axes_in_one_line(tmp_path, capsys):
    one = _folder(tmp_path, 'one', {PARAM: {'values': list(C11_V)}})
    assert tolerance.main([one]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[2].startswith('| `plant.amplifier_offset_c11_v` | 210 V | pid | 160 V (×0.76) … 285 V (×1.36) |')
    assert folder_tolerances(one)[0].fails_above is None
    two = _folder(tmp_path, 'two', {PARAM: {'values': list(C11_V)}, 'loop.delay_samples': [1, 2]})
    assert tolerance.main([two]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'varies one grid parameter, this one 2' in err[0]


def test_with_require_settled_an_unsettled_step_fails_too():
    res = load_results(_table({'pid': {v: ('', 1.0) for v in C11_V}}))
    (t,) = tolerances(res, PARAM, 210.0)
    assert t.fails_above is None
    (t,) = tolerances(res, PARAM, 210.0, Criterion(require_settled=True))
    assert (t.high, t.fails_above, t.why_above) == (260.0, 285.0, 'unsettled 1 of 6 steps')
    assert 'every step settled' in table_lines([t], Criterion(require_settled=True))[0]


def test_the_film_reach_is_the_static_force_from_c11_to_the_clamp():
    from deap_model import DEFAULT_PARAMETERS
    from deap_model.static import reachable_force_range_n, static_force_n
    low, high = film_reach_n(DEFAULT_PARAMETERS, 6.76)
    assert high == pytest.approx(reachable_force_range_n(DEFAULT_PARAMETERS)[1])   # 4.596 N at C11
    # the driver's 7450 V is above 99 % of the 7.5 kV breakdown: the breakdown margin rules
    assert low == pytest.approx(reachable_force_range_n(DEFAULT_PARAMETERS)[0])
    assert 2.4 < low < 2.5 and 4.59 < high < 4.6
    # a lower clamp rules where it is below the margin
    assert film_reach_n(DEFAULT_PARAMETERS, 6.0)[0] == pytest.approx(static_force_n(1071.0 * 6.0 + 210.0))


def test_a_staircase_the_film_cannot_hold_is_out_of_reach_and_ends_the_range():
    from deap_model import DEFAULT_PARAMETERS
    reach = reach_check([4.0, 3.7, 3.4], DEFAULT_PARAMETERS, 'plant.ogden_mu1_pa')
    assert reach(39.4e3) == ''
    assert reach(0.8 * 39.4e3).startswith('out of reach: the film holds ')   # too soft to hold 4.0 N
    assert reach(0.8 * 39.4e3).endswith('not 4 N')
    res = load_results(_table({'pid': {v: ('', 1.0) for v in C11_V}}))
    (t,) = tolerances(res, PARAM, 210.0, reach=lambda v: 'out of reach: x' if v <= 160.0 else '')
    assert (t.low, t.fails_below, t.why_below) == (185.0, 160.0, 'out of reach: x')
    # the loop's clamp is a reach too: at 3 V of V_sig the film cannot go below about 3.9 N
    assert reach_check([3.4], DEFAULT_PARAMETERS, 'loop.driver_v_sig_limit_v')(3.0).endswith('not 3.4 N')


def test_numbers_keep_four_digits_without_an_exponent():
    from deap_study.tolerance import number_text
    assert [number_text(v) for v in (1285.2, 39400.0, 4.5, 0.0005, 0.00045, 3.6e-06, 0.0, 16.0)] == [
        '1285', '39400', '4.5', '0.0005', '0.00045', '3.6e-06', '0', '16']
