"""Analyse a run and report it: per-step metrics, Markdown tables, JSON.

:func:`analyze_run` finds the set-point steps of a closed-loop run and computes
:class:`~.metrics.StepMetrics` for each; for a run without set-point steps (the
open-loop ramp of §5.2) it compares the force with a model ``F(V)`` if one is given.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from deap_bag.run_info import in_namespace, recorded_namespace
from deap_common.machine_probe import covered_s
from deap_driver.hv_safety import HV_SAFETY_PARAMS, HvSafetySettings, limits_in_force

from .loader import RunData, Signal
from .metrics import NOISE_WINDOW_S, StepMetrics, largest_gap_window, step_metrics
from .open_loop import ForceModel, OpenLoopError, open_loop_error, ramp_samples
from .steps import Step, detect_steps

#: The forces a run can be analysed on: the load cell's (all a real bench has) or the simulator's truth.
FORCE_SOURCES = {
    'measured': 'measured force (/load_cell/wrench)',
    'true': 'true force at the load cell (/sim/actuator_state load_cell_force_n)',
}
#: What ``true`` is on a bag whose ``ActuatorState`` has no ``load_cell_force_n``.
FILM_FORCE_SOURCE = "film's force before the clamp mode (/sim/actuator_state force_n; an older bag)"

#: How the settling band is chosen (:mod:`.metrics`, :mod:`.noise`), for tables and reports.
BAND_RULE = ('settling band max({pct:g} % of the {basis}, 3 σ of the steady force before the step); '
             'a noisy force is low-passed with zero phase (10 Hz; 5 Hz for σ, band and settling) for every '
             'metric but the spectrum; '
             'oscillation only where a spectral peak stands clear of the noise floor; '
             'the ring\'s growth σ and ζ over the hold from 0.5 s after the rise (stable only on a hold '
             'of at least 20 s)')


def true_force(run: RunData) -> tuple[Signal, str] | None:
    """The simulator's true force at the load cell, and its description; None without one.

    ``/sim/actuator_state``'s ``load_cell_force_n`` (the film's force through the clamp mode,
    before noise: what the load cell senses), on the plant's step stamps (``stamp_s``, on the
    bag's time base: the 40 Hz ring sampled at 100 Hz keeps its shape, which the receive
    times' jitter would blur); a bag recorded before that field existed gives the film's
    ``force_n`` (:data:`FILM_FORCE_SOURCE`).
    """
    if not len(run.actuator):
        return None
    cols = run.actuator.columns
    name = 'load_cell_force_n' if 'load_cell_force_n' in cols else 'force_n' if 'force_n' in cols else None
    if name is None:
        return None
    t_s = run.actuator.t_s
    stamps = cols.get('stamp_s')
    if stamps is not None and len(stamps) == len(t_s) and np.all(np.isfinite(stamps)) \
            and np.all(np.diff(stamps) > 0):
        t_s = np.asarray(stamps, dtype=float)
    source = FORCE_SOURCES['true'] if name == 'load_cell_force_n' else FILM_FORCE_SOURCE
    return Signal(t_s, {'force_n': run.actuator[name]}), source


def force_signal(run: RunData, force: str) -> RunData:
    """The run with ``force`` (``measured`` or ``true``, :func:`true_force`) as its force signal.

    Raises:
        ValueError: an unknown choice, or ``true`` for a run without ``/sim/actuator_state`` forces.
    """
    if force not in FORCE_SOURCES:
        raise ValueError(f'force must be one of {sorted(FORCE_SOURCES)}, got {force!r}')
    if force == 'measured':
        return run
    truth = true_force(run)
    if truth is None:
        raise ValueError(f'{run.path} has no true force (/sim/actuator_state); analyse the measured force')
    return dataclasses.replace(run, force=truth[0])


@dataclass
class RunReport:
    """What :func:`analyze_run` found in one run."""

    path: str
    label: str
    controller_type: str | None
    complete: bool
    duration_s: float
    settling_band: float
    band_basis: str
    steps: list[StepMetrics] = field(default_factory=list)
    open_loop: OpenLoopError | None = None
    skipped_steps: list[str] = field(default_factory=list)
    config: dict[str, Any] | None = None
    #: Which force the step metrics used (:data:`FORCE_SOURCES`).
    force_source: str = FORCE_SOURCES['measured']
    #: The HV driver's safety limits of the run (:func:`safety_limits_lines`).
    safety_limits: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN as null)."""
        return {
            'path': self.path,
            'label': self.label,
            'controller_type': self.controller_type,
            'complete': self.complete,
            'duration_s': self.duration_s,
            'settling_band': self.settling_band,
            'band_basis': self.band_basis,
            'steps': [s.to_dict() for s in self.steps],
            'summary': summarize(self.steps),
            'open_loop': self.open_loop.to_dict() if self.open_loop else None,
            'skipped_steps': self.skipped_steps,
            'config': self.config,
            'force_source': self.force_source,
            'safety_limits': self.safety_limits,
        }


