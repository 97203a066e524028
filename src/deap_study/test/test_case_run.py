"""One case run (deap_study.case_run): the row, its determinism, and what model error does to it.

Small profile: 4.3 N for 0.6 s, then a step to 4.0 N held 0.6 s (1.2 s simulated, tens of ms a case).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from deap_analysis.metrics import StepMetrics
from deap_sim.closed_loop import ClosedLoopRun
from deap_study.case_run import ROW_COLUMNS, driver_fault, row_columns, run_case, run_cases, summarise
from deap_study.cases import expand
from deap_study.spec import StudySpec

PROFILE = {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6}
BASE = {'study': 'rows', 'seed': 5, 'laws': ['pid'], 'profile': PROFILE}


def spec_of(**changes) -> StudySpec:
    return StudySpec.from_mapping({**copy.deepcopy(BASE), **changes}, source='rows.yaml')


def only_row(**changes) -> dict:
    spec = spec_of(**changes)
    case, = expand(spec)
    return run_case(case, spec)


def same_row(a: dict, b: dict, ignore: tuple[str, ...] = ()) -> bool:
    """Equal in every column but the wall time and ``ignore``, in the same order (NaN equal to NaN)."""
    keys = [k for k in a if k not in ('sim_wall_s', *ignore)]
    if keys != [k for k in b if k not in ('sim_wall_s', *ignore)]:
        return False
    for k in keys:
        x, y = a[k], b[k]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y or type(x) is not type(y):
            return False
    return True


def test_a_film_too_soft_for_the_levels_counts_them_out_of_reach():
    assert only_row()['levels_out_of_reach'] == 0
    # a film 20 % softer holds at most 3.87 N at 0 V: the step to 4.0 N cannot settle
    soft = only_row(grid={'plant.ogden_mu1_pa': {'scale': [0.8]}})
    assert soft['levels_out_of_reach'] == 1 and soft['settled_steps'] == 0
    # a driver clamp of 3 V (about 3.4 kV) cannot pull the film down to 4.0 N
    assert only_row(grid={'loop.driver_v_sig_limit_v': [3.0]})['levels_out_of_reach'] == 1


def test_a_row_has_the_documented_columns_with_the_values_applied():
    spec = spec_of(laws=['pid', 'nonlinear'], grid={'loop.delay_samples': [2], 'controller.pid.kp': [2.0]},
                   monte_carlo={'draws': 1, 'vary': {'plant.amplifier_offset_c11_v': {'normal': [210.0, 5.0]}}})
    rows = run_cases(expand(spec), spec)
    assert [list(r) for r in rows] == [list(row_columns(spec))] * 2
    assert row_columns(spec)[6:9] == ('loop.delay_samples', 'controller.pid.kp', 'plant.amplifier_offset_c11_v')
    assert set(row_columns(spec)) == set(ROW_COLUMNS) | set(spec.varied_names)
    pid, nonlinear = rows
    assert pid['law'] == 'pid' and nonlinear['controller_type'] == 'nonlinear'
    assert pid['loop.delay_samples'] == 2 and type(pid['loop.delay_samples']) is int
    assert pid['controller.pid.kp'] == 2.0 and math.isnan(nonlinear['controller.pid.kp'])
    assert pid['plant.amplifier_offset_c11_v'] == nonlinear['plant.amplifier_offset_c11_v'] != 210.0
    assert pid['seed'] == nonlinear['seed']
    for row in rows:
        assert row['steps'] == 1 and row['settled_steps'] == 1
        assert row['fault'] == '' and math.isnan(row['fault_time_s']) and row['fault_reason'] == ''
        assert row['breakdown'] is False and row['stable'] is True
        assert 0.0 <= row['overshoot_pct_max'] < 5.0 and 0.0 <= row['settling_time_s_max'] < 0.6
        assert row['settling_time_s_mean'] == row['settling_time_s_max']
        assert 3000.0 < row['hv_peak_v'] < 7450.0
        assert row['stability'] == 'undecided'      # a 0.6 s hold cannot tell a slow growth
        assert row['sim_wall_s'] > 0.0


def test_rows_are_the_same_whatever_the_order_and_the_call():
    spec = spec_of(laws=['pid', 'nonlinear'],
                   monte_carlo={'draws': 2, 'vary': {'plant.amplifier_offset_c11_v': {'normal': [210.0, 10.0]}}})
    cases = expand(spec)
    forward = run_cases(cases, spec)
    backward = run_cases(cases[::-1], spec)[::-1]
    assert len(forward) == 4
    assert all(same_row(a, b) for a, b in zip(forward, backward))
    # common random numbers: a law's draws see the same plant and noise as the other law's
    by_draw = {(r['law'], r['draw']): r for r in forward}
    for k in range(2):
        assert by_draw[('pid', k)]['seed'] == by_draw[('nonlinear', k)]['seed']
        assert by_draw[('pid', k)]['plant.amplifier_offset_c11_v'] == \
            by_draw[('nonlinear', k)]['plant.amplifier_offset_c11_v']
    # and the noise differs between draws, so do the metrics
    assert forward[0]['seed'] != forward[1]['seed']
    assert forward[0]['steady_state_error_n_max'] != forward[1]['steady_state_error_n_max']


def test_a_law_ignores_another_laws_gain_axis():
    spec = spec_of(laws=['pid', 'nonlinear'], grid={'controller.pid.kp': [1.0, 8.0]})
    rows = run_cases(expand(spec), spec)
    assert [(r['law'], r['grid_index']) for r in rows] == [('pid', 0), ('pid', 1), ('nonlinear', 0)]
    plain = only_row(laws=['nonlinear'])
    assert same_row(rows[2], plain, ignore=('controller.pid.kp', 'case_id'))
    # pid's own gain does change pid: 8 V/N overshoots where the default does not
    assert rows[1]['overshoot_pct_max'] > rows[0]['overshoot_pct_max'] + 2.0


def test_a_gross_model_error_is_worse_than_the_nominal_plant():
    nominal = only_row()
    delayed = only_row(grid={'loop.delay_samples': [40]})
    assert delayed['overshoot_pct_max'] > 5.0 * max(nominal['overshoot_pct_max'], 0.5)
    # half the film's thickness halves its pre-tension: the 4.3 N set point is out of reach
    thin = only_row(grid={'plant.film_thickness_m': {'scale': [0.5]}})
    assert thin['settled_steps'] == 0 and thin['settling_time_s_max'] == math.inf
    assert thin['steady_state_error_n_max'] > 100 * nominal['steady_state_error_n_max']
    assert nominal['stable'] and not thin['stable']


def test_a_film_that_breaks_down_below_the_set_points_voltage_latches_breakdown():
    row = only_row(grid={'plant.breakdown_field_unstretched_v_per_m': {'scale': [0.5]}})
    assert row['breakdown'] is True and row['fault'] == 'BREAKDOWN'
    assert 0.0 < row['fault_time_s'] < 1.2 and 'broke down' in row['fault_reason']
    assert row['settled_steps'] == 0 and row['settling_time_s_max'] == math.inf
    assert math.isnan(row['overshoot_pct_max']) and row['stable'] is False


def synthetic_run(force_n: np.ndarray, breakdown_time_s: float = math.nan) -> ClosedLoopRun:
    n = len(force_n)
    t = np.arange(1, n + 1) * 1e-3
    zeros = np.zeros(n)
    return ClosedLoopRun(time_s=t, setpoint_n=zeros, measured_force_n=force_n, force_n=force_n,
                         load_cell_force_n=force_n, command_v=zeros, v_sig_v=zeros, voltage_v=zeros + 3000.0,
                         gain_factor=zeros, saturated=np.zeros(n, dtype=bool), breakdown_time_s=breakdown_time_s,
                         raw_force_n=force_n)


def test_the_hv_drivers_own_detectors_say_which_fault_would_latch():
    t = np.arange(1, 3001) * 1e-3
    quiet = 4.0 + 0.005 * np.sin(2 * np.pi * 3.0 * t)
    code, at_s, reason = driver_fault(synthetic_run(quiet))
    assert code == '' and math.isnan(at_s) and reason == ''
    # a ring of 0.3 N at 40 Hz (0.21 N RMS, above 0.1 N) from 0.5 s: OSCILLATION after 1 s of it
    ring = quiet + np.where(t > 0.5, 0.3 * np.sin(2 * np.pi * 40.0 * t), 0.0)
    code, at_s, reason = driver_fault(synthetic_run(ring))
    assert code == 'OSCILLATION' and 1.5 < at_s < 1.7 and 'sustained oscillation' in reason
    # a persistent 1 N step of the force: the driver's force-step detector latches BREAKDOWN
    step = np.where(t > 1.0, 3.0, 4.0)
    code, at_s, reason = driver_fault(synthetic_run(step))
    assert code == 'BREAKDOWN' and 1.0 < at_s < 1.01 and 'force stepped' in reason
    # the plant broke down (the run stops there): BREAKDOWN at that time
    code, at_s, reason = driver_fault(synthetic_run(quiet[:800], breakdown_time_s=0.801))
    assert (code, at_s) == ('BREAKDOWN', 0.801) and 'broke down' in reason


def step(overshoot_pct: float, settling_time_s: float, *, ring_verdict: str = 'none', error_n: float = 0.001,
         growth: float = math.nan) -> StepMetrics:
    return StepMetrics(index=0, t_start_s=0.0, from_n=4.3, to_n=4.0, rise_time_s=0.05, overshoot_pct=overshoot_pct,
                       settling_time_s=settling_time_s, steady_state_error_n=error_n, iae_n_s=0.01,
                       oscillation_amplitude_n=0.0, oscillation_frequency_hz=math.nan, peak_n=4.0, band_n=0.003,
                       ring_growth_per_s=growth, ring_verdict=ring_verdict, ring_amplitude_n=0.01,
                       ring_envelope_variation=0.1, hold_s=30.0)


def test_the_summary_takes_the_worst_step_and_says_inf_for_an_unsettled_one():
    good, late = step(1.0, 0.2), step(3.0, 0.4, error_n=-0.004, growth=-0.5)
    s = summarise([good, late])
    assert (s['steps'], s['settled_steps']) == (2, 2)
    assert s['overshoot_pct_max'] == 3.0 and s['overshoot_pct_mean'] == 2.0
    assert s['settling_time_s_max'] == 0.4 and s['settling_time_s_mean'] == pytest.approx(0.3)
    assert s['steady_state_error_n_max'] == 0.004 and s['ring_growth_per_s_max'] == -0.5
    assert s['stability'] == 'stable'
    unsettled = summarise([good, step(2.0, math.nan, ring_verdict='growing', growth=0.3), None])
    assert (unsettled['steps'], unsettled['settled_steps']) == (3, 1)
    assert unsettled['settling_time_s_max'] == unsettled['settling_time_s_mean'] == math.inf
    assert unsettled['stability'] == 'growing' and unsettled['ring_growth_per_s_max'] == 0.3
    none = summarise([None])
    assert math.isnan(none['overshoot_pct_max']) and none['stability'] == 'undecided'


def test_a_case_that_fails_names_itself(monkeypatch):
    from deap_study import case_run

    def broken(*args, **kwargs):
        raise FloatingPointError('the plant diverged')

    monkeypatch.setattr(case_run, 'simulate', broken)
    spec = spec_of()
    with pytest.raises(case_run.CaseError, match=r'case 0 \(pid, grid point 0, draw 0\): FloatingPointError: '
                                                 r'the plant diverged'):
        run_case(expand(spec)[0], spec)
