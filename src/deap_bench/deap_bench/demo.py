"""The one-command demo: the paper's experiments on the simulated bench, and their report.

``ros2 run deap_bench demo`` (or ``bash scripts/demo.sh``) starts the plant, both
drivers, the controller and a recorder per run, each its own process as with
``ros2 run`` (:mod:`deap_bench.processes`), and runs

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
only, shared memory off) unless ``DEAP_DDS`` says otherwise. ``--quick`` shortens every profile (``--time-scale 0.25``) for
tests; the full demo takes about 2.5 minutes on two cores.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from deap_bench.bench_client import BenchClient, BenchError
from deap_bench.experiment_node import (EXIT_ABORTED, EXIT_BENCH_NOT_UP, EXIT_DONE, OUTCOME_FAULTS,
                                        resolve_profile)
from deap_common.machine_probe import (PROBE_PRIORITY, RESULT_FILE as PROBE_RESULT_FILE, MachineProbe, ProbeResult,
                                      permitted_priority)
from deap_bench.processes import DomainLease, NodeProcess, ProcessGroup, dds_env, ros_env
from deap_bench.profiles import Profile, builtin_profile_names
from deap_analysis.loop_report import PID_HOLD_S
from deap_bench.report_writer import ReportInputs, RunRecord, write_report
from deap_sim.closed_loop import Staircase
from deap_common.scheduling import resolve_priority
from deap_analysis.law_comparison import HOLD_S as OFFLINE_HOLD_S

#: The laws the demo runs on the staircase by default, in order.
DEFAULT_LAWS = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
#: Phase and report label of a law (other laws: phase (e), their name).
LAW_PHASES = {'pid': ('(b)', 'standard PID'), 'nonlinear': ('(c)', 'nonlinear')}
#: HV limit of the demo: the open-loop ramp must reach breakdown (~7.5 kV).
HV_LIMIT_V = 10000.0
#: Time scale of ``--quick``.
QUICK_TIME_SCALE = 0.25
#: CPU niceness of the experiment node (it only publishes at 50 Hz).
EXPERIMENT_NICE = 10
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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='demo', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Run the paper\'s experiments on the simulated DEAP bench (--arrangement) '
                    'and write a Markdown report with figures and the paper\'s numbers beside ours.',
        epilog='Built-in profiles: ' + (', '.join(builtin_profile_names()) or 'none installed'))
    p.add_argument('--out', type=Path, default=Path('report'), metavar='DIR',
                   help='report folder (default: report)')
    p.add_argument('--runs', type=Path, default=Path('runs'), metavar='DIR',
                   help='bags go to DIR/<date-time>/<run> (default: runs)')
    p.add_argument('--quick', action='store_true',
                   help=f'short profiles for a smoke test (--time-scale {QUICK_TIME_SCALE})')
    p.add_argument('--time-scale', type=float, default=None, metavar='X',
                   help=f'multiply every profile duration by X (default 1, or {QUICK_TIME_SCALE:g} with --quick)')
    p.add_argument('--ramp-profile', default='voltage_ramp', metavar='NAME|FILE',
                   help='open-loop voltage profile (default: voltage_ramp)')
    p.add_argument('--staircase-profile', default='staircase', metavar='NAME|FILE',
                   help='closed-loop set-point profile (default: staircase)')
    p.add_argument('--skip-open-loop', action='store_true', help='skip (a), the open-loop ramp')
    p.add_argument('--skip-closed-loop', action='store_true', help='skip (b), (c) and (e), the staircases')
    p.add_argument('--laws', default=','.join(DEFAULT_LAWS), metavar='NAME,...',
                   help='the control laws to run on the staircase, in order (default: '
                        f'{",".join(DEFAULT_LAWS)}; pid and nonlinear are the paper\'s (b) and (c))')
    p.add_argument('--skip-offline-laws', action='store_true',
                   help='leave the offline runs of the laws out of the report\'s law table')
    p.add_argument('--skip-ogden', action='store_true', help='skip (d), the Ogden fit')
    p.add_argument('--load-cell-lowpass', type=float, default=None, metavar='HZ',
                   help='set the load-cell driver\'s low-pass (lowpass_cutoff_hz, 0 = off; default: its own '
                        'config; the controller filters its measurement itself, measurement_lowpass_hz)')
    p.add_argument('--controller-param', action='append', default=[], metavar='NAME=VALUE',
                   help='start the controller with this parameter (repeatable; VALUE as YAML, e.g. '
                        'sensor_timeout_s=0.2), over deap_control\'s config/force_controller.yaml')
    p.add_argument('--report-from', type=Path, metavar='RUN_DIR',
                   help='start nothing: write the report from the bags of an earlier run folder '
                        '(RUNS/<date-time>, with open_loop/, pid/, nonlinear/)')
    p.add_argument('--arrangement', choices=('composed', 'processes'), default='composed',
                   help='composed (default): plant, load_cell, hv_amplifier and force_controller in one '
                        'process (ros2 run deap_bench bench --controller), recorder and experiment each '
                        'their own, the arrangement the benchmarks favour (docs/performance.md); '
                        'processes: each node its own process')
    p.add_argument('--thread-priority', default='auto', metavar='N|auto',
                   help='SCHED_FIFO priority of the loop nodes (thread_priority; the recorders 10 lower), '
                        'as on a lab PC (docs/bench-by-hand.md, Real-time scheduling). auto (default): 50 '
                        'where this user may (root, or an rtprio limit), else 0; 0: the normal scheduler')
    p.add_argument('--machine-probe', choices=('auto', 'on', 'off'), default='auto',
                   help='watch the machine itself during the runs: one 1 kHz wake-up probe per CPU on '
                        f'SCHED_FIFO {PROBE_PRIORITY} (deap_common.machine_probe), so that each step\'s loop gap '
                        'says how much of it every CPU was stopped at once. auto (default): where SCHED_FIFO '
                        f'{PROBE_PRIORITY} is permitted (at the normal priority the probe proves nothing); on: '
                        'also at the normal priority; off: no probe')
    p.add_argument('--bench-timeout', type=float, default=60.0, metavar='S',
                   help='longest wait for a node or the bench to come up (default 60 s)')
    return p


def _profile_args(spec: str, time_scale: float) -> tuple[Profile, dict[str, Any]]:
    """The profile ``spec`` names (built-in name or file) and the experiment's parameters for it."""
    if spec in builtin_profile_names():
        params: dict[str, Any] = {'profile': spec}
        profile = resolve_profile(spec, '', time_scale)
    else:
        path = Path(spec).resolve()
        params = {'profile_file': str(path)}
        profile = resolve_profile('', str(path), time_scale)
    params['time_scale'] = float(time_scale)
    return profile, params