def summarize(steps: Sequence[StepMetrics]) -> dict[str, Any]:
    """Means and worst cases over the steps (NaN-aware; None if no value)."""
    def agg(name: str, fn: Any) -> float | None:
        vals = np.array([getattr(s, name) for s in steps], dtype=float)
        vals = vals[np.isfinite(vals)]
        return float(fn(vals)) if len(vals) else None

    return {
        'steps': len(steps),
        'settled_steps': sum(1 for s in steps if s.settled),
        'mean_rise_time_s': agg('rise_time_s', np.mean),
        'max_overshoot_pct': agg('overshoot_pct', np.max),
        'mean_settling_time_s': agg('settling_time_s', np.mean),
        'max_abs_steady_state_error_n': agg('steady_state_error_n', lambda v: np.max(np.abs(v))),
        'total_iae_n_s': agg('iae_n_s', np.sum),
        'max_oscillation_amplitude_n': agg('oscillation_amplitude_n', np.max),
        'max_ring_growth_per_s': agg('ring_growth_per_s', np.max),
        'growing_steps': sum(1 for s in steps if s.stability == 'growing'),
        'sustained_steps': sum(1 for s in steps if s.stability == 'sustained'),
        'stable_steps': sum(1 for s in steps if s.stability == 'stable'),
    }


#: The node whose parameters hold the safety limits of a run.
HV_NODE = '/hv_amplifier'
_SAFETY_NAMES = frozenset(spec.name for spec in HV_SAFETY_PARAMS)


def safety_limits_lines(config: Mapping[str, Any] | None,
                        updates: Sequence[tuple[float, Mapping[str, Any]]] = ()) -> list[str]:
    """The HV driver's safety limits a run had, from its recorded configuration: those in
    force at the start, then each change of one, at its time from the start [s]; the HV
    driver is the one of the namespace the recorder ran in."""
    hv_node = in_namespace(HV_NODE, recorded_namespace(config))
    nodes = (config or {}).get('nodes')
    values = nodes.get(hv_node) if isinstance(nodes, Mapping) else None
    if not isinstance(values, Mapping):
        return [f'HV limits: not recorded (no parameters of {hv_node} in the bag)']
    try:
        start = HvSafetySettings(**{k: v for k, v in values.items() if k in _SAFETY_NAMES})
        lines = [f'HV limits at the start: {limits_in_force(start)}']
    except (TypeError, ValueError) as exc:
        lines = [f'HV limits at the start: not valid settings ({exc})']
    for t_s, changes in updates:
        changed_nodes = changes.get('nodes') if isinstance(changes, Mapping) else None
        hv = changed_nodes.get(hv_node) if isinstance(changed_nodes, Mapping) else None
        safety = {k: v for k, v in (hv or {}).items() if k in _SAFETY_NAMES}
        if safety:
            lines.append(f'HV limits changed at {t_s:.2f} s: '
                         + ', '.join(f'{k} = {v:g}' if isinstance(v, (int, float)) else f'{k} = {v}'
                                     for k, v in safety.items()))
    return lines


def _window(t_s: np.ndarray, t_from_s: float, t_to_s: float) -> slice:
    """The samples of sorted ``t_s`` in [t_from_s, t_to_s)."""
    return slice(int(np.searchsorted(t_s, t_from_s, side='left')), int(np.searchsorted(t_s, t_to_s, side='left')))


