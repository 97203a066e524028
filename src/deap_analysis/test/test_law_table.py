"""The laws side by side (deap_analysis.law_table): the rows from a graph run and from offline figures."""

import math
from pathlib import Path

import numpy as np
import pytest

from deap_analysis import RunData, RunReport, Signal, StepMetrics
from deap_analysis.law_comparison import HoldFigures, LawFigures, LevelFigures
from deap_analysis.law_table import LawRow, graph_row, offline_row, table_markdown


def _step(index: int, t_start_s: float, to_n: float, overshoot_pct: float, settling_s: float,
          iae_n_s: float, gap_s: float = 0.001) -> StepMetrics:
    return StepMetrics(index=index, t_start_s=t_start_s, from_n=to_n + 0.3, to_n=to_n, rise_time_s=0.05,
                       overshoot_pct=overshoot_pct, settling_time_s=settling_s, steady_state_error_n=0.0,
                       iae_n_s=iae_n_s, oscillation_amplitude_n=0.0, oscillation_frequency_hz=math.nan,
                       peak_n=to_n, band_n=0.003, max_loop_gap_s=gap_s)


def _run(duration_s: float, command_v: np.ndarray, i_term_v: np.ndarray, t_s: np.ndarray) -> RunData:
    empty = Signal.empty()
    return RunData(path=Path('x'), start_ns=0, complete=True, config=None, config_updates=[],
                   setpoint=Signal(np.array([0.0, duration_s]), {'setpoint_n': np.array([4.0, 4.0])}),
                   force=empty, command=Signal(t_s, {'command_v': command_v}), hv_voltage=empty,
                   controller=Signal(t_s, {'i_term_v': i_term_v}), actuator=empty)


def test_graph_row_sums_the_steps_and_takes_the_drift_over_the_last_60_percent():
    # two levels of 2 s (steps at 0 and 2 s); the command ramps at 1 V/s through each level and
    # the integral term is constant: RMS of a ramp over 1.2 s about its mean = 1.2 / sqrt(12) V
    t = np.arange(4000) / 1000.0
    command = np.mod(t, 2.0) * 1.0
    run = _run(4.0, command, np.full_like(t, 0.3), t)
    report = RunReport(path='x', label='x', controller_type='pid', complete=True, duration_s=4.0,
                       settling_band=0.01, band_basis='step',
                       steps=[_step(0, 0.0, 4.0, 2.0, 0.2, 0.010, gap_s=0.004),
                              _step(1, 2.0, 3.7, 5.0, 0.4, 0.020, gap_s=0.012)])
    row = graph_row('pid', run, report)
    assert (row.law, row.source, row.levels) == ('pid', 'graph', 2)
    assert row.max_overshoot_pct == 5.0
    assert row.mean_settling_s == pytest.approx(0.3)
    assert row.settling_spread == pytest.approx(2.0)
    assert row.iae_mn_s == pytest.approx(30.0)
    assert row.command_rms_drift_mv == pytest.approx(1.2 / math.sqrt(12) * 1e3, rel=0.01)
    assert row.i_term_rms_drift_mv == pytest.approx(0.0, abs=1e-9)
    assert row.max_loop_gap_ms == pytest.approx(12.0)
    assert math.isnan(row.hold_i_term_drift_mv)


def test_a_level_that_never_settles_makes_the_spread_never():
    t = np.arange(2000) / 1000.0
    run = _run(2.0, np.ones_like(t), np.ones_like(t), t)
    report = RunReport(path='x', label='x', controller_type='pid', complete=True, duration_s=2.0,
                       settling_band=0.01, band_basis='step',
                       steps=[_step(0, 0.0, 4.0, 2.0, 0.2, 0.01), _step(1, 1.0, 3.7, 80.0, math.nan, 0.3)])
    row = graph_row('pid', run, report, broke_down=True)
    assert math.isinf(row.mean_settling_s) and math.isinf(row.settling_spread)
    text = table_markdown([row])
    assert '| pid | graph | 2 (film broke down) | 80.00 | never | never |' in text


def test_offline_row_and_the_table():
    levels = (LevelFigures(4.0, 1.0, 0.2, 0.004, 2.0, 0.001, 0.002, True),
              LevelFigures(3.7, 3.0, 0.3, 0.006, 2.5, 0.003, 0.004, True))
    hold = HoldFigures(setpoint_n=3.7, duration_s=60.0, i_term_drift_v=-0.0125, i_term_peak_to_peak_v=0.02,
                       command_drift_v=0.1, force_rms_error_n=0.001)
    row = offline_row(LawFigures('nonlinear', levels, hold, math.nan))
    assert (row.source, row.levels, row.max_overshoot_pct) == ('offline', 2, 3.0)
    assert row.mean_settling_s == pytest.approx(0.25) and row.settling_spread == pytest.approx(1.5)
    assert row.iae_mn_s == pytest.approx(10.0)
    assert row.command_rms_drift_mv == pytest.approx(2.0) and row.i_term_rms_drift_mv == pytest.approx(3.0)
    assert row.hold_i_term_drift_mv == pytest.approx(-12.5)
    assert not row.broke_down
    lines = table_markdown([row]).splitlines()
    assert len(lines) == 3 and lines[0].startswith('| law | where | levels |')
    assert lines[2] == '| nonlinear | offline | 2 | 3.00 | 0.250 | 1.50 | 10.0 | 2.00 | 3.00 | -12.50 | — |'
    assert row.to_dict()['max_loop_gap_ms'] is None


def test_a_settling_time_of_zero_gives_no_spread():
    t = np.arange(2000) / 1000.0
    run = _run(2.0, np.ones_like(t), np.ones_like(t), t)
    report = RunReport(path='x', label='x', controller_type='pid', complete=True, duration_s=2.0,
                       settling_band=0.01, band_basis='step',
                       steps=[_step(0, 0.0, 4.0, 0.5, 0.0, 0.01), _step(1, 1.0, 3.7, 1.0, 0.1, 0.02)])
    row = graph_row('feedforward', run, report)
    assert row.mean_settling_s == pytest.approx(0.05) and math.isnan(row.settling_spread)


def test_rows_are_plain_data():
    row = LawRow('x', 'graph', 0, math.nan, math.inf, math.inf, 0.0, math.nan, math.nan)
    assert row.to_dict()['mean_settling_s'] is None
    assert '| x | graph | 0 | — | never | never | 0.0 | — | — | — | — |' in table_markdown([row])