def _name_values(items: Sequence[str]) -> dict[str, Any]:
    """``['a=1', 'b=pid']`` as ``{'a': 1, 'b': 'pid'}`` (values read as YAML, like ``-p a:=1``)."""
    import yaml
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or not name.strip():
            raise ValueError(f'expected NAME=VALUE, got {item!r}')
        if name.strip() == 'controller_type':
            raise ValueError('controller_type is the demo\'s to switch')
        out[name.strip()] = yaml.safe_load(text)
    return out


def _law_names(text: str) -> tuple[str, ...]:
    """``'pid,nonlinear'`` as installed law names, checked against ``deap_control.laws``."""
    from deap_control.settings import LAWS
    names = tuple(n.strip() for n in text.split(',') if n.strip())
    if not names:
        raise ValueError('name at least one law')
    unknown = [n for n in names if n not in LAWS.names]
    if unknown:
        raise ValueError(f'unknown law {", ".join(unknown)}; installed: {", ".join(LAWS.names)}')
    if len(set(names)) != len(names):
        raise ValueError(f'a law is named twice in {text!r}')
    return names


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


def _git_revision() -> str:
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


class Demo:
    """The demo's run: its processes, its view of the bench, its phases."""

    def __init__(self, args: argparse.Namespace, group: ProcessGroup, bench: BenchClient,
                 run_dir: Path, phases: Phases) -> None:
        self.args = args
        self.group = group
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
        for process in self.bench_procs:
            if not process.alive():
                raise DemoError(f'{process.name} exited with code {process.returncode}; its log '
                                f'({process.log_path}) ends with:\n{process.tail(15)}')

    def _priority(self, offset: int = 0) -> dict[str, Any]:
        """``thread_priority`` for a node (``offset`` below the loop's), or nothing at 0."""
        p = self.args.thread_priority
        return {'thread_priority': max(p - offset, 1)} if p else {}

    def _hv_params(self) -> dict[str, Any]:
        return {'auto_activate': True, 'v_kv_max_v': HV_LIMIT_V, **self._priority()}

    def _load_cell_params(self) -> dict[str, Any]:
        return ({} if self.args.load_cell_lowpass is None
                else {'lowpass_cutoff_hz': float(self.args.load_cell_lowpass)}) | self._priority()

    def _controller_args(self) -> tuple[Path, dict[str, Any]]:
        from ament_index_python.packages import get_package_share_directory
        params_file = Path(get_package_share_directory('deap_control')) / 'config' / 'force_controller.yaml'
        return params_file, {**self.args.controller_params, 'controller_type': 'pid', **self._priority()}

    def start_bench(self) -> None:
        """Start the bench (composed: with the controller) and wait until the HV driver is armed."""
        self.phases.begin()
        run = self.group.run
        if self.args.arrangement == 'composed':
            # the controller too: it commands nothing before its first set point, which leaves
            # the amplifier's input to the open-loop ramp
            params_file, controller = self._controller_args()
            sections = {'hv_amplifier': self._hv_params(), 'load_cell': self._load_cell_params(),
                        'force_controller': controller, 'plant': self._priority()}
            self.controller = run('deap_bench', 'bench', '--controller', name='bench',
                                  params_file=params_file, params={
                                      f'{node}:{name}': value for node, values in sections.items()
                                      for name, value in values.items()})
            self.bench_procs.append(self.controller)
        else:
            self.bench_procs += [
                run('deap_sim', 'plant', params=self._priority() or None),
                run('deap_driver', 'load_cell', params=self._load_cell_params() or None),
                run('deap_driver', 'hv_amplifier', params=self._hv_params()),
            ]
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
        what = ('one process (ros2 run deap_bench bench --controller): force_controller, plant, load_cell'
                if self.args.arrangement == 'composed' else 'plant, load_cell')
        self.phases.end('bench start', f'bench up: {what}{lowpass}, hv_amplifier (armed, HV limit '
                        f'{HV_LIMIT_V:.0f} V)')

    def start_controller(self) -> None:
        self.phases.begin()
        if self.controller is None:
            params_file, params = self._controller_args()
            self.controller = self.group.run('deap_control', 'force_controller', params_file=params_file,
                                             params=params)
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
        recorder = self.group.run('deap_bench', 'recorder', params={'bag': str(bag), **self._priority(10)},
                                  name=f'recorder-{name}', nice=RECORDER_NICE)
        try:
            try:
                self.bench.wait_subscribers('/load_cell/wrench', wrench_subs + 1, self.args.bench_timeout)
            except BenchError as exc:
                raise DemoError(f'the recorder did not start: {exc}; its log ends with:\n'
                                f'{recorder.tail(15)}') from None
            yield bag, recorder
        finally:
            self.bench.release_setpoint()
            self.group.stop(recorder, timeout=10.0)
        if not (bag / 'metadata.yaml').is_file() and not any(bag.glob('*.mcap')):
            raise DemoError(f'the recorder wrote no bag at {bag}:\n{recorder.tail(15)}')

    @contextlib.contextmanager
    def experiment(self, name: str, profile_spec: str) -> Iterator[NodeProcess]:
        """The experiment node for ``profile_spec``, started now and waiting for ``/experiment/start``.

        Started before the bench is prepared (its start-up is a burst of CPU, see
        :meth:`recording`), at a low CPU priority (it only publishes at 50 Hz);
        stopped when the block ends if it is still running.
        """
        _profile, params = _profile_args(profile_spec, self.time_scale)
        process = self.group.run(
            'deap_bench', 'experiment', name=f'experiment-{name}', nice=EXPERIMENT_NICE,
            params={**params, 'wait_for_start': True, 'wait_for_recorder': True,
                    'bench_timeout_s': self.args.bench_timeout})
        try:
            yield process
        finally:
            self.group.stop(process, timeout=5.0)

    def play(self, name: str, profile_spec: str, experiment: NodeProcess,
             recorder: NodeProcess) -> tuple[int, str, float, float]:
        """Start the waiting experiment node and wait for it to end.

        Returns its exit code, last log line, duration [s], and when its profile
        started (system clock, from its log) [s since the epoch].

        Raises:
            SpuriousFault: the HV driver latched a fault that is not a breakdown (before or during).
        """
        profile, _ = _profile_args(profile_spec, self.time_scale)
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
        if experiment.alive():
            try:
                self.bench.call_trigger('/experiment/start', timeout_s=self.args.bench_timeout)
            except BenchError as exc:
                if experiment.alive():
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
        profile, _ = _profile_args(self.args.ramp_profile, self.time_scale)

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
        profile, _ = _profile_args(self.args.staircase_profile, self.time_scale)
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