def with_loop_gap(metrics: StepMetrics, step: Step, loop_t_s: np.ndarray, loop_stamps_s: np.ndarray,
                  start_ns: int, machine_pauses: Sequence[tuple[float, float]] | None) -> StepMetrics:
    """``metrics`` with the step's largest gap between the controller's states
    (``max_loop_gap_s``) and how much of it lay in the machine's pauses (``machine_pause_s``)."""
    opens_s, gap_s = largest_gap_window(loop_t_s, loop_stamps_s, step.t_start_s, step.t_end_s)
    metrics = dataclasses.replace(metrics, max_loop_gap_s=gap_s)
    if machine_pauses is not None and math.isfinite(gap_s):
        at_s = start_ns * 1e-9 + opens_s
        metrics = dataclasses.replace(metrics, machine_pause_s=covered_s((at_s, at_s + gap_s), machine_pauses))
    return metrics


def analyze_run(
    run: RunData,
    *,
    settling_band: float = 0.01,
    band_basis: str = 'step',
    min_step_n: float = 1e-3,
    min_hold_s: float = 0.05,
    model: ForceModel | None = None,
    force: str = 'measured',
    machine_pauses: Sequence[tuple[float, float]] | None = None,
) -> RunReport:
    """Per-step metrics of a closed-loop run; the model error of an open-loop one.

    Args:
        run: From :func:`~.loader.load_run`.
        settling_band: Settling band as a fraction (default 1 %).
        band_basis: ``step`` or ``setpoint`` (see :mod:`.metrics`).
        min_step_n: Smallest set-point change that counts as a step [N].
        min_hold_s: Shortest hold of a new set point that counts [s].
        model: ``F(V)`` for the open-loop comparison (used when the run has no steps).
        force: ``measured`` (``/load_cell/wrench``) or ``true`` (``/sim/actuator_state``)
            for the step metrics (:func:`force_signal`).
        machine_pauses: the pauses of the whole machine during the run, as (from, to) in
            system time [s] (:attr:`deap_common.machine_probe.ProbeResult.pauses`): each
            step's ``machine_pause_s`` is how much of its largest loop gap lay in them.
    """
    source = FORCE_SOURCES['measured'] if force == 'measured' else None
    if force == 'true' and (truth := true_force(run)) is not None:
        source = truth[1]
    run = force_signal(run, force)
    report = RunReport(
        path=str(run.path), label=run.label, controller_type=run.controller_type,
        complete=run.complete, duration_s=run.duration_s, settling_band=settling_band,
        band_basis=band_basis, config=run.config, force_source=source or FORCE_SOURCES[force],
        safety_limits=safety_limits_lines(run.config, run.config_updates),
    )
    steps = []
    if len(run.setpoint) >= 2:
        steps = detect_steps(
            run.setpoint.t_s, run.setpoint['setpoint_n'], min_step_n=min_step_n,
            min_hold_s=min_hold_s, t_end_s=max(run.duration_s, float(run.setpoint.t_s[-1])),
        )
    loop = run.controller if len(run.controller) and 'stamp_s' in run.controller.columns else None
    force_n = run.force['force_n'] if len(run.force) else np.empty(0)
    for k, step in enumerate(steps):
        # each step's samples alone (the force is sorted in time): linear in the run's length
        sel = _window(run.force.t_s, step.t_start_s - NOISE_WINDOW_S, step.t_end_s)
        try:
            metrics = step_metrics(
                run.force.t_s[sel], force_n[sel], step,
                settling_band=settling_band, band_basis=band_basis,
                previous_start_s=steps[k - 1].t_start_s if k else None,
            )
        except ValueError as exc:
            report.skipped_steps.append(str(exc))
            continue
        if loop is not None:
            sel = _window(loop.t_s, step.t_start_s, step.t_end_s)
            metrics = with_loop_gap(metrics, step, loop.t_s[sel], loop['stamp_s'][sel], run.start_ns,
                                    machine_pauses)
        report.steps.append(metrics)
    if not steps and model is not None and len(run.force) and len(run.hv_voltage):
        v, f = ramp_samples(run)
        report.open_loop = open_loop_error(v, f, model)
    return report


def _fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and (math.isnan(value) or math.isinf(value))):
        return '—'
    return f'{value * scale:.{digits}g}'


