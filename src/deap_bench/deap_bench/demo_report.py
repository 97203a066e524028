"""What the demo writes after its runs: the report's inputs and header (:mod:`deap_bench.demo`).

* :func:`report_inputs`: the runs by name and the offline law comparison
  (:func:`offline_staircase`) as :class:`deap_bench.report_writer.ReportInputs`;
* :func:`run_meta`: the report's header, what the runs ran on and how;
* :func:`report_only`: ``demo --report-from RUN_DIR``, the report of the bags
  of an earlier run, nothing started.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from deap_analysis.law_comparison import HOLD_S as OFFLINE_HOLD_S
from deap_analysis.loop_report import PID_HOLD_S
from deap_bench.profiles import Profile
from deap_bench.report_writer import ReportInputs, RunRecord, write_report
from deap_common.machine_probe import ProbeResult
from deap_sim.closed_loop import Staircase

#: The report's words for each ``--arrangement``.
ARRANGEMENT_TEXT = {
    'composed': 'composed: plant, load_cell, hv_amplifier and force_controller in one process '
                '(`ros2 run deap_bench bench --controller`); recorder and experiment each their own',
    'processes': 'processes: each node its own process',
    'hil': 'hardware in the loop: the firmware in simavr with the film, load_cell, hv_amplifier (serial '
           'backends) and force_controller in one process (`ros2 run deap_bench hil --controller`); '
           'recorder and experiment each their own',
}


def git_revision() -> str:
    """The short git revision of the source tree the demo runs from, or ``unknown``."""
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def offline_staircase(profile: Profile) -> Staircase | None:
    """``profile`` as the offline simulator's staircase, or None if it is not one (equal holds)."""
    segs = profile.segments
    if len(segs) < 2 or any(s.start != s.end for s in segs) \
            or any(abs(s.duration_s - segs[1].duration_s) > 1e-9 for s in segs[1:]):
        return None
    return Staircase(tuple(s.end for s in segs), segs[1].duration_s, segs[0].duration_s)


def report_inputs(records: Mapping[str, RunRecord], args: argparse.Namespace, stair_profile: Profile,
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


@dataclass
class RunSummary:
    """What the runs of one demo left for its report."""

    run_dir: Path
    domain_id: int
    records: dict[str, RunRecord] = field(default_factory=dict)
    #: spurious (not breakdown) HV faults cleared outside a retried run, e.g. at arming
    cleared_faults: list[str] = field(default_factory=list)
    probe_text: str = ''
    probe_result: ProbeResult | None = None
    code: int = 0


def run_meta(args: argparse.Namespace, argv: Sequence[str], runs: RunSummary, *,
             recorder_nice: int, experiment_nice: int) -> dict[str, str]:
    """The report's header: when, from what, on what arrangement, scheduling and DDS, and the retries."""
    meta = {
        'date': datetime.now().isoformat(timespec='seconds'),
        'command': 'demo ' + ' '.join(argv),
        'git revision': git_revision(),
        'runs': str(runs.run_dir),
        'time scale of the profiles': f'{args.time_scale:g}' + (' (--quick)' if args.quick else ''),
        'ROS_DOMAIN_ID': str(runs.domain_id),
        'arrangement': ARRANGEMENT_TEXT[args.arrangement],
        'scheduling': (f'SCHED_FIFO {args.thread_priority} for the loop nodes, {max(args.thread_priority - 10, 1)} '
                       'for the recorders (--thread-priority)' if args.thread_priority else
                       'the normal scheduler (--thread-priority 0, or SCHED_FIFO not permitted)')
                      + f'; recorders at nice {recorder_nice}, experiments at nice {experiment_nice}',
        'DDS': f'DEAP_DDS={os.environ.get("DEAP_DDS", "user")} (profile '
               f'{Path(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "none")).name}, '
               f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "unset")})',
    }
    retried = {name: rec.retries for name, rec in runs.records.items()}
    meta['retries'] = (', '.join(f'{name} {n}' for name, n in retried.items()) or 'none run') + (
        f'; spurious HV faults cleared outside the runs: {len(runs.cleared_faults)}' if runs.cleared_faults else
        '; no spurious HV fault cleared outside the runs')
    meta['machine probe'] = runs.probe_text
    if args.controller_params:
        meta['controller parameters set'] = ', '.join(f'{k}={v}' for k, v in args.controller_params.items())
    if args.load_cell_lowpass is not None:
        meta['load-cell low-pass'] = f'{args.load_cell_lowpass:g} Hz'
    if runs.code:
        meta['status'] = 'FAILED before the end (see Problems and the logs in the runs folder)'
    return meta


def report_only(args: argparse.Namespace, stair_profile: Profile) -> int:
    """``--report-from``: the report of the bags of an earlier run, nothing started; the exit code."""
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
    report = write_report(args.out, report_inputs(
        records, args, stair_profile, stretch=None if args.skip_ogden else run_stretch_fit(),
        machine_pauses=None if probe is None else probe.pauses,
        meta={'date': datetime.now().isoformat(timespec='seconds'), 'runs': str(run_dir),
              'git revision': git_revision(), 'note': 'report written from existing bags (--report-from)',
              'machine probe': 'none in the run folder' if probe is None else probe.summary()}))
    print(f'report written: {report.path} ({len(report.figures)} figures)')
    return 0


__all__ = ['RunSummary', 'git_revision', 'offline_staircase', 'report_inputs', 'report_only', 'run_meta']
