"""Targets of a tuning: the text ``overshoot<=1%,settling<=0.5s`` read into bounds on result
columns, the case cost against them, and the quantile that scores a cloud."""

from __future__ import annotations

import math

import pytest

from deap_study.targets import Target, TargetError, case_cost, parse_targets, quantile


def test_the_issue_example_reads_as_two_bounds_on_the_worst_step():
    overshoot, settling = parse_targets('overshoot<=1%,settling<=0.5s')
    assert overshoot == Target('overshoot', 'overshoot_pct_max', 1.0, '%')
    assert settling == Target('settling', 'settling_time_s_max', 0.5, 's')
    assert str(settling) == 'settling <= 0.5 s'


def test_units_are_converted_to_the_column_unit_and_spaces_are_allowed():
    targets = parse_targets(' settling <= 450 ms , steady_error<=2mN, hv_peak<=7.2kV,oscillation<=0.003')
    assert [(t.column, t.limit) for t in targets] == [
        ('settling_time_s_max', pytest.approx(0.45)), ('steady_state_error_n_max', pytest.approx(0.002)),
        ('hv_peak_v', pytest.approx(7200.0)), ('oscillation_amplitude_n_max', pytest.approx(0.003))]


@pytest.mark.parametrize(('text', 'says'), [
    ('', 'no target'),
    ('overshoot', 'NAME<=VALUE'),
    ('overshoot>=1%', 'NAME<=VALUE'),
    ('rise<=0.1s', "unknown name 'rise'"),
    ('settling<=0.5%', "unit '%' not one of s, ms"),
    ('overshoot<=1..2%', 'is not a number'),
    ('overshoot<=0%', 'finite number > 0'),
    ('overshoot<=-1%', 'finite number > 0'),
    ('overshoot<=1%,overshoot<=2%', 'given twice'),
])
def test_text_that_cannot_be_read_is_one_clear_error(text, says):
    with pytest.raises(TargetError, match='^[^\n]*$') as exc:
        parse_targets(text)
    assert says in str(exc.value)


def row(**kw):
    base = {'overshoot_pct_max': 0.5, 'settling_time_s_max': 0.4, 'fault': '', 'breakdown': False,
            'stability': 'undecided'}
    return {**base, **kw}


def test_the_cost_is_the_largest_value_over_limit():
    targets = parse_targets('overshoot<=1%,settling<=0.5s')
    assert case_cost(row(), targets) == pytest.approx(0.8)            # settling 0.4 / 0.5
    assert case_cost(row(overshoot_pct_max=2.0), targets) == pytest.approx(2.0)


@pytest.mark.parametrize('bad', [
    {'settling_time_s_max': math.inf}, {'settling_time_s_max': math.nan}, {'fault': 'OSCILLATION'},
    {'breakdown': True}, {'stability': 'growing'}, {'stability': 'sustained'}])
def test_a_fault_a_breakdown_a_ring_or_an_unsettled_step_costs_infinity(bad):
    assert case_cost(row(**bad), parse_targets('overshoot<=1%,settling<=0.5s')) == math.inf


def test_the_quantile_is_one_of_the_values_so_infinities_are_kept():
    values = [0.1 * k for k in range(1, 10)] + [math.inf]   # 10 values, the worst infinite
    assert quantile(values, 0.9) == pytest.approx(0.9)        # 9 of the 10 at or below it
    assert quantile(values, 1.0) == math.inf
    assert quantile(values, 0.5) == pytest.approx(0.5)
    assert quantile([3.0], 0.9) == 3.0
    assert math.isnan(quantile([], 0.9))
