"""The control laws side by side, offline and on the graph, in one table.

Each row is one law on the staircase 4.3 → 2.5 N, either simulated offline
(:func:`deap_analysis.law_comparison.compare_laws`: the film's force, the 1 % band
of the 0.3 N step) or run on the ROS graph by the demo and read back from its
bag (:func:`deap_bench.report_writer.analyze_closed_loop`: the plant's true
force at 100 Hz, the noise-aware band of :mod:`deap_analysis.metrics`).
The columns:

* largest overshoot over the levels [% of the step];
* mean settling time over the levels [s], and the spread max/min of the
  settling times ("never" when a level does not settle);
* IAE summed over the levels [mN·s];
* the command's RMS drift about its mean over the last 60 % of each level,
  averaged over the levels [mV] (``LATE_FRACTION``), and the same for the
  law's integral term: where creep compensation pays (Figs. 10-11);
* offline only, the drift of the integral term over a one-minute hold of the
  last level [mV] (the ``creep_compensated`` target);
* on the graph only, the largest loop gap of the run [ms].

No ROS is needed: this works on :class:`~deap_analysis.RunData` and
:class:`~deap_analysis.law_comparison.LawFigures`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deap_analysis import RunData, RunReport
from deap_analysis.law_comparison import LATE_FRACTION, LawFigures


@dataclass(frozen=True)
class LawRow:
    """One law's summary on the staircase, offline or on the graph (module docstring)."""

    law: str
    source: str  #: ``offline`` or ``graph``
    levels: int
    max_overshoot_pct: float
    mean_settling_s: float
    settling_spread: float
    iae_mn_s: float
    command_rms_drift_mv: float
    i_term_rms_drift_mv: float
    hold_i_term_drift_mv: float = math.nan
    max_loop_gap_ms: float = math.nan
    broke_down: bool = False

    def to_dict(self) -> dict[str, object]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items()}


def _spread(times: Sequence[float]) -> float:
    """max/min of the settling times: inf if one never settles, NaN if one is 0 (a step
    whose band already held the force when it began: no ratio to take)."""
    if not times or not all(math.isfinite(t) for t in times):
        return math.inf
    return max(times) / min(times) if min(times) > 0 else math.nan


def _mean_finite(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def offline_row(figures: LawFigures) -> LawRow:
    """The summary of one law's offline figures."""
    done = [lv for lv in figures.levels if lv.completed]
    return LawRow(
        law=figures.name, source='offline', levels=len(done),
        max_overshoot_pct=max((lv.overshoot_pct for lv in done), default=math.nan),
        mean_settling_s=figures.mean_settling_time_s, settling_spread=figures.settling_spread,
        iae_mn_s=sum(lv.iae_n_s for lv in done) * 1e3,
        command_rms_drift_mv=_mean_finite([lv.command_rms_drift_v for lv in done]) * 1e3,
        i_term_rms_drift_mv=_mean_finite([lv.i_term_rms_drift_v for lv in done]) * 1e3,
        hold_i_term_drift_mv=figures.hold.i_term_drift_v * 1e3 if figures.hold else math.nan,
        broke_down=math.isfinite(figures.breakdown_time_s))


def _late_rms(t_s: np.ndarray, values: np.ndarray, t0_s: float, t1_s: float) -> float:
    """RMS of ``values`` about their mean over the last ``LATE_FRACTION`` of [t0, t1)."""
    keep = (t_s >= t0_s + (1.0 - LATE_FRACTION) * (t1_s - t0_s)) & (t_s < t1_s)
    if keep.sum() < 2:
        return math.nan
    late = values[keep]
    return float(np.sqrt(np.mean((late - np.mean(late)) ** 2)))


def graph_row(law: str, run: RunData, report: RunReport, *, broke_down: bool = False) -> LawRow:
    """The summary of one law's staircase recorded on the graph (``report`` from its bag)."""
    steps = report.steps
    ends = [s.t_start_s for s in steps[1:]] + [run.duration_s]
    cmd_t, cmd = run.command.t_s, run.command.columns.get('command_v', np.array([]))
    ctl_t = run.controller.t_s
    i_term = run.controller.columns.get('i_term_v', np.array([]))
    command_drift = [_late_rms(cmd_t, cmd, s.t_start_s, end) for s, end in zip(steps, ends)] if len(cmd) else []
    i_drift = [_late_rms(ctl_t, i_term, s.t_start_s, end) for s, end in zip(steps, ends)] if len(i_term) else []
    settling = [s.settling_time_s for s in steps]
    gaps = [s.max_loop_gap_s for s in steps if math.isfinite(s.max_loop_gap_s)]
    return LawRow(
        law=law, source='graph', levels=len(steps),
        max_overshoot_pct=max((s.overshoot_pct for s in steps), default=math.nan),
        mean_settling_s=float(np.mean(settling)) if settling and all(map(math.isfinite, settling)) else math.inf,
        settling_spread=_spread(settling),
        iae_mn_s=sum(s.iae_n_s for s in steps) * 1e3,
        command_rms_drift_mv=_mean_finite(command_drift) * 1e3,
        i_term_rms_drift_mv=_mean_finite(i_drift) * 1e3,
        max_loop_gap_ms=max(gaps) * 1e3 if gaps else math.nan, broke_down=broke_down)


def _num(value: float, fmt: str) -> str:
    if math.isnan(value):
        return '—'
    if math.isinf(value):
        return 'never'
    return format(value, fmt)


def table_markdown(rows: Sequence[LawRow]) -> str:
    """The rows as one Markdown table, in the order given."""
    out = ['| law | where | levels | max overshoot [%] | mean settling [s] | settling spread max/min | '
           'IAE [mN s] | command RMS drift [mV] | integral RMS drift [mV] | 60 s hold: integral drift [mV] | '
           'max loop gap [ms] |',
           '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        levels = f'{r.levels}' + (' (film broke down)' if r.broke_down else '')
        out.append(f'| {r.law} | {r.source} | {levels} | {_num(r.max_overshoot_pct, ".2f")} | '
                   f'{_num(r.mean_settling_s, ".3f")} | {_num(r.settling_spread, ".2f")} | '
                   f'{_num(r.iae_mn_s, ".1f")} | {_num(r.command_rms_drift_mv, ".2f")} | '
                   f'{_num(r.i_term_rms_drift_mv, ".2f")} | {_num(r.hold_i_term_drift_mv, "+.2f")} | '
                   f'{_num(r.max_loop_gap_ms, ".1f")} |')
    return '\n'.join(out) + '\n'


__all__ = ['LawRow', 'graph_row', 'offline_row', 'table_markdown']