_COLUMNS = (
    ('rise [s]', 'rise_time_s', 1.0),
    ('overshoot [%]', 'overshoot_pct', 1.0),
    ('settling [s]', 'settling_time_s', 1.0),
    ('ss error [mN]', 'steady_state_error_n', 1e3),
    ('IAE [N·s]', 'iae_n_s', 1.0),
    ('osc. amp. [mN]', 'oscillation_amplitude_n', 1e3),
    ('osc. freq. [Hz]', 'oscillation_frequency_hz', 1.0),
    ('spectral peak [Hz]', 'spectral_peak_hz', 1.0),
    ('peak amp. [mN]', 'spectral_peak_amplitude_n', 1e3),
    ('ring σ [1/s]', 'ring_growth_per_s', 1.0),
    ('ring ζ', 'ring_damping_ratio', 1.0),
    ('ring amp. [mN]', 'ring_amplitude_n', 1e3),
    ('hold [s]', 'hold_s', 1.0),
    ('stability', 'stability', None),
    ('max loop gap [ms]', 'max_loop_gap_s', 1e3),
    ('of it, machine paused [ms]', 'machine_pause_s', 1e3),
)


def _row(step: StepMetrics, run_label: str | None = None) -> list[str]:
    cells = [str(step.index), f'{step.t_start_s:.2f}', f'{step.from_n:.3f} → {step.to_n:.3f}']
    if run_label is not None:
        cells.append(run_label)
    cells += [str(getattr(step, attr)) if scale is None else _fmt(getattr(step, attr), scale)
              for _, attr, scale in _COLUMNS]
    return cells


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines)


def steps_table_markdown(report: RunReport) -> str:
    """One row per step of one run (Markdown)."""
    header = ['step', 't [s]', 'set point [N]'] + [c for c, _, _ in _COLUMNS]
    band = BAND_RULE.format(pct=report.settling_band * 100, basis=report.band_basis)
    title = f'**{report.label}**: {len(report.steps)} steps on the {report.force_source}; {band}'
    if report.safety_limits:
        title += '\n\n' + '\n'.join(f'- {line}' for line in report.safety_limits)
    if not report.steps:
        return title + '\n\n(no set-point steps found)'
    return title + '\n\n' + _table(header, [_row(s) for s in report.steps])


def comparison_table_markdown(a: RunReport, b: RunReport) -> str:
    """Both runs in one table, steps paired by order, one row per step and run (Markdown)."""
    header = ['step', 't [s]', 'set point [N]', 'run'] + [c for c, _, _ in _COLUMNS]
    rows: list[list[str]] = []
    for i in range(max(len(a.steps), len(b.steps))):
        for rep in (a, b):
            if i < len(rep.steps):
                rows.append(_row(rep.steps[i], rep.label))
            else:
                rows.append([str(i), '—', '—', rep.label] + ['—'] * len(_COLUMNS))
    summary = []
    for rep in (a, b):
        s = summarize(rep.steps)
        summary.append(
            f'- {rep.label}: {s["steps"]} steps, {s["settled_steps"]} settled; '
            f'max overshoot {_fmt(s["max_overshoot_pct"])} %, '
            f'mean settling {_fmt(s["mean_settling_time_s"])} s, '
            f'total IAE {_fmt(s["total_iae_n_s"])} N·s, '
            f'max oscillation {_fmt(s["max_oscillation_amplitude_n"], 1e3)} mN; '
            f'ring growing in {s["growing_steps"]}, sustained in {s["sustained_steps"]}, '
            f'stable (held ≥ 20 s) in {s["stable_steps"]} steps'
        )
    sources = sorted({a.force_source, b.force_source})
    summary.append(f'- force used: {" / ".join(sources)}; '
                   + BAND_RULE.format(pct=a.settling_band * 100, basis=a.band_basis))
    return _table(header, rows) + '\n\n' + '\n'.join(summary)


def open_loop_markdown(report: RunReport) -> str:
    """The open-loop model error as a short Markdown table."""
    ol = report.open_loop
    if ol is None:
        return f'**{report.label}**: no open-loop comparison (no model given or no ramp data)'
    rows = [
        ['samples', str(ol.samples)],
        ['RMS error [mN] (paper: 10.5)', _fmt(ol.rmse_n, 1e3)],
        ['max abs error [mN] (paper: 26.7)', _fmt(ol.max_abs_error_n, 1e3)],
        ['max abs error / force [%] (paper: ≈ 1)', _fmt(ol.max_abs_error_rel, 100)],
        ['at voltage [kV] (paper: ≈ 7)', _fmt(ol.voltage_at_max_error_v, 1e-3)],
        ['mean error (bias) [mN]', _fmt(ol.mean_error_n, 1e3)],
    ]
    return f'**{report.label}**: open-loop model error\n\n' + _table(['quantity', 'value'], rows)
