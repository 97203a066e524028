"""The one-command demo: the paper's experiments on the simulated bench, and their report.

``ros2 run deap_bench demo`` (or ``bash scripts/demo.sh``) starts the plant, both
drivers and the controller (``--arrangement``: the composed bench, or each node
its own process), a recorder and an experiment node per run, each process as
``ros2 run`` starts it (:class:`deap_bench.starter.BenchStarter`), and runs

a. the **open-loop ramp** of Sec. 5.2 (Fig. 7): the ``voltage_ramp`` profile on
   ``/hv_amplifier/command`` until the film breaks down; then a new film
   (``/plant/reset``) and the HV fault cleared (``/hv_amplifier/reset``);
b. the **staircase with the standard PID** (Sec. 5.3, Figs. 8 and 10);
c. the **same staircase with the nonlinear controller** (Figs. 9 and 11),
   switched on the running controller with ``controller_type:=nonlinear``
   through ``rcl_interfaces/srv/SetParameters`` (what ``ros2 param set`` does);
d. the **Ogden fit** of a simulated stretch test (Sec. 5.1, Figs. 5-6; pure
   computation, no ROS),
e. the **same staircase with each further law** of ``--laws`` (by default
   ``feedforward`` and ``creep_compensated``, the laws of
   :mod:`deap_control.laws`), switched the same way,

each run recorded to its own bag ``RUNS/<date-time>/<run>``; then it writes the
report (:mod:`deap_bench.report_writer`): ``OUT/README.md`` with the figures, the
paper's numbers beside ours, per-step tables, and every law side by side on
the graph and offline (:mod:`deap_analysis.law_table`; the offline runs use the
same staircase, then hold its last level for a minute, scaled like the
profiles).

Each run starts its recorder, then its experiment node (waiting for
``/experiment/start``), and only then prepares the bench: a node's start-up is
a burst of CPU that on two cores can starve the bench's 1 kHz loops past the
HV driver's 0.2 s load-cell watchdog, harmless while the film is prepared. For
a closed-loop run the film is brought to the same start every time: with the
controller's output clamped near 0 V (``command_max_v``, set live), a new film
is mounted and a latched HV fault cleared (after the PID broke the film, say);
then the PID, unclamped, brings the film to the staircase's first level, the
run's controller takes over (the nonlinear law is tuned around its operating
point, not for a start from 0 V), and the experiment is started. The demo keeps
publishing that first set point until the experiment node has taken over (the
controller drops its set point when the load cell falls silent for a moment,
and waits for a new one). The report shows each run from 1 s before its profile
to 1 s after. A run that a spurious HV fault stops (a load cell gone stale on a
busy machine, not a breakdown) is run again, up to three times.

One line per phase with the elapsed time goes to stdout; each process's log goes
to ``RUNS/<date-time>/logs/``. Every process the demo started is stopped when it
ends, on an error, or on Ctrl-C / SIGTERM (exit code 130). The demo uses
``ROS_DOMAIN_ID`` from the environment if set, else a free one, and the
project's DDS settings (``deap_bench.processes.dds_env``: UDP on this machine
only, shared memory off) unless ``DEAP_DDS`` says otherwise. ``--quick`` shortens
every profile (``--time-scale 0.25``) for tests; the full demo takes about 2.5
minutes on two cores. Its command line is :mod:`deap_bench.demo_args`, its
report's inputs and header :mod:`deap_bench.demo_report`.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from deap_bench.bench_client import BenchClient, BenchError
from deap_bench.demo_args import checked_args, profile_args
from deap_bench.demo_report import RunSummary, report_inputs, report_only, run_meta
from deap_bench.experiment_node import EXIT_ABORTED, EXIT_BENCH_NOT_UP, EXIT_DONE, OUTCOME_FAULTS
from deap_bench.processes import NodeProcess, dds_env
from deap_bench.profiles import Profile
from deap_bench.report_writer import RunRecord, write_report
from deap_bench.starter import BenchConfig, BenchStarter, NodeConfig, controller_params_file, domain_from_environment
from deap_common.machine_probe import PROBE_PRIORITY, MachineProbe, permitted_priority
from deap_common.machine_probe import RESULT_FILE as PROBE_RESULT_FILE

#: Phase and report label of a law (other laws: phase (e), their name).
LAW_PHASES = {'pid': ('(b)', 'standard PID'), 'nonlinear': ('(c)', 'nonlinear')}
#: HV limit of the demo: the open-loop ramp must reach breakdown (~7.5 kV).
HV_LIMIT_V = 10000.0
#: CPU niceness of the experiment node (it only publishes at 50 Hz).
EXPERIMENT_NICE = 10
#: Seconds one call of ``/experiment/start`` waits for its reply before the demo looks at the
#: experiment's log and calls again (a reply can be lost on a loaded machine).
START_ATTEMPT_S = 3.0
#: CPU niceness of each run's recorder. It takes ~25 % of a core in bursts (its start-up,
#: chunk flushes, closing the bag) of 10 ms and more; at the bench's own priority such a
#: burst keeps the bench's timer thread waiting on that core for up to 23 ms (seen with
#: ``perf sched``, docs/performance.md). Niced, the bench's wake-ups preempt it; on two
#: cores it still has the spare CPU it needs, and it loses nothing (its queues are deep).
RECORDER_NICE = 5
#: How often a run is tried again after a spurious (not breakdown) HV fault.
RETRIES = 3
#: The controller's output limit while a film is mounted and the HV driver re-armed [V].
CLAMP_V = 0.01
#: A new film is mounted once the monitored high voltage is below this (V_sig 0.01 V gives 221 V) [V].
REST_HV_V = 400.0


class DemoError(RuntimeError):
    """A phase of the demo failed; the message says which and why."""


class SpuriousFault(DemoError):
    """The HV driver latched a fault that is not a breakdown (a load cell gone stale on a busy machine)."""


@dataclass
class Phases:
    """Prints one line per phase with the elapsed time, and keeps their durations."""

    start_s: float = field(default_factory=time.monotonic)
    done: list[tuple[str, float]] = field(default_factory=list)
    _phase_start_s: float = 0.0

    def say(self, text: str) -> None:
        print(f'[demo {time.monotonic() - self.start_s:6.1f} s] {text}', flush=True)

    def begin(self) -> None:
        self._phase_start_s = time.monotonic()

    def end(self, name: str, text: str) -> None:
        took = time.monotonic() - self._phase_start_s
        self.done.append((name, took))
        self.say(f'{text} [{took:.1f} s]')


def _log_time_s(process: NodeProcess, text: str) -> float:
    """The time stamp [s since the epoch] of the first log line of ``process`` holding ``text``.

    ROS log lines read ``[INFO] [1797208604.329549042] [node]: message``; NaN if none matches.
    """
    for line in process.output().splitlines():
        if text in line:
            parts = line.split('] [', 2)
            if len(parts) >= 2:
                with contextlib.suppress(ValueError):
                    return float(parts[1])
    return math.nan


def _last_log_line(process: NodeProcess) -> str:
    for line in reversed(process.output().splitlines()):
        if '[experiment]' in line:
            return line.split(']: ', 1)[-1].strip()
    return process.tail(1)


class Demo:
    """The demo's run: its processes, its view of the bench, its phases."""

    def __init__(self, args: argparse.Namespace, starter: BenchStarter, bench: BenchClient,
                 run_dir: Path, phases: Phases) -> None:
        self.args = args
        self.starter = starter
        self.bench = bench
        self.run_dir = run_dir
        self.phases = phases
        self.time_scale = args.time_scale
        self.bench_procs: list[NodeProcess] = []
        self.controller: NodeProcess | None = None
        self.controller_type = ''
        #: spurious (not breakdown) HV faults cleared outside a retried run, e.g. at arming
        self.cleared_faults: list[str] = []

    # ------------------------------------------------------------ processes
    def _check_alive(self) -> None:
        try:
            self.starter.check_alive(self.bench_procs)
        except RuntimeError as exc:
            raise DemoError(str(exc)) from None

    def _priority(self, offset: int = 0) -> dict[str, Any]:
        """``thread_priority`` for a node (``offset`` below the loop's), or nothing at 0."""
        p = self.args.thread_priority
        return {'thread_priority': max(p - offset, 1)} if p else {}

    def _bench_config(self) -> BenchConfig:
        """The bench of ``--arrangement`` (composed: with the controller; it commands nothing
        before its first set point, which leaves the amplifier's input to the open-loop ramp)."""
        lowpass = self.args.load_cell_lowpass
        load_cell = {} if lowpass is None else {'lowpass_cutoff_hz': float(lowpass)}
        hil = self.args.arrangement == 'hil'
        composed = hil or self.args.arrangement == 'composed'
        hv = {} if hil else {'auto_activate': True}   # a serial amplifier: armed in start_bench
        return BenchConfig(composed=composed, controller=composed, hil=hil, nodes={
            'plant': NodeConfig(self._priority()),
            'load_cell': NodeConfig(load_cell | self._priority()),
            'hv_amplifier': NodeConfig({**hv, 'v_kv_max_v': HV_LIMIT_V, **self._priority()}),
            'force_controller': self._controller_config()})

    def _controller_config(self) -> NodeConfig:
        return NodeConfig({**self.args.controller_params, 'controller_type': 'pid', **self._priority()},
                          params_file=controller_params_file())

    def start_bench(self) -> None:
        """Start the bench (composed: with the controller) and wait until the HV driver is armed."""
        self.phases.begin()
        started = self.starter.start_bench(self._bench_config())
        self.bench_procs += started.distinct
        if started.composed:
            self.controller = started['force_controller']
        if self.args.arrangement == 'hil':
            self._wait(lambda: self.bench.activate_hv(self.args.bench_timeout))   # as the operator does
        try:
            self.bench.wait_armed(self.args.bench_timeout)
        except BenchError as exc:
            # a stale load cell just after arming (a start-up burst on a busy machine) is
            # cleared like one before a run; anything else ends the demo
            if not self._spurious_fault():
                self._check_alive()
                raise DemoError(str(exc)) from None
            self._arm_again()
        lowpass = '' if self.args.load_cell_lowpass is None else f' (low-pass {self.args.load_cell_lowpass:g} Hz)'
        what = {'composed': 'one process (ros2 run deap_bench bench --controller): force_controller, plant, '
                            'load_cell',
                'hil': 'the firmware in simavr with the film (ros2 run deap_bench hil --controller): '
                       'force_controller, load_cell',
                'processes': 'plant, load_cell'}[self.args.arrangement]
        self.phases.end('bench start', f'bench up: {what}{lowpass}, hv_amplifier (armed, HV limit '
                        f'{HV_LIMIT_V:.0f} V)')

    def start_controller(self) -> None:
        self.phases.begin()
        if self.controller is None:
            self.controller = self.starter.start_node('force_controller', self._controller_config())
            self.bench_procs.append(self.controller)
        self.controller_type = 'pid'
        self._wait(lambda: self.bench.wait_controller(self.args.bench_timeout))
        self.phases.end('controller start', 'controller up (force_controller, pid)')

    def _wait(self, wait: Any) -> None:
        """Run a bench wait, turning a timeout into a DemoError that shows the bench's logs."""
        try:
            wait()
        except BenchError as exc:
            self._check_alive()
            raise DemoError(str(exc)) from None

    def set_controller(self, controller_type: str) -> None:
        if controller_type != self.controller_type:
            self._wait(lambda: self.bench.set_parameters('/force_controller', {'controller_type': controller_type}))
            self.controller_type = controller_type

    def _spurious_fault(self) -> str:
        """The latched HV fault if it is not the run's outcome (a breakdown, an oscillation) and the
        film is intact, else ''."""
        hv = self.bench.hv
        if hv is None or not hv.faulted or hv.fault_code in OUTCOME_FAULTS or self.bench.broken_down:
            return ''
        return f'{hv.fault_code} ({hv.fault_reason})'

    def ensure_armed(self) -> None:
        """Clear a latched HV fault other than a breakdown (e.g. a stale load cell on a busy machine)."""
        fault = self._spurious_fault()
        if fault:
            self.cleared_faults.append(fault)
            self.phases.say(f'clearing a latched HV fault: {fault}')
            seq = self.bench.hv_seq
            self._wait(lambda: self.bench.call_trigger('/hv_amplifier/reset'))
            try:
                self.bench.wait_armed(10.0, after_seq=seq, stable_s=0.3)
            except BenchError as exc:
                self._check_alive()
                raise SpuriousFault(str(exc)) from None

    def _arm_again(self) -> None:
        """:meth:`ensure_armed`, tried up to ``RETRIES`` + 1 times."""
        for k in range(RETRIES + 1):
            try:
                self.ensure_armed()
                return
            except SpuriousFault as exc:
                if k == RETRIES:
                    raise DemoError(f'the HV driver does not stay armed: {exc}') from None

    def _retrying(self, what: str, attempt: Any) -> RunRecord:
        """Run ``attempt()``, again (up to ``RETRIES`` times) after a spurious HV fault.

        ``attempt`` clears the fault itself (a closed-loop run only with the controller clamped).
        """
        for k in range(RETRIES + 1):
            try:
                record = attempt()
                record.retries = k
                return record
            except SpuriousFault as exc:
                if k == RETRIES:
                    raise
                self.phases.say(f'{exc}: running {what} again ({k + 1}/{RETRIES})')
        raise AssertionError('not reached')

    # ------------------------------------------------------------ one run
    @contextlib.contextmanager
    def recording(self, name: str) -> Iterator[tuple[Path, NodeProcess]]:
        """A recorder writing the bag ``RUNS/<date-time>/<name>`` while the block runs.

        It is started first and waited for: a node's start-up is a burst of CPU
        that, on two cores, can starve the bench's 1 kHz loops past the HV
        driver's 0.2 s load-cell watchdog -- better before the film is prepared
        (which clears such a fault) than during the run.
        """
        bag = self.run_dir / name
        shutil.rmtree(bag, ignore_errors=True)  # a previous attempt's
        wrench_subs = self.bench.subscriber_count('/load_cell/wrench')
        recorder = self.starter.start_node('recorder', NodeConfig({'bag': str(bag), **self._priority(10)},
                                                                  nice=RECORDER_NICE), name=f'recorder-{name}')
        try:
            try:
                self.bench.wait_subscribers('/load_cell/wrench', wrench_subs + 1, self.args.bench_timeout)
            except BenchError as exc:
                raise DemoError(f'the recorder did not start: {exc}; its log ends with:\n'
                                f'{recorder.tail(15)}') from None
            yield bag, recorder
        finally:
            self.bench.release_setpoint()
            self.starter.stop(recorder, 10.0)
        if not (bag / 'metadata.yaml').is_file() and not any(bag.glob('*.mcap')):
            raise DemoError(f'the recorder wrote no bag at {bag}:\n{recorder.tail(15)}')

    @contextlib.contextmanager
    def experiment(self, name: str, profile_spec: str) -> Iterator[NodeProcess]:
        """The experiment node for ``profile_spec``, started now and waiting for ``/experiment/start``.

        Started before the bench is prepared (its start-up is a burst of CPU, see
        :meth:`recording`), at a low CPU priority (it only publishes at 50 Hz);
        stopped when the block ends if it is still running.
        """
        _profile, params = profile_args(profile_spec, self.time_scale)
        process = self.starter.start_node('experiment', NodeConfig(
            {**params, 'wait_for_start': True, 'wait_for_recorder': True,
             'bench_timeout_s': self.args.bench_timeout}, nice=EXPERIMENT_NICE), name=f'experiment-{name}')
        try:
            yield process
        finally:
            self.starter.stop(process, 5.0)

    def play(self, name: str, profile_spec: str, experiment: NodeProcess,
             recorder: NodeProcess) -> tuple[int, str, float, float]:
        """Start the waiting experiment node and wait for it to end.

        Returns its exit code, last log line, duration [s], and when its profile
        started (system clock, from its log) [s since the epoch].

        Raises:
            SpuriousFault: the HV driver latched a fault that is not a breakdown (before or during).
        """
        profile, _ = profile_args(profile_spec, self.time_scale)
        fault = self._spurious_fault()
        if fault:
            raise SpuriousFault(f'{name}: the HV driver latched {fault} before the run')
        start = time.monotonic()
        limit_s = self.args.bench_timeout + profile.duration_s + 30.0

        def check() -> None:
            self._check_alive()
            if not recorder.alive():
                raise DemoError(f'the recorder exited ({recorder.returncode}):\n{recorder.tail(15)}')
            if time.monotonic() - start > limit_s:
                raise DemoError(f'the experiment {name} did not end within {limit_s:.0f} s')
        if experiment.alive():   # a reply lost on a loaded machine is not waited out with the hold on
            try:
                self.bench.trigger_until('/experiment/start', self.args.bench_timeout, START_ATTEMPT_S,
                                         lambda: 'start requested' in experiment.output() or not experiment.alive())
            except BenchError as exc:
                raise DemoError(f'the experiment {name} did not start: {exc}\n{experiment.tail(10)}') from None
        while (code := experiment.wait(0.05)) is None and 'bench up after' not in experiment.output():
            check()
        self.bench.release_setpoint()  # the experiment publishes the set points now
        t_start_unix_s = _log_time_s(experiment, 'bench up after')
        while code is None and (code := experiment.wait(0.5)) is None:
            check()
        duration = time.monotonic() - start
        note = _last_log_line(experiment)
        if code in (EXIT_BENCH_NOT_UP, EXIT_ABORTED):
            with contextlib.suppress(BenchError):  # the demo's /diagnostics may lag the experiment's
                self.bench.wait_until(lambda: self.bench.hv_faulted or self.bench.broken_down, 2.0, '')
            fault = self._spurious_fault()
            if fault:
                raise SpuriousFault(f'{name}: the HV driver latched {fault}')
        if code not in (EXIT_DONE, EXIT_ABORTED):
            raise DemoError(f'the experiment {name} failed (exit code {code}): {note}\n{experiment.tail(10)}')
        return code, note, duration, t_start_unix_s

    def new_film(self) -> None:
        """Mount a new film and clear a latched HV fault; wait until armed again.

        The HV driver may still hold a breakdown-current sample of the old film
        (the plant and the driver are separate processes), which latches the
        fault again right after the reset: then it is cleared again.
        """
        self._wait(lambda: self.bench.call_trigger('/plant/reset'))
        self._wait(lambda: self.bench.wait_film_intact(10.0))
        self._wait(lambda: self.bench.wait_actuator_messages(5))  # the new film's monitor wires are out
        for attempt in range(1, 4):
            if not self.bench.hv_faulted:
                break
            seq = self.bench.hv_seq
            self._wait(lambda: self.bench.call_trigger('/hv_amplifier/reset'))
            try:
                self.bench.wait_armed(10.0, after_seq=seq, stable_s=0.3)
                return
            except BenchError as exc:
                if attempt == 3:
                    self._check_alive()
                    raise DemoError(str(exc)) from None
        self._wait(lambda: self.bench.wait_armed(10.0))

    def open_loop(self) -> RunRecord:
        self.phases.begin()
        profile, _ = profile_args(self.args.ramp_profile, self.time_scale)

        def attempt() -> RunRecord:
            spec = self.args.ramp_profile
            with self.recording('open_loop') as (bag, recorder), self.experiment('open_loop', spec) as experiment:
                self.ensure_armed()  # no controller runs yet: clearing a fault is safe
                code, note, duration, t0 = self.play('open_loop', spec, experiment, recorder)
            return RunRecord('open_loop', bag, profile, code, note, duration, t0)
        rec = self._retrying('the open-loop ramp', attempt)
        self.phases.end('(a) open loop', f'(a) open-loop ramp: {rec.note}')
        self.phases.begin()
        self.new_film()
        self.phases.end('(a) reset', '(a) new film mounted (/plant/reset), HV fault cleared (/hv_amplifier/reset)')
        return rec

    def closed_loop(self, name: str, phase: str, controller_type: str, label: str) -> RunRecord:
        self.phases.begin()
        rec = self._retrying(f'{phase} {name}', lambda: self._closed_loop(name, phase, controller_type))
        self.phases.end(f'{phase} {name}', f'{phase} {label} staircase: {rec.note}')
        return rec

    def _closed_loop(self, name: str, phase: str, controller_type: str) -> RunRecord:
        profile, _ = profile_args(self.args.staircase_profile, self.time_scale)
        first_n = profile.value_at(0.0)
        # the recorder, then the experiment node (waiting for /experiment/start) start first:
        # their start-up bursts come before the film is prepared
        spec = self.args.staircase_profile
        with self.recording(name) as (bag, recorder), self.experiment(name, spec) as experiment:
            # the same start for every run: the PID's output clamped to ~0 V, a new film (and a
            # latched HV fault cleared: safe, the output is clamped), the PID to the first level
            self.set_controller('pid')
            command_max_v = self.bench.get_parameters('/force_controller', ['command_max_v'])['command_max_v']
            self._wait(lambda: self.bench.set_parameters('/force_controller', {'command_max_v': CLAMP_V}))
            try:
                self._wait(lambda: self.bench.hold_setpoint(first_n, max_command_v=CLAMP_V))
                self._wait(lambda: self.bench.wait_hv_below(REST_HV_V, 10.0))
                self.new_film()
            finally:
                self._wait(lambda: self.bench.set_parameters('/force_controller',
                                                             {'command_max_v': command_max_v}))
            approach_s = max(1.0, 2.0 * self.time_scale)
            time.sleep(approach_s)  # the PID brings the new film to the first level (a physical settling time)
            self.set_controller(controller_type)
            self.phases.say(f'{phase} new film, the PID at {first_n:g} N for {approach_s:g} s, '
                            f'then controller_type:={controller_type}')
            code, note, duration, t0 = self.play(name, spec, experiment, recorder)
        return RunRecord(name, bag, profile, code, note, duration, t0)