def _domain() -> tuple[int, DomainLease | None]:
    """``ROS_DOMAIN_ID`` from the environment, else a free one (leased until the demo ends)."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if text:
        if not text.isdigit():
            raise ValueError(f'ROS_DOMAIN_ID must be an integer, got {text!r}')
        return int(text), None
    lease = DomainLease()
    return lease.domain_id, lease


def _report_only(args: argparse.Namespace) -> int:
    """``--report-from``: the report of the bags of an earlier run, nothing started."""
    from deap_analysis.stretch_fit import run_stretch_fit
    run_dir = args.report_from
    if not run_dir.is_dir():
        print(f'demo: error: --report-from: {run_dir} is not a folder', file=sys.stderr)
        return 2
    names = ('open_loop', *args.laws)
    records = {name: RunRecord(name=name, bag=run_dir / name) for name in names if (run_dir / name).is_dir()}
    probe = ProbeResult.read_run_folder(run_dir)
    if not records:
        print(f'demo: error: --report-from: {run_dir} holds none of {", ".join(f"{n}/" for n in names)}',
              file=sys.stderr)
        return 2
    stair_profile, _ = _profile_args(args.staircase_profile, args.time_scale)
    report = write_report(args.out, _report_inputs(
        records, args, stair_profile, stretch=None if args.skip_ogden else run_stretch_fit(),
        machine_pauses=None if probe is None else probe.pauses,
        meta={'date': datetime.now().isoformat(timespec='seconds'), 'runs': str(run_dir),
              'git revision': _git_revision(), 'note': 'report written from existing bags (--report-from)',
              'machine probe': 'none in the run folder' if probe is None else probe.summary()}))
    print(f'report written: {report.path} ({len(report.figures)} figures)')
    return 0


def _machine_probe(setting: str) -> tuple[MachineProbe | None, str]:
    """The probe ``--machine-probe`` asks for (not started), and what the report says of it."""
    if setting == 'off':
        return None, 'off (--machine-probe off)'
    priority = permitted_priority()
    if setting == 'auto' and not priority:
        return None, f'off (SCHED_FIFO {PROBE_PRIORITY} not permitted; --machine-probe on runs it anyway)'
    return MachineProbe(priority), ''


def offline_staircase(profile: Profile) -> Staircase | None:
    """``profile`` as the offline simulator's staircase, or None if it is not one (equal holds)."""
    segs = profile.segments
    if len(segs) < 2 or any(s.start != s.end for s in segs) \
            or any(abs(s.duration_s - segs[1].duration_s) > 1e-9 for s in segs[1:]):
        return None
    return Staircase(tuple(s.end for s in segs), segs[1].duration_s, segs[0].duration_s)


