"""A run's step metrics in one pass over its bag, in memory for one step at a time.

:func:`analyze_bag` gives the :class:`~.report.RunReport` that
:func:`~.report.analyze_run` gives on :func:`~.loader.load_run`'s arrays, but it reads
the bag in batches of chunks (:meth:`deap_bag.reader.BagReader.column_batches`, only the
fields the metrics need) and keeps the force and the controller's stamps of the step in
hand alone: the set point's changes show where each step ends, and a step whose end is
settled (the next level held ``min_hold_s``) is measured and dropped. Memory is that of
one step and of the figures' envelopes, whatever the length of the run; time is one pass.

The figures get a :class:`~.loader.RunData` of envelopes: each signal's least and
largest sample per block of samples (at most :data:`PLOT_POINTS` per signal), the set
point's changes, and the first breakdown flag of ``/sim/actuator_state``.

A bag this pass cannot measure in order (chunks that overlap in time, a set point whose
steps change after one was measured, true-force stamps that go backwards), and an open-loop
run compared with a model, are analysed from :func:`~.loader.load_run` instead: the
result is the same, the memory that of the whole run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from deap_bag.columnar import STAMP_FIELDS, header_stamp_ns
from deap_bag.reader import BagReader, TopicColumns
from deap_bag.run_info import bench_topic_names

from .loader import RunData, Signal, load_run
from .metrics import NOISE_WINDOW_S, step_metrics
from .open_loop import ForceModel
from .report import FILM_FORCE_SOURCE, FORCE_SOURCES, RunReport, analyze_run, safety_limits_lines, with_loop_gap
from .steps import Step, detect_steps
from .stream_buffers import Envelope, OutOfOrder, SetpointChanges, Window

#: Most samples per signal in the figures' envelopes (half least, half largest of a block).
PLOT_POINTS = 200_000
_STAMP = STAMP_FIELDS


@dataclasses.dataclass(frozen=True)
class _Options:
    """The options of :func:`~.report.analyze_run` that the pass applies itself."""

    settling_band: float = 0.01
    band_basis: str = 'step'
    min_step_n: float = 1e-3
    min_hold_s: float = 0.05
    force: str = 'measured'


def analyze_bag(path: Path | str, *, model: ForceModel | None = None,
                machine_pauses: Sequence[tuple[float, float]] | None = None,
                **options: Any) -> tuple[RunReport, RunData]:
    """(the report of :func:`~.report.analyze_run`, the run's envelopes for the figures).

    ``model``, ``machine_pauses`` and the ``options`` (``settling_band``, ``band_basis``,
    ``min_step_n``, ``min_hold_s``, ``force``) as for :func:`~.report.analyze_run`, on the
    bag at ``path``.

    Raises:
        FileNotFoundError, deap_bag.BagError: as :func:`~.loader.load_run`.
        ValueError: ``force`` unknown, or ``true`` on a bag without ``/sim/actuator_state`` forces.
        TypeError: an option :func:`~.report.analyze_run` does not have.
    """
    opts = _Options(**options)
    if opts.force not in FORCE_SOURCES:
        raise ValueError(f'force must be one of {sorted(FORCE_SOURCES)}, got {opts.force!r}')
    try:
        report, run = _one_pass(Path(path), opts, machine_pauses)
    except OutOfOrder:
        report, run = None, None
    if report is None or (not report.steps and model is not None):
        run = load_run(path)
        report = analyze_run(run, model=model, machine_pauses=machine_pauses, **dataclasses.asdict(opts))
    return report, run


class _Pass:
    """The state of one pass: the set point's changes, the step in hand, the envelopes."""

    def __init__(self, reader: BagReader, options: _Options) -> None:
        self.options = options
        self.start_ns = reader.start_ns or 0
        self.names = bench_topic_names(reader.config, ('setpoint', 'wrench', 'command', 'hv_voltage',
                                                        'controller_state', 'actuator_state'))
        self.setpoint = SetpointChanges()
        self.force = Window()        # (t, force)
        self.loop = Window()         # (receive time, stamp) of the controller's states
        self.ends = dict.fromkeys(self.names, -math.inf)
        counts = {role: reader.topics[name].message_count if name in reader.topics else 0
                  for role, name in self.names.items()}
        self.envelopes = {role: Envelope(counts[role], PLOT_POINTS)
                          for role in ('wrench', 'command', 'hv_voltage')}
        self.controller_type: str | None = None
        self.breakdown: tuple[float, bool] | None = None
        self.true_name: str | None = None
        self.measured: list[tuple[Step, Any]] = []
        self.last_stamp = -math.inf
        self.head_s = -math.inf

    def fields(self, reader: BagReader) -> dict[str, list[str]]:
        names = self.names
        actuator: list[str] = ['breakdown']
        if self.options.force == 'true' and names['actuator_state'] in reader.topics:
            store, msgtype = reader.typestore, reader.topics[names['actuator_state']].msgtype
            defined = {f[0] for f in store.fielddefs[msgtype][1]} if msgtype in store.fielddefs else set()
            self.true_name = next((n for n in ('load_cell_force_n', 'force_n') if n in defined), None)
            if self.true_name is None:
                raise ValueError(f'{reader.path} has no true force (/sim/actuator_state); '
                                 'analyse the measured force')
            actuator += [self.true_name, *_STAMP]
        return {names['setpoint']: ['data'], names['wrench']: ['wrench.force.y'],
                names['command']: ['data'], names['hv_voltage']: ['data'],
                names['controller_state']: [*_STAMP, 'controller_type'],
                names['actuator_state']: actuator}

    def take(self, role: str, batch: TopicColumns) -> None:
        t = (batch.log_time_ns - self.start_ns) * 1e-9
        cols = batch.fields
        self.ends[role] = max(self.ends[role], float(t[-1]))
        if role == 'setpoint':
            self.setpoint.add(t, cols['data'])
        elif role == 'wrench':
            self.envelopes['wrench'].add(t, cols['wrench.force.y'])
            if self.options.force == 'measured':
                self.force.add(t, cols['wrench.force.y'])
        elif role in ('command', 'hv_voltage'):
            self.envelopes[role].add(t, cols['data'])
        elif role == 'controller_state':
            self.loop.add(t, _stamps(cols, self.start_ns))
            if len(cols.get('controller_type', ())):
                self.controller_type = str(cols['controller_type'][-1])
        elif role == 'actuator_state':
            self._take_actuator(t, cols)

    def _take_actuator(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        flags = cols.get('breakdown')
        if self.breakdown is None and flags is not None and flags.any():
            self.breakdown = (float(t[int(np.argmax(flags))]), True)
        if self.true_name is None:
            return
        stamps = _stamps(cols, self.start_ns)
        # the plant's stamps where they are usable (analyze_run's rule, over the whole run)
        if not (np.all(np.isfinite(stamps)) and np.all(np.diff(stamps) > 0) and stamps[0] > self.last_stamp):
            raise OutOfOrder('true-force stamps that do not increase')
        self.last_stamp = float(stamps[-1])
        self.force.add(stamps, cols[self.true_name])


def _stamps(cols: dict[str, np.ndarray], start_ns: int) -> np.ndarray:
    stamp_ns = header_stamp_ns(cols)
    if stamp_ns is None:
        raise KeyError(f'no header stamp among the columns {sorted(cols)}')
    return (stamp_ns - start_ns) * 1e-9


def _one_pass(path: Path, options: _Options,
              machine_pauses: Sequence[tuple[float, float]] | None) -> tuple[RunReport | None, RunData]:
    with BagReader(path) as reader:
        state = _Pass(reader, options)
        fields = state.fields(reader)
        roles = {name: role for role, name in state.names.items()}
        for batch in reader.column_batches(fields, fields):
            for name, cols in batch.items():
                state.take(roles[name], cols)
                state.head_s = max(state.head_s, float((cols.log_time_ns[-1] - state.start_ns) * 1e-9))
            _measure_settled(state, machine_pauses)
        run = _envelope_run(reader, state)
    duration_s = run.duration_s
    steps = _steps(state, t_end_s=max(duration_s, state.setpoint.last_t_s))
    if [s for s, _ in state.measured] != steps[:len(state.measured)]:
        raise OutOfOrder('the steps changed after one was measured')
    for step in steps[len(state.measured):]:
        _measure(state, steps, step, machine_pauses)
    source = FORCE_SOURCES['measured']
    if options.force == 'true':
        source = FORCE_SOURCES['true'] if state.true_name == 'load_cell_force_n' else FILM_FORCE_SOURCE
    report = RunReport(
        path=str(run.path), label=run.label, controller_type=run.controller_type, complete=run.complete,
        duration_s=duration_s, settling_band=options.settling_band, band_basis=options.band_basis,
        config=run.config, force_source=source,
        safety_limits=safety_limits_lines(run.config, run.config_updates),
    )
    for _step, metrics in state.measured:
        if isinstance(metrics, str):
            report.skipped_steps.append(metrics)
        else:
            report.steps.append(metrics)
    return report, run


def _steps(state: _Pass, t_end_s: float) -> list[Step]:
    t, sp = state.setpoint.arrays()
    if len(t) < 2:
        return []
    o = state.options
    return detect_steps(t, sp, min_step_n=o.min_step_n, min_hold_s=o.min_hold_s, t_end_s=t_end_s)


def _measure_settled(state: _Pass, machine_pauses: Sequence[tuple[float, float]] | None) -> None:
    """Measure every step whose end is settled and whose samples have all been read; let go of
    the samples no step to come can need."""
    steps = _steps(state, t_end_s=state.head_s) if state.setpoint.count >= 2 else []
    for k in range(len(state.measured), len(steps) - 1):
        nxt = steps[k + 1]
        if state.head_s - nxt.t_start_s < state.options.min_hold_s + _SETTLE_MARGIN_S:
            break
        _measure(state, steps, steps[k], machine_pauses)
    # a step to come starts at a change of the set point not yet measured (or one to come), and
    # needs NOISE_WINDOW_S before it: a hold of hours keeps a second of samples, not the hours
    t_changes, _ = state.setpoint.arrays()
    measured_to = state.measured[-1][0].t_end_s if state.measured else -math.inf
    starts = [s.t_start_s for s in steps[len(state.measured):]]
    starts += [float(t) for t in t_changes[1:] if t >= measured_to]   # [0] is the first level
    keep_from = min(starts, default=state.head_s) - NOISE_WINDOW_S
    state.force.drop_before(min(keep_from, state.head_s - NOISE_WINDOW_S))
    state.loop.drop_before(min(keep_from, state.head_s - NOISE_WINDOW_S))


#: How far past the start of the next step the pass reads before it measures a step [s]: the
#: next level has held ``min_hold_s``, and every topic's samples of the step are in.
_SETTLE_MARGIN_S = 1.0


def _measure(state: _Pass, steps: list[Step], step: Step,
             machine_pauses: Sequence[tuple[float, float]] | None) -> None:
    k = step.index
    previous = steps[k - 1].t_start_s if k else None
    t, y = state.force.arrays()
    try:
        metrics: Any = step_metrics(t, y, step, settling_band=state.options.settling_band,
                                    band_basis=state.options.band_basis, previous_start_s=previous)
    except ValueError as exc:
        metrics = str(exc)
    if not isinstance(metrics, str) and state.loop.seen:
        metrics = with_loop_gap(metrics, step, *state.loop.arrays(), state.start_ns, machine_pauses)
    state.measured.append((step, metrics))
    # the next step needs its own samples and at most NOISE_WINDOW_S before them
    keep_from = step.t_end_s - NOISE_WINDOW_S
    state.force.drop_before(keep_from)
    state.loop.drop_before(keep_from)


def _envelope_run(reader: BagReader, state: _Pass) -> RunData:
    start = state.start_ns
    t_sp, sp = state.setpoint.arrays()
    actuator = Signal.empty()
    if state.breakdown is not None:
        actuator = Signal(np.array([state.breakdown[0]]), {'breakdown': np.array([True])})
    sig = {role: Signal(*env.arrays()) for role, env in state.envelopes.items()}
    controller = Signal.empty()
    if state.controller_type is not None:   # the last state's law, for the run's label
        controller = Signal(np.array([state.ends['controller_state']]),
                            {'controller_type': np.array([state.controller_type], dtype=object)})
    return RunData(
        path=Path(reader.path), start_ns=start, complete=reader.complete, config=reader.config,
        config_updates=[((t - start) * 1e-9, c) for t, c in reader.config_updates],
        setpoint=Signal(t_sp, {'data': sp, 'setpoint_n': sp}),
        force=Signal(sig['wrench'].t_s, {'force_n': sig['wrench'].columns['value']}),
        command=Signal(sig['command'].t_s, {'command_v': sig['command'].columns['value']}),
        hv_voltage=Signal(sig['hv_voltage'].t_s, {'voltage_v': sig['hv_voltage'].columns['value']}),
        controller=controller, actuator=actuator,
        damage=reader.damage_lines(), warnings=list(reader.warnings), end_s=_end_s(state),
    )


def _end_s(state: _Pass) -> float:
    """The run's duration as :func:`~.report.analyze_run` takes it: the last receive time of
    the bench topics, with the true force's last stamp in place of the wrench's when it is used."""
    ends = dict(state.ends)
    if state.options.force == 'true':
        ends['wrench'] = state.last_stamp
    finite = [e for e in ends.values() if math.isfinite(e)]
    return max(finite) if finite else 0.0