def _machine_probe(setting: str) -> tuple[MachineProbe | None, str]:
    """The probe ``--machine-probe`` asks for (not started), and what the report says of it."""
    if setting == 'off':
        return None, 'off (--machine-probe off)'
    priority = permitted_priority()
    if setting == 'auto' and not priority:
        return None, f'off (SCHED_FIFO {PROBE_PRIORITY} not permitted; --machine-probe on runs it anyway)'
    return MachineProbe(priority), ''


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def _new_run_dir(runs: Path) -> Path:
    """``runs/<date-time>`` (``-2``, ``-3``, ... when taken), not yet created."""
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = runs / stamp
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = runs / f'{stamp}-{suffix}'
    return run_dir


def _run_phases(demo: Demo, records: dict[str, RunRecord]) -> None:
    """The runs (a), (b), (c) and (e) that the arguments ask for, on the started processes."""
    args = demo.args
    if not (args.skip_open_loop and args.skip_closed_loop):
        demo.start_bench()
    if not args.skip_open_loop:
        records['open_loop'] = demo.open_loop()
    if not args.skip_closed_loop:
        demo.start_controller()
        for law in args.laws:
            phase, label = LAW_PHASES.get(law, ('(e)', law))
            records[law] = demo.closed_loop(law, phase, law, label)