def _report_inputs(records: dict[str, RunRecord], args: argparse.Namespace, stair_profile: Profile,
                   **kwargs: Any) -> ReportInputs:
    """The report's inputs: the runs by name, and the offline law comparison unless skipped."""
    staircase = None if args.skip_offline_laws or args.skip_closed_loop else offline_staircase(stair_profile)
    return ReportInputs(
        open_loop=records.get('open_loop'), pid=records.get('pid'), nonlinear=records.get('nonlinear'),
        laws={k: v for k, v in records.items() if k not in ('open_loop', 'pid', 'nonlinear')},
        offline_staircase=staircase,
        offline_hold_s=OFFLINE_HOLD_S * min(args.time_scale, 1.0) if staircase is not None else None,
        # the PID's levels held ≥ 20 s offline, the basis of "lowest set point without oscillation";
        # not scaled (a shorter hold cannot tell a slowly growing ring), so not with --quick
        pid_hold_s=PID_HOLD_S if staircase is not None and args.time_scale >= 1.0 else None,
        **kwargs)


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run deap_bench demo``."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.time_scale is None:
        args.time_scale = QUICK_TIME_SCALE if args.quick else 1.0
    try:
        args.laws = _law_names(args.laws)
    except ValueError as exc:
        print(f'demo: error: --laws: {exc}', file=sys.stderr)
        return 2
    try:
        args.thread_priority = resolve_priority(args.thread_priority)
    except ValueError as exc:
        print(f'demo: error: --thread-priority: {exc}', file=sys.stderr)
        return 2
    try:
        args.controller_params = _name_values(args.controller_param)
    except ValueError as exc:
        print(f'demo: error: --controller-param: {exc}', file=sys.stderr)
        return 2
    if not 0.01 <= args.time_scale <= 100:
        print(f'demo: error: --time-scale must be in 0.01-100, got {args.time_scale}', file=sys.stderr)
        return 2
    try:  # check the profiles before starting anything
        ramp_profile, _ = _profile_args(args.ramp_profile, args.time_scale)
        stair_profile, _ = _profile_args(args.staircase_profile, args.time_scale)
    except ValueError as exc:
        print(f'demo: error: {exc}', file=sys.stderr)
        return 2
    if ramp_profile.kind != 'voltage' or stair_profile.kind != 'setpoint':
        print('demo: error: --ramp-profile must be a voltage profile and --staircase-profile a set-point '
              'profile', file=sys.stderr)
        return 2

    signal.signal(signal.SIGTERM, _raise_interrupt)
    if args.report_from is not None:
        return _report_only(args)
    phases = Phases()
    try:
        os.environ.update(dds_env(os.environ))
        domain_id, lease = _domain()
    except (ValueError, RuntimeError) as exc:
        print(f'demo: error: {exc}', file=sys.stderr)
        return 2
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = args.runs / stamp
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = args.runs / f'{stamp}-{suffix}'
    run_dir.mkdir(parents=True)
    phases.say(f'ROS_DOMAIN_ID {domain_id}, runs in {run_dir}, report in {args.out}'
               + (f', time scale {args.time_scale:g}' if args.time_scale != 1 else ''))
    records: dict[str, RunRecord] = {}
    demo_cleared: list[str] = []
    code = 0
    probe, probe_text = _machine_probe(args.machine_probe)
    probe_result: ProbeResult | None = None
    try:
        if probe is not None:
            try:
                probe.start()
            except (OSError, RuntimeError) as exc:
                probe, probe_text = None, f'failed to start ({exc}); the runs went on without it'
        with ProcessGroup(run_dir / 'logs', ros_env(domain_id)) as group, BenchClient(domain_id) as bench:
            demo = Demo(args, group, bench, run_dir, phases)
            demo_cleared = demo.cleared_faults
            if not (args.skip_open_loop and args.skip_closed_loop):
                demo.start_bench()
            if not args.skip_open_loop:
                records['open_loop'] = demo.open_loop()
            if not args.skip_closed_loop:
                demo.start_controller()
                for law in args.laws:
                    phase, label = LAW_PHASES.get(law, ('(e)', law))
                    records[law] = demo.closed_loop(law, phase, law, label)
            phases.begin()
        if group.processes:
            phases.end('stop', f'all {len(group.processes)} processes stopped')
    except KeyboardInterrupt:
        phases.say('interrupted: every process the demo started has been stopped')
        return 130
    except (DemoError, BenchError) as exc:
        phases.say(f'FAILED: {exc}')
        phases.say(f'logs: {run_dir / "logs"}; every process the demo started has been stopped')
        code = 1
    finally:
        if lease is not None:
            lease.release()
        if probe is not None:
            probe_result = probe.stop()
            probe_result.write(run_dir / PROBE_RESULT_FILE)
            probe_text = probe_result.summary() + f' ({run_dir / PROBE_RESULT_FILE})'

    stretch = None
    if not args.skip_ogden:
        from deap_analysis.stretch_fit import run_stretch_fit
        phases.begin()
        stretch = run_stretch_fit()
        phases.end('(d) Ogden fit', f'(d) Ogden fit of the simulated stretch test: max error '
                   f'{stretch.max_relative_error:.2%} (paper 3.7 %)')
    phases.begin()
    meta = {
        'date': datetime.now().isoformat(timespec='seconds'),
        'command': 'demo ' + ' '.join(sys.argv[1:] if argv is None else argv),
        'git revision': _git_revision(),
        'runs': str(run_dir),
        'time scale of the profiles': f'{args.time_scale:g}' + (' (--quick)' if args.quick else ''),
        'ROS_DOMAIN_ID': str(domain_id),
        'arrangement': ('composed: plant, load_cell, hv_amplifier and force_controller in one process '
                        '(`ros2 run deap_bench bench --controller`); recorder and experiment each their own'
                        if args.arrangement == 'composed' else 'processes: each node its own process'),
        'scheduling': (f'SCHED_FIFO {args.thread_priority} for the loop nodes, {max(args.thread_priority - 10, 1)} '
                       'for the recorders (--thread-priority)' if args.thread_priority else
                       'the normal scheduler (--thread-priority 0, or SCHED_FIFO not permitted)')
                      + f'; recorders at nice {RECORDER_NICE}, experiments at nice {EXPERIMENT_NICE}',
        'DDS': f'DEAP_DDS={os.environ.get("DEAP_DDS", "user")} (profile '
               f'{Path(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "none")).name}, '
               f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "unset")})',
    }
    retried = {name: rec.retries for name, rec in records.items()}
    meta['retries'] = (', '.join(f'{name} {n}' for name, n in retried.items()) or 'none run') + (
        f'; spurious HV faults cleared outside the runs: {len(cleared)}' if (cleared := demo_cleared) else
        '; no spurious HV fault cleared outside the runs')
    meta['machine probe'] = probe_text
    if args.controller_params:
        meta['controller parameters set'] = ', '.join(f'{k}={v}' for k, v in args.controller_params.items())
    if args.load_cell_lowpass is not None:
        meta['load-cell low-pass'] = f'{args.load_cell_lowpass:g} Hz'
    if code:
        meta['status'] = 'FAILED before the end (see Problems and the logs in the runs folder)'
    try:
        report = write_report(args.out, _report_inputs(
            records, args, stair_profile, stretch=stretch, meta=meta, phases=phases.done,
            machine_pauses=None if probe_result is None else probe_result.pauses))
    except KeyboardInterrupt:
        phases.say('interrupted while writing the report')
        return 130
    phases.end('report', f'report written: {report.path} ({len(report.figures)} figures)')
    from deap_analysis.paper_comparison import rows_markdown
    if report.rows:
        print('\n' + rows_markdown(report.rows) + '\n', flush=True)
    phases.say(f'done in {time.monotonic() - phases.start_s:.1f} s')
    return code


if __name__ == '__main__':
    sys.exit(main())
