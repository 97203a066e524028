#!/usr/bin/env python3
"""Benchmark: how late this machine wakes a 1 kHz thread, and which loop gaps that explains.

Not a test. What ``cyclictest`` measures, for the question the demo's "max loop
gap" column raises: was a long gap the graph's, or was the machine not running
anything at all? The probes are ``deap_common.machine_probe``'s, which the demo
also runs. One probe process per CPU, pinned to it, on ``SCHED_FIFO`` 99
where that is permitted (else at the normal priority, and the result says so),
with its garbage collector off and its memory locked, sleeps to an absolute
1 ms deadline and records every wake-up later than ``--threshold-ms`` as an
interval of system time ``[deadline, wake-up]``. Nothing in the guest at a
lower priority can delay such a thread by more than a context switch, so

* a late wake-up on one CPU is that CPU taken away (the kernel's own work,
  or, in a VM, the host not running that virtual CPU);
* a **machine pause** is an interval in which the probes of *every* CPU were
  late at once: no thread of the machine ran.

The probes run for ``--seconds``, or for as long as the ``--during`` command
runs (for example the demo). ``--bags DIR`` then reads every bag under DIR
with ``deap_analysis.loader`` and lists each interval between the
load-cell stamps the controller computed on that is longer than ``--gap-ms``
(the demo's "max loop gap"), with how much of it lies in a machine pause and
in a late wake-up of either CPU. The residual (gap minus the machine pause)
is the part the graph could have avoided.

Usage:
    scripts/in-env python bench/wakeup_latency.py [--seconds 60] [--threshold-ms 2]
    scripts/in-env python bench/wakeup_latency.py --during 'bash scripts/demo.sh' --bags runs
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, machine_info, write_result

from deap_common.machine_probe import PROBE_PRIORITY, MachineProbe, covered_s, merge, permitted_priority


def loop_gaps(bags_dir: Path, gap_s: float) -> list[dict]:
    """Every interval between consecutive controller stamps longer than ``gap_s`` in the bags under ``bags_dir``."""
    import numpy as np

    from deap_analysis.loader import load_run
    gaps = []
    for meta in sorted(bags_dir.rglob('metadata.yaml')):
        bag = meta.parent
        try:
            run = load_run(bag)
        except Exception as exc:
            print(f'  skipped {bag}: {exc}', file=sys.stderr)
            continue
        state = run.controller
        if not len(state) or 'stamp_s' not in state.columns:
            continue
        stamps = np.sort(np.asarray(state['stamp_s'], dtype=float)) + run.start_ns * 1e-9
        step = np.diff(stamps)
        for k in np.flatnonzero(step > gap_s):
            gaps.append({'bag': str(bag.relative_to(bags_dir)), 'from_s': float(stamps[k]),
                         'to_s': float(stamps[k + 1]), 'gap_ms': float(step[k] * 1e3)})
    return gaps


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='how long, without --during (default 60)')
    parser.add_argument('--during', help='a shell command: probe for as long as it runs')
    parser.add_argument('--threshold-ms', type=float, default=2.0,
                        help='record wake-ups later than this (default 2 ms)')
    parser.add_argument('--priority', default='auto',
                        help=f'SCHED_FIFO priority of the probes, 0-99 or auto ({PROBE_PRIORITY} where permitted)')
    parser.add_argument('--bags', type=Path, help='explain the loop gaps of the bags under this folder')
    parser.add_argument('--gap-ms', type=float, default=20.0, help='loop gaps longer than this (default 20)')
    parser.add_argument('--out', type=Path, help='result JSON (default bench/results/wakeup_latency.json)')
    args = parser.parse_args(argv)
    if args.priority == 'auto':
        priority = permitted_priority()
    elif args.priority.isdigit() and 0 <= int(args.priority) <= 99:
        priority = int(args.priority)
    else:
        parser.error(f'--priority is 0-99 or auto, got {args.priority!r}')
    if args.threshold_ms <= 0:
        parser.error('--threshold-ms must be > 0')

    probe = MachineProbe(priority, args.threshold_ms * 1e-3)
    print(f'probing CPUs {probe.cpus} at {"SCHED_FIFO " + str(priority) if priority else "the normal priority"}, '
          f'wake-ups later than {args.threshold_ms:g} ms'
          + (f', during: {args.during}' if args.during else f', for {args.seconds:g} s'), flush=True)
    command_rc = None
    with probe:
        if args.during:
            command_rc = subprocess.call(args.during, shell=True)
        else:
            time.sleep(args.seconds)  # the probes measure; nothing to wait for
    result = probe.result
    assert result is not None

    print(f'\n{result.duration_s:.0f} s' + (f', the command exited {command_rc}' if args.during else ''))
    print('| CPU | wake-ups | late > 1 ms | > 5 ms | > 20 ms | latest [ms] |\n| --- | --- | --- | --- | --- | --- |')
    for cpu in probe.cpus:
        s = result.per_cpu.get(cpu, {'wakeups': 0, 'max_ms': float('nan'), 'over_ms': {'1': 0, '5': 0, '20': 0}})
        print(f'| {cpu} | {s["wakeups"]} | {s["over_ms"]["1"]} | {s["over_ms"]["5"]} | {s["over_ms"]["20"]} '
              f'| {s["max_ms"]:.1f} |')
    if not priority:
        print('(the probes ran at the normal priority: any busy thread can delay them, so a late wake-up '
              'or a "machine pause" here need not be the machine\'s; SCHED_FIFO needs root or an rtprio limit)')
    pauses = result.pauses
    print(f'machine pauses (every CPU late at once, > {args.threshold_ms:g} ms): {len(pauses)}, '
          f'longest {result.longest_pause_s * 1e3:.1f} ms, {sum(1 for lo, hi in pauses if hi - lo > 0.020)} '
          'over 20 ms')
    doc = {'during': args.during, 'command_rc': command_rc, 'cpus': probe.cpus,
           'machine_pause_max_ms': result.longest_pause_s * 1e3, **result.to_json()}
    if args.bags is not None:
        gaps = loop_gaps(args.bags, args.gap_ms * 1e-3)
        any_late = merge([iv for ivs in result.late.values() for iv in ivs])
        print(f'\nloop gaps over {args.gap_ms:g} ms in {args.bags}: {len(gaps)}')
        if gaps:
            print('| bag | gap [ms] | in a machine pause [ms] | in a late wake-up of any CPU [ms] | residual [ms] |\n'
                  '| --- | --- | --- | --- | --- |')
        for g in gaps:
            window = (g['from_s'], g['to_s'])
            g['machine_pause_ms'] = result.pause_in_s(window) * 1e3
            g['any_cpu_late_ms'] = covered_s(window, any_late) * 1e3
            g['residual_ms'] = g['gap_ms'] - g['machine_pause_ms']
            print(f'| {g["bag"]} | {g["gap_ms"]:.1f} | {g["machine_pause_ms"]:.1f} | {g["any_cpu_late_ms"]:.1f} '
                  f'| {g["residual_ms"]:.1f} |')
        doc['loop_gaps'] = gaps
    doc['machine'] = machine_info()
    path = write_result('wakeup_latency', doc, args.out)
    print(f'\nwrote {path.relative_to(REPO) if path.is_relative_to(REPO) else path}')
    return 0 if command_rc in (None, 0) else 1


if __name__ == '__main__':
    sys.exit(main())