def _run_bench(args: argparse.Namespace, starter: BenchStarter, runs: RunSummary, phases: Phases) -> int | None:
    """Run the bench's phases, the machine probe around them; every process stopped at the end.

    Returns 130 on Ctrl-C or SIGTERM, else None (``runs.code`` 1 if a phase failed).
    """
    probe, runs.probe_text = _machine_probe(args.machine_probe)
    try:
        if probe is not None:
            try:
                probe.start()
            except (OSError, RuntimeError) as exc:
                probe, runs.probe_text = None, f'failed to start ({exc}); the runs went on without it'
        with starter, BenchClient(starter.domain_id) as bench:
            demo = Demo(args, starter, bench, runs.run_dir, phases)
            runs.cleared_faults = demo.cleared_faults
            _run_phases(demo, runs.records)
            phases.begin()
        if starter.processes:
            phases.end('stop', f'all {len(starter.processes)} processes stopped')
    except KeyboardInterrupt:
        phases.say('interrupted: every process the demo started has been stopped')
        return 130
    except (DemoError, BenchError) as exc:
        phases.say(f'FAILED: {exc}')
        phases.say(f'logs: {runs.run_dir / "logs"}; every process the demo started has been stopped')
        runs.code = 1
    finally:
        starter.release()
        if probe is not None:
            runs.probe_result = probe.stop()
            runs.probe_result.write(runs.run_dir / PROBE_RESULT_FILE)
            runs.probe_text = runs.probe_result.summary() + f' ({runs.run_dir / PROBE_RESULT_FILE})'
    return None


