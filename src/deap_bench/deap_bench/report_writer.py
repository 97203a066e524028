"""The demo's report: figures, the paper-versus-ours table and per-step tables, as Markdown.

:func:`write_report` reads the demo's bags (``deap_analysis``), computes

* the open-loop error of the force model against the measured force over the
  voltage ramp (Sec. 5.2, Fig. 7; the model is the static force of
  ``deap_model``, Eqs. 1-9 with the Ogden pre-stress, tabulated on a fine
  voltage grid), and the breakdown voltage;
* the step metrics of the PID and the nonlinear staircase (Sec. 5.3,
  Figs. 8-11), and of any other law the demo ran on the same staircase
  (``feedforward``, ``creep_compensated``). On the simulated bench they are computed on the plant's true
  force at the load cell (``/sim/actuator_state`` ``load_cell_force_n``, 100 Hz) when the bag has it, as
  ``analyze BAG --force true`` does, else on the measured force; the band is
  max(1 % of the step, 3 σ of the steady force before the step)
  (``deap_analysis.metrics``);
* with ``pid_hold_s``, the PID's staircase levels each held that long (≥ 20 s) offline, and
  whether the load cell's ring grows at each (:func:`deap_analysis.loop_report.pid_hold_steps`):
  the basis of the row "lowest set point without oscillation";
* the Ogden fit of the simulated stretch test (Sec. 5.1, Figs. 5-6);
* the laws side by side, offline and on the graph, in one table
  (:mod:`deap_analysis.law_table`).

Each run is shown and analysed from ``LEAD_S`` before its profile started to
``LEAD_S`` after its end (the film's preparation is left out) when the run's
record says when that was. The report is ``README.md`` (the table of
:mod:`deap_analysis.paper_comparison`, the figures, the per-step tables, how each
number was obtained), ``metrics.json`` and ``figures/*.png`` in the report
folder. No ROS is needed: it runs on bags.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deap_analysis import OpenLoopError, RunData, RunReport, Signal, analyze_run, law_table, load_run, open_loop_error
from deap_analysis.loop_report import (
    GRAPH_DELAY_SAMPLES,
    closed_loop_model_section,
    hold_stability_markdown,
    identified_open_loop,
    pid_hold_steps,
)
from deap_analysis.open_loop import ramp_samples
from deap_analysis.paper_comparison import Row, comparison_rows, consistency, rows_markdown
from deap_analysis.plots import figure_comparison, figure_force_vs_voltage, figure_run, save_png
from deap_analysis.report import comparison_table_markdown, open_loop_markdown, steps_table_markdown, true_force
from deap_analysis.stretch_fit import StretchFit, figure_stretch_fit
from deap_bench.profiles import Profile
from deap_model import DEFAULT_PARAMETERS, Parameters, prestretched_film, static_force_n
from deap_sim.closed_loop import Staircase

#: Report titles of the laws' runs (other laws go by their name).
CLOSED_LOOP_LABELS = {'pid': 'standard PID', 'nonlinear': 'nonlinear'}
#: Voltages at which the static force model is tabulated for the open-loop comparison.
MODEL_GRID_POINTS = 4000
#: A run is shown and analysed from this long before its profile started to this long after its end [s].
LEAD_S = 1.0


@dataclass
class RunRecord:
    """One recorded run of the demo."""

    name: str  #: ``open_loop``, or the law: ``pid``, ``nonlinear``, ``feedforward`` ...
    bag: Path
    profile: Profile | None = None
    exit_code: int | None = None  #: of the experiment node
    note: str = ''  #: how it ended, e.g. the breakdown line of the experiment node
    duration_s: float = math.nan  #: wall time of the run
    #: when the experiment's profile started (system clock, the bag's clock) [s since the epoch];
    #: the report shows the run from ``LEAD_S`` before it to ``LEAD_S`` after the profile's end
    #: (the film's preparation and what follows are left out)
    t_start_unix_s: float = math.nan
    #: how often the run was tried again after a spurious (not breakdown) HV fault
    retries: int = 0


@dataclass
class ReportInputs:
    """Everything the report is written from."""

    open_loop: RunRecord | None = None
    pid: RunRecord | None = None
    nonlinear: RunRecord | None = None
    #: further laws on the same staircase, by law name (``feedforward``, ``creep_compensated``)
    laws: Mapping[str, RunRecord] = field(default_factory=dict)
    #: the staircase of the offline law comparison (the runs' own); None = no offline comparison
    offline_staircase: Staircase | None = None
    #: how long the offline runs hold the last level [s]
    offline_hold_s: float | None = None
    stretch: StretchFit | None = None
    meta: Mapping[str, str] = field(default_factory=dict)  #: shown as a list at the top
    phases: Sequence[tuple[str, float]] = ()  #: (phase, wall time [s])
    params: Parameters = DEFAULT_PARAMETERS  #: model parameters of the simulated plant
    #: the pauses of the whole machine during the runs (system time [s]), from
    #: :mod:`deap_common.machine_probe`; None = not probed
    machine_pauses: Sequence[tuple[float, float]] | None = None
    #: hold each level of the PID's staircase this long offline (≥ 20 s) to judge its
    #: stability (:func:`deap_analysis.loop_report.pid_hold_steps`) [s]; None = not done
    pid_hold_s: float | None = None


@dataclass
class Report:
    """What :func:`write_report` wrote."""

    path: Path
    rows: list[Row]
    figures: list[Path]
    metrics: dict[str, Any]


def static_force_model(params: Parameters = DEFAULT_PARAMETERS,
                       points: int = MODEL_GRID_POINTS) -> Callable[[Any], Any]:
    """F(V): the static force of ``deap_model`` (Eqs. 1-9) tabulated from 0 V to just below pull-in.

    Linear interpolation between the grid points is far finer than the load
    cell's resolution; voltages outside the grid get its end values.
    """
    v_max = min(prestretched_film(params).pull_in_voltage_v * 0.999, params.amplifier_max_output_v)
    grid = np.linspace(0.0, v_max, points)
    force = np.array([static_force_n(float(v), params) for v in grid])

    def model(voltage_v: Any) -> Any:
        return np.interp(np.asarray(voltage_v, dtype=float), grid, force)
    return model


@dataclass
class OpenLoopAnalysis:
    """The ramp's samples up to breakdown and the model's error on them."""

    voltage_v: np.ndarray
    force_n: np.ndarray
    error: OpenLoopError
    breakdown_v: float  #: the highest monitored voltage before the breakdown [V]
    model: Callable[[Any], Any]


def analyze_open_loop(run: RunData, params: Parameters = DEFAULT_PARAMETERS) -> OpenLoopAnalysis:
    """Model against measurement over the ramp (Sec. 5.2) of an open-loop run.

    Raises:
        ValueError: the run has no force or no HV monitor samples.
    """
    v, f = ramp_samples(run, until_breakdown=True)
    model = static_force_model(params)
    return OpenLoopAnalysis(voltage_v=v, force_n=f, error=open_loop_error(v, f, model),
                            breakdown_v=float(np.nanmax(v)), model=model)


def breakdown_time_s(run: RunData) -> float | None:
    """When ``/sim/actuator_state`` first reports a broken film [s from the start], or None."""
    flags = run.actuator.columns.get('breakdown')
    if flags is None or not len(flags) or not np.any(flags):
        return None
    return float(run.actuator.t_s[int(np.argmax(np.asarray(flags, dtype=bool)))])


def truncated(run: RunData, t_end_s: float) -> RunData:
    """The run with every signal cut to the samples before ``t_end_s``."""
    return window(run, -math.inf, t_end_s, shift=False)


def window(run: RunData, t_from_s: float, t_to_s: float = math.inf, *, shift: bool = True) -> RunData:
    """The samples in ``[t_from_s, t_to_s)`` of every signal; with ``shift`` the time axis
    starts at ``t_from_s`` (so 0 is, say, the start of the experiment's profile)."""
    offset = t_from_s if shift and math.isfinite(t_from_s) else 0.0

    def cut(signal: Signal) -> Signal:
        keep = (signal.t_s >= t_from_s) & (signal.t_s < t_to_s)
        columns = {k: v[keep] for k, v in signal.columns.items()}
        if offset and 'stamp_s' in columns:
            columns['stamp_s'] = columns['stamp_s'] - offset
        return Signal(signal.t_s[keep] - offset, columns)
    return dataclasses.replace(
        run, start_ns=run.start_ns + int(round(offset * 1e9)), setpoint=cut(run.setpoint), force=cut(run.force),
        command=cut(run.command), hv_voltage=cut(run.hv_voltage), controller=cut(run.controller),
        actuator=cut(run.actuator))


def with_true_force(run: RunData) -> tuple[RunData, str]:
    """The run with its force replaced by the plant's true force when it has one; and which it is."""
    truth = true_force(run)
    if truth is not None:
        return dataclasses.replace(run, force=truth[0]), truth[1]
    return run, 'measured force (/load_cell/wrench)'


def analyze_closed_loop(run: RunData, label: str, machine_pauses: Sequence[tuple[float, float]] | None = None
                        ) -> tuple[RunReport, str, float | None]:
    """Per-step metrics (the noise-aware band of ``deap_analysis.metrics``) of a staircase run.

    On the true force where the run has one, as ``analyze BAG --force true`` computes
    them (same function, same numbers), else on the measured force. Returns the report,
    which force it used, and the breakdown time if the film broke down: the data stop
    there (the step under way ends at the breakdown).
    """
    t_bd = breakdown_time_s(run)
    source = run if t_bd is None else truncated(run, t_bd)
    force = 'true' if true_force(source) is not None else 'measured'
    report = analyze_run(source, force=force, machine_pauses=machine_pauses)
    report.label = label
    return report, report.force_source, t_bd


def _rel(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (np.floating, np.integer)):
        return _jsonable(obj.item())
    return obj


def _load(record: RunRecord | None, problems: list[str]) -> RunData | None:
    """The record's bag, from ``LEAD_S`` before its profile started (when that is known)."""
    if record is None:
        return None
    try:
        run = load_run(record.bag)
    except Exception as exc:  # a missing or unreadable bag is reported, not fatal
        problems.append(f'{record.name}: cannot read {record.bag}: {exc}')
        return None
    if not run.complete:
        problems.append(f'{record.name}: the bag {record.bag} was not closed cleanly (read up to its last chunk)')
    if math.isfinite(record.t_start_unix_s):
        t_start_s = record.t_start_unix_s - run.start_ns * 1e-9
        t_end_s = t_start_s + record.profile.duration_s + LEAD_S if record.profile is not None else math.inf
        run = window(run, max(t_start_s - LEAD_S, 0.0), t_end_s)
    return run


@dataclass
class _ReportDraft:
    """The report being written: its folder, its inputs, and what its sections have found so far
    (in the order they are written: the figures, ``metrics.json`` and the README follow it)."""

    out: Path
    figures_dir: Path
    inputs: ReportInputs
    metrics: dict[str, Any]
    problems: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    sections: list[str] = field(default_factory=list)
    #: the staircase runs read, by law: (the run, its per-step report)
    closed: dict[str, tuple[RunData, RunReport]] = field(default_factory=dict)
    broke_down: set[str] = field(default_factory=set)  #: the laws whose film broke down
    force_used: str = ''  #: which force the step metrics were computed on

    def ogden_section(self) -> float | None:
        """Sec. 5.1: the Ogden fit of the stretch test; its max relative error, None without one."""
        inputs, out, figures_dir = self.inputs, self.out, self.figures_dir
        figures, metrics, sections = self.figures, self.metrics, self.sections
        ogden_error = None
        if inputs.stretch is not None:
            s = inputs.stretch
            ogden_error = s.max_relative_error
            path = save_png(figure_stretch_fit(s), figures_dir / 'ogden_fit.png')
            figures.append(path)
            m = s.fit.model
            metrics['ogden'] = {'max_relative_error': s.max_relative_error, 'rms_error_pa': s.fit.rms_error_pa,
                                'points': len(s.stretch), 'mu1_pa': m.mu1_pa, 'alpha1': m.alpha1,
                                'mu2_pa': m.mu2_pa, 'alpha2': m.alpha2}
            sections.append('\n'.join([
                '## Sec. 5.1: Ogden fit of a simulated stretch test (Figs. 5-6)', '',
                'An unstretched sample (20 mm × 10 mm × 0.5 mm) is stretched 1 mm every 3 minutes until it '
                'ruptures (`deap_model.simulate_stretch_test`: viscoelastic accommodation after each '
                'increment, load-cell noise and quantisation). Eq. 20 is fitted by least squares '
                f'(`deap_model.fit_ogden`) to the {len(s.stretch)} nearly relaxed points at the end of the '
                'dwells. Max error = max |σ_fit − σ| / σ over the points above 5 % of the largest stress.', '',
                f'Fitted: μ₁ = {m.mu1_pa:.4g} Pa, α₁ = {m.alpha1:.4g}, μ₂ = {m.mu2_pa:.4g} Pa, '
                f'α₂ = {m.alpha2:.4g}; max error {s.max_relative_error:.2%}, RMS {s.fit.rms_error_pa:.3g} Pa.', '',
                f'![Ogden fit]({_rel(path, out)})']))
        return ogden_error

    def open_loop_section(self) -> tuple[OpenLoopError | None, float | None]:
        """Sec. 5.2: the open-loop ramp; the model's error and the breakdown voltage, None where not measured."""
        inputs, out, figures_dir = self.inputs, self.out, self.figures_dir
        problems, figures, metrics, sections = self.problems, self.figures, self.metrics, self.sections
        open_err = None
        breakdown_v = None
        run = _load(inputs.open_loop, problems)
        if run is not None and inputs.open_loop is not None:
            rec = inputs.open_loop
            lines = ['## Sec. 5.2: open-loop voltage ramp to breakdown (Fig. 7)', '']
            if rec.profile is not None:
                lines += [f'Profile: {rec.profile.summary()}.', '']
            if rec.note:
                lines += [f'Ended: {rec.note}.', '']
            try:
                ol = analyze_open_loop(run, inputs.params)
            except ValueError as exc:
                problems.append(f'open_loop: {exc}')
            else:
                open_err, breakdown_v = ol.error, ol.breakdown_v
                metrics['open_loop'] = {**ol.error.to_dict(), 'breakdown_v': ol.breakdown_v,
                                        'bag': str(rec.bag), 'retries': rec.retries}
                p_time = save_png(figure_run(run, 'Open loop: force and voltage against time'),
                                  figures_dir / 'open_loop_time.png')
                p_fv = save_png(figure_force_vs_voltage(ol.voltage_v, ol.force_n, ol.model,
                                                        'Open loop: force against voltage, measured and model'),
                                figures_dir / 'open_loop_force_vs_voltage.png')
                figures += [p_time, p_fv]
                ol_report = RunReport(path=str(rec.bag), label='open loop', controller_type=None,
                                      complete=run.complete, duration_s=run.duration_s, settling_band=0.01,
                                      band_basis='step', open_loop=ol.error)
                lines += [
                    'The measured force (`/load_cell/wrench`, 1 kHz) against the model F(V) = F_mech − F_es(V, z(V)) '
                    '(Eqs. 1-9 with the Ogden pre-stress, no viscoelasticity) at the monitored high voltage '
                    '(`/hv_amplifier/voltage`, interpolated onto the force samples), from the start of the '
                    'recording to the highest voltage before the breakdown.', '',
                    open_loop_markdown(ol_report), '']
                id_lines, metrics['open_loop']['identified'] = identified_open_loop(run, inputs.params)
                lines += [*id_lines, '',
                    f'![force and voltage against time]({_rel(p_time, out)})', '',
                    f'![force against voltage]({_rel(p_fv, out)})']
            sections.append('\n'.join(lines))
        return open_err, breakdown_v

    def closed_loop_sections(self, runs: Mapping[str, RunRecord | None]) -> None:
        """Sec. 5.3: one section per staircase run, under a header that says how they are measured."""
        inputs, closed, sections = self.inputs, self.closed, self.sections
        for key, rec in runs.items():
            self.closed_loop_run(key, rec)
        force_used = self.force_used
        if closed:
            header = ['## Sec. 5.3: the staircase with the standard PID and with the nonlinear controller '
                      '(Figs. 8-11)', '',
                      'The same set-point staircase, first with the standard PID (Eqs. 10-11), then with the '
                      'nonlinear controller (Eqs. 16-19), switched on the running controller with a parameter '
                      'set (`controller_type:=nonlinear`), each on a new film'
                      + (f'; then, the same way, {", ".join(f"`{k}`" for k in inputs.laws)}'
                         if inputs.laws else '') + '. Step metrics on the '
                      f'{force_used}, definitions in `deap_analysis.metrics`: rise 10-90 %, overshoot '
                      'past the new set point, settling into the band max(1 % of the step size, 3 σ of the steady '
                      'force before the step) for the rest of the step, steady-state error over the last 10 % of the '
                      'step, '
                      'oscillation only where the force crosses that band three times and its spectrum has a peak '
                      'clear of the noise floor (frequency from that peak); '
                      '`ros2 run deap_analysis analyze BAG --force '
                      'true` gives the same numbers, `--force measured` those of the load cell; '
                      '"max loop gap" is the largest interval between the load-cell stamps the controller '
                      'computed on during the step (1 ms when the 1 kHz loop kept up): a step with a gap of '
                      'tens of ms was disturbed by the machine running the graph, not by the law; '
                      '"of it, machine paused" is how much of that gap every CPU of the machine was stopped '
                      'at once (`deap_common.machine_probe`, "machine probe" above; — where not probed), '
                      'when nothing could run, the loop included.']
            at = next(i for i, s in enumerate(sections) if s.startswith('### '))
            sections.insert(at, '\n'.join(header))

    def closed_loop_run(self, key: str, rec: RunRecord | None) -> None:
        """The section of one staircase run (nothing if its bag cannot be read)."""
        inputs, out, figures_dir = self.inputs, self.out, self.figures_dir
        problems, figures, metrics, sections = self.problems, self.figures, self.metrics, self.sections
        closed, broke_down = self.closed, self.broke_down
        label = CLOSED_LOOP_LABELS.get(key, key)
        run = _load(rec, problems)
        if run is None:
            return
        report, force_used, t_bd = analyze_closed_loop(run, label, inputs.machine_pauses)
        closed[key] = (run, report)
        if t_bd is not None:
            broke_down.add(key)
        if t_bd is None:  # after a breakdown a step cut short is expected, and said below
            problems += [f'{key}: skipped a step: {msg}' for msg in report.skipped_steps]
        path = save_png(figure_run(run, f'{label}: force, set point and voltage against time'),
                        figures_dir / f'{key}.png')
        figures.append(path)
        metrics[key] = {'bag': str(rec.bag), 'exit_code': rec.exit_code, 'note': rec.note, 'retries': rec.retries,
                        'force_used': force_used, 'breakdown_s': t_bd, 'steps': [s.to_dict() for s in report.steps],
                        'consistency': consistency(report.steps).to_dict()}
        lines = [f'### {label}', '']
        if rec.profile is not None:
            lines += [f'Profile: {rec.profile.summary()}.', '']
        if rec.note:
            lines += [f'Ended: {rec.note}.', '']
        if t_bd is not None:
            sp = run.setpoint['setpoint_n'][run.setpoint.t_s < t_bd]
            lines += [f'**The film broke down** at t = {t_bd:.2f} s'
                      + (f' (set point {sp[-1]:.3f} N)' if len(sp) else '')
                      + '; the metrics stop there.', '']
            lines += [f'- skipped: {msg}' for msg in report.skipped_steps] + ([''] if report.skipped_steps else [])
        lines += [steps_table_markdown(report), '', f'![{label}]({_rel(path, out)})']
        closed[key] = (run, report)
        sections.append('\n'.join(lines))
        self.force_used = force_used

    def law_table_section(self, runs: Mapping[str, RunRecord | None]) -> None:
        """The laws side by side, offline (when the inputs ask for it) and on the graph."""
        inputs, closed, broke_down = self.inputs, self.closed, self.broke_down
        metrics, sections = self.metrics, self.sections
        law_rows: list[law_table.LawRow] = []
        offline_names = [k for k in runs if k in closed]
        if inputs.offline_staircase is not None and offline_names:
            from deap_analysis.law_comparison import compare_laws
            law_rows += [law_table.offline_row(f) for f in
                         compare_laws(offline_names, params=inputs.params, seed=0, profile=inputs.offline_staircase,
                                      hold_s=inputs.offline_hold_s)]
        law_rows += [law_table.graph_row(key, run, report, broke_down=key in broke_down)
                     for key, (run, report) in closed.items()]
        law_rows.sort(key=lambda r: (list(runs).index(r.law) if r.law in runs else len(runs), r.source != 'offline'))
        if law_rows:
            metrics['laws'] = [r.to_dict() for r in law_rows]
            sections.append('\n'.join([
                '### The control laws side by side, offline and on the graph', '',
                'Each law with its default parameters (`config/force_controller.yaml`) on the same staircase. '
                '*offline*: `deap_analysis.law_comparison` (the film\'s force, 1 % band of the step, the last level '
                + (f'then held {inputs.offline_hold_s:g} s' if inputs.offline_hold_s is not None else 'not held')
                + ', plant parameters of this report, load-cell noise seed 0); *graph*: the run above on the '
                'ROS graph, read back from its bag (the metrics of the step tables). Command and integral '
                'drift: RMS about the mean over the last 60 % of each level, averaged over the levels '
                '(`deap_analysis.law_table`).', '',
                law_table.table_markdown(law_rows)]))

    def pid_vs_nonlinear_section(self) -> None:
        """The PID's and the nonlinear law's steps side by side, when both ran."""
        out, figures_dir, closed = self.out, self.figures_dir, self.closed
        figures, sections = self.figures, self.sections
        if 'pid' in closed and 'nonlinear' in closed:
            path = save_png(figure_comparison(closed['pid'][0], closed['nonlinear'][0],
                                              ['standard PID', 'nonlinear']),
                            figures_dir / 'pid_vs_nonlinear.png')
            figures.append(path)
            sections.append('\n'.join([
                '### Standard PID against nonlinear, step by step', '',
                comparison_table_markdown(closed['pid'][1], closed['nonlinear'][1]), '',
                f'![PID against nonlinear]({_rel(path, out)})']))

    def pid_loop_model_section(self) -> None:
        """The PID's closed-loop model (poles against the levels), when the PID ran."""
        inputs, out, figures_dir, closed = self.inputs, self.out, self.figures_dir, self.closed
        figures, metrics, sections = self.figures, self.metrics, self.sections
        if 'pid' in closed:
            pid_run, pid_report = closed['pid']
            levels = sorted({round(float(f), 6) for f in pid_run.setpoint['setpoint_n']}, reverse=True)
            poles_png = figures_dir / 'pid_poles.png'
            text, metrics['pid_loop_model'] = closed_loop_model_section(inputs.params, pid_report.steps, levels,
                                                                        poles_png, _rel(poles_png, out))
            figures.append(poles_png)
            sections.append(text)

    def pid_hold_section(self) -> tuple[list | None, str]:
        """The PID's levels held offline: the steps (None if not asked for) and how they were obtained."""
        inputs, closed, metrics, sections = self.inputs, self.closed, self.metrics, self.sections
        hold_steps = None
        hold_basis = ''
        if 'pid' in closed and inputs.pid_hold_s is not None:
            # the profile's levels (a run cut short by a fault or breakdown did not reach them all)
            profile = inputs.pid.profile if inputs.pid is not None else None
            levels = list(profile.levels) if profile is not None and profile.type == 'staircase' else \
                [float(f) for f in dict.fromkeys(closed['pid'][0].setpoint['setpoint_n'])]
            hold_steps = pid_hold_steps(inputs.params, levels, hold_s=inputs.pid_hold_s)
            check = pid_hold_steps(inputs.params, levels, hold_s=inputs.pid_hold_s,
                                   delay_samples=GRAPH_DELAY_SAMPLES + 1)
            hold_basis = (f'each level of this staircase held {inputs.pid_hold_s:g} s in the offline closed loop '
                          f'(deap_sim.closed_loop, {GRAPH_DELAY_SAMPLES} samples of delay as on the graph)')
            metrics['pid_hold'] = {'hold_s': inputs.pid_hold_s, 'delay_samples': GRAPH_DELAY_SAMPLES,
                                   'steps': [s.to_dict() for s in hold_steps],
                                   'one_sample_more': [s.to_dict() for s in check]}
            sections.append('\n'.join([
                '### The standard PID held at each level: does its ring grow?', '',
                f'The steps of the runs above are too short to tell a ring that grows ×e in 10 s from a steady one. '
                f'So the PID\'s staircase is run again offline (`deap_sim.closed_loop.simulate`, the plant of this '
                f'report, the default PID, load-cell noise seed 0) with each level held {inputs.pid_hold_s:g} s, '
                'and its ring judged on the force the load cell senses (the film\'s force through the 40 Hz '
                'clamp mode): '
                'band-passed about its dominant spectral peak, its amplitude per 0.5 s fitted log-linearly against '
                'time (`deap_analysis.spectrum.ring_growth`) from 0.5 s after the rise, giving the growth rate σ '
                'and ζ = −σ/√(σ² + ω²). *growing*: σ more than 3 standard errors above 0; *sustained*: a ring larger '
                'than the band that does not decay, with the steady envelope of a limit cycle; *stable*: neither, '
                'on a hold of at least 20 s. The loop has no transport delay beyond the hold (the composed graph '
                'applies each command before the next physics step; with it the PID\'s ring grows at 3.4 N as on '
                'the graph); the last column is the verdict with one sample more, the offline default.', '',
                hold_stability_markdown(hold_steps, check, 'one sample more')]))
        return hold_steps, hold_basis

    def readme(self, rows: list[Row]) -> str:
        """The text of ``README.md``: the table of the paper's numbers and ours, the sections, the runs."""
        inputs, problems, sections = self.inputs, self.problems, self.sections
        doc = ['# deap-bench demo: the paper\'s experiments on the simulated bench', '']
        doc += [f'- {k}: {v}' for k, v in inputs.meta.items()]
        if inputs.phases:
            doc += ['', 'Phases (wall time): ' + '; '.join(f'{name} {t:.1f} s' for name, t in inputs.phases) + '.']
        doc += ['', '## The paper\'s numbers and ours', '', rows_markdown(rows) if rows else '(nothing measured)', '',
                'Definitions: the Sec. 5.2 "mean square error" in mN is compared as a root-mean-square error; '
                '"reached without oscillation" means settled (inside the settling band from some time until the '
                'next step) with the true force at the load cell crossing that band about the set point fewer than '
                'three times and its ring neither growing nor sustained (overshoot alone is reported apart, as the '
                'paper does); "without oscillation" on a hold means settled with a stable ring on a hold of at least '
                '20 s (the row judged on the offline holds, where given); the lowest such set point is the lowest of '
                'the descending staircase down to which every step qualifies; "settling time range" is the '
                'smallest and largest settling time over the steps. See `deap_analysis.paper_comparison`.']
        if problems:
            doc += ['', '**Problems:**', ''] + [f'- {p}' for p in problems]
        doc += [''] + ['\n\n'.join(sections)] + ['']
        bags = [r for r in (inputs.open_loop, inputs.pid, inputs.nonlinear, *inputs.laws.values()) if r is not None]
        if bags:
            doc += ['## Runs', '', 'Each run is a rosbag2 bag (MCAP) that `ros2 bag info`, Foxglove and '
                    'PlotJuggler open; analyse one again with `ros2 run deap_analysis analyze BAG` '
                    '(`--compare BAG2` for two).', '']
            doc += [f'- {r.name}: `{r.bag}`' + (f' (experiment exit code {r.exit_code})' if r.exit_code is not None
                                               else '') + f', {r.retries} retries' for r in bags]
            doc += ['']
        return '\n'.join(doc)


def write_report(out_dir: str | Path, inputs: ReportInputs) -> Report:
    """Write ``README.md``, ``metrics.json`` and ``figures/`` into ``out_dir``; return what was written."""
    out = Path(out_dir)
    figures_dir = out / 'figures'
    figures_dir.mkdir(parents=True, exist_ok=True)
    draft = _ReportDraft(out, figures_dir, inputs,
                         metrics={'meta': dict(inputs.meta), 'phases': [list(p) for p in inputs.phases]})
    ogden_error = draft.ogden_section()
    open_err, breakdown_v = draft.open_loop_section()
    runs = {'pid': inputs.pid, 'nonlinear': inputs.nonlinear, **inputs.laws}
    draft.closed_loop_sections(runs)
    draft.law_table_section(runs)
    draft.pid_vs_nonlinear_section()
    draft.pid_loop_model_section()
    hold_steps, hold_basis = draft.pid_hold_section()
    closed, metrics = draft.closed, draft.metrics
    rows = comparison_rows(
        ogden_max_error=ogden_error, open_loop=open_err, breakdown_v=breakdown_v,
        pid_steps=closed['pid'][1].steps if 'pid' in closed else None,
        nonlinear_steps=closed['nonlinear'][1].steps if 'nonlinear' in closed else None,
        pid_hold_steps=hold_steps, pid_hold_basis=hold_basis)
    metrics['table'] = [dataclasses.asdict(r) for r in rows]
    metrics['problems'] = draft.problems
    readme = out / 'README.md'
    readme.write_text(draft.readme(rows), encoding='utf-8')
    (out / 'metrics.json').write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False),
                                      encoding='utf-8')
    return Report(path=readme, rows=rows, figures=draft.figures, metrics=metrics)


__all__ = ['OpenLoopAnalysis', 'Report', 'ReportInputs', 'RunRecord', 'analyze_closed_loop',
           'analyze_open_loop', 'breakdown_time_s', 'static_force_model', 'truncated', 'window',
           'with_true_force', 'write_report']