def _write_report(args: argparse.Namespace, argv: Sequence[str], stair_profile: Profile, runs: RunSummary,
                  phases: Phases) -> int:
    """The Ogden fit (d), then the report of every run; the demo's exit code."""
    stretch = None
    if not args.skip_ogden:
        from deap_analysis.stretch_fit import run_stretch_fit
        phases.begin()
        stretch = run_stretch_fit()
        phases.end('(d) Ogden fit', f'(d) Ogden fit of the simulated stretch test: max error '
                   f'{stretch.max_relative_error:.2%} (paper 3.7 %)')
    phases.begin()
    meta = run_meta(args, argv, runs, recorder_nice=RECORDER_NICE, experiment_nice=EXPERIMENT_NICE)
    try:
        report = write_report(args.out, report_inputs(
            runs.records, args, stair_profile, stretch=stretch, meta=meta, phases=phases.done,
            machine_pauses=None if runs.probe_result is None else runs.probe_result.pauses))
    except KeyboardInterrupt:
        phases.say('interrupted while writing the report')
        return 130
    phases.end('report', f'report written: {report.path} ({len(report.figures)} figures)')
    from deap_analysis.paper_comparison import rows_markdown
    if report.rows:
        print('\n' + rows_markdown(report.rows) + '\n', flush=True)
    phases.say(f'done in {time.monotonic() - phases.start_s:.1f} s')
    return runs.code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run deap_bench demo``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    checked = checked_args(argv)
    if isinstance(checked, str):
        print(f'demo: error: {checked}', file=sys.stderr)
        return 2
    args, stair_profile = checked
    # SIGINT too, not only SIGTERM: a process started with SIGINT ignored (nohup, `cmd &` in a
    # script, a CI runner) inherits SIG_IGN, and Python then installs no KeyboardInterrupt handler;
    # the demo would ignore Ctrl-C and `kill -INT` while the HV is live (the nodes install their own)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise_interrupt)
    if args.report_from is not None:
        return report_only(args, stair_profile)
    phases = Phases()
    run_dir = _new_run_dir(args.runs)
    try:
        os.environ.update(dds_env(os.environ))
        starter = BenchStarter(run_dir / 'logs', domain_id=domain_from_environment())
    except (ValueError, RuntimeError) as exc:
        print(f'demo: error: {exc}', file=sys.stderr)
        return 2
    run_dir.mkdir(parents=True)
    phases.say(f'ROS_DOMAIN_ID {starter.domain_id}, runs in {run_dir}, report in {args.out}'
               + (f', time scale {args.time_scale:g}' if args.time_scale != 1 else ''))
    runs = RunSummary(run_dir, starter.domain_id)
    interrupted = _run_bench(args, starter, runs, phases)
    if interrupted is not None:
        return interrupted
    return _write_report(args, argv, stair_profile, runs, phases)


if __name__ == '__main__':
    sys.exit(main())
