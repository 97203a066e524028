#!/usr/bin/env python3
"""A soak run: the composed simulated bench with its controller and recorder, for hours.

``ros2 run deap_bench bench --controller --recorder`` holds a repeating staircase of set
points (:data:`LEVELS_N`, one level every ``--step-s``) with the nonlinear law (:data:`LAW`:
the paper's PID rings at 3.4 N and below, and the HV driver's oscillation detector latches
it, as in the demo) for ``--duration`` seconds; the
recorder splits its bag every ``--split-s`` (``max_bag_duration``). Every ``--sample-s`` the
benchmark samples the bench process's CPU and resident memory; at the end it reads the
split bag back, one batch at a time, and reports:

* the samples lost per 1 kHz stamped topic (``/load_cell/wrench``, ``/controller/state``):
  the gaps of their header stamps, in sample periods, less one each;
* the largest loop gap (between consecutive load-cell stamps) in each hour, and how many
  gaps exceed 10, 20 and 100 ms;
* how long the amplifier was not live while the run held the staircase, from its arming at
  the start to the ramp down at the end (``/controller/state``'s ``actuator_live``: an HV
  fault latched, a breakdown), and the controller faulted (its ``fault``: a stale load cell);
* CPU (% of a core) and memory over time, and their slopes (a leak shows as a slope of the
  memory, per hour);
* the bag's size and files.

JSON to ``--out`` (default ``bench/results/soak.json``). A figure, no target: a slope of the
memory, samples lost, or a loop gap over 20 ms is what it is there to show.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import bench_observer, cpu_seconds, machine_info, write_result
from loop_graph import node_config

from deap_bench.starter import SIM_BENCH_NODES, BenchConfig, BenchStarter

#: The staircase the bench holds, over and over [N] (the paper's levels, 4.3 to 3.1 N and back).
LEVELS_N = (4.3, 4.0, 3.7, 3.4, 3.1, 3.4, 3.7, 4.0)
#: The law that holds them.
LAW = 'nonlinear'
#: The memory's slope is also given from this far into the run [s].
WARMUP_S = 600.0
#: Loop gaps counted by length [ms].
GAP_THRESHOLDS_MS = (10, 20, 100)
#: The 1 kHz topics whose header stamps give the samples lost, and their period [s].
STAMPED = {'/load_cell/wrench': 1e-3, '/controller/state': 1e-3}


def rss_bytes(pid: int) -> int:
    """Resident memory of process ``pid`` [bytes]."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    return 0


def slope_per_hour(t_s: list[float], values: list[float]) -> float:
    """Least-squares slope of ``values`` against ``t_s``, per hour (NaN with fewer than 3 points)."""
    n = len(t_s)
    if n < 3:
        return math.nan
    mt, mv = sum(t_s) / n, sum(values) / n
    var = sum((t - mt) ** 2 for t in t_s)
    return 3600.0 * sum((t - mt) * (v - mv) for t, v in zip(t_s, values)) / var if var > 0 else math.nan


def run_bench(bag: Path, duration_s: float, step_s: float, split_s: float, sample_s: float) -> dict[str, Any]:
    """Run the soak; the samples of the bench process taken during it."""
    from std_msgs.msg import Float64

    from deap_common import rosutil
    nodes = {name: node_config(name) for name in SIM_BENCH_NODES}
    nodes['force_controller'] = node_config('force_controller', params={'controller_type': LAW})
    nodes['recorder'] = node_config('recorder', params={'bag': str(bag), 'max_bag_duration': float(split_s)})
    with BenchStarter() as starter:
        observer = bench_observer('soak_observer', starter.domain_id)
        try:
            setpoint = observer.node.create_publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
            bench = starter.start_bench(BenchConfig(composed=True, controller=True, recorder=True,
                                                    nodes=nodes))['plant']
            observer.wait_until(lambda: setpoint.get_subscription_count() >= 1, 120.0,
                                'the controller listening', alive=starter.check_alive)
            samples: list[dict[str, float]] = []
            start = time.monotonic()
            last = (start, cpu_seconds(bench.pid))

            def every() -> None:
                nonlocal last
                now = time.monotonic()
                level = LEVELS_N[int((now - start) // step_s) % len(LEVELS_N)]
                setpoint.publish(Float64(data=level))
                if now - last[0] >= sample_s:
                    cpu = cpu_seconds(bench.pid)
                    samples.append({'t_s': now - start, 'cpu_pct': 100.0 * (cpu - last[1]) / (now - last[0]),
                                    'rss_bytes': float(rss_bytes(bench.pid))})
                    last = (now, cpu)
                    starter.check_alive()
            observer.spin_for(duration_s, every=every)
        finally:
            observer.close()
    return {'samples': samples}


def read_back(bag: Path) -> dict[str, Any]:
    """Samples lost per stamped topic, the loop gaps, and the samples the amplifier was not live
    and the controller faulted, from the split bag."""
    import numpy as np

    from deap_bag.columnar import STAMP_FIELDS, header_stamp_ns
    from deap_bag.reader import BagReader
    lost = dict.fromkeys(STAMPED, 0)
    counts = dict.fromkeys(STAMPED, 0)
    previous: dict[str, int] = {}
    gaps_by_hour: dict[int, float] = {}
    gaps_over = dict.fromkeys(GAP_THRESHOLDS_MS, 0)
    faulted = 0
    not_live_ns: list[Any] = []               # stamps of the controller's states saying so
    live_span = (2 ** 63, -1)                 # the first and the last live one
    first_ns: int | None = None
    fields = {topic: list(STAMP_FIELDS) for topic in STAMPED}
    fields['/controller/state'] += ['actuator_live', 'fault']
    with BagReader(bag) as reader:
        files = [f.name for f in reader.files]
        for batch in reader.column_batches(STAMPED, fields):
            for topic, cols in batch.items():
                ns = header_stamp_ns(cols.fields)
                if topic == '/controller/state':
                    live = np.asarray(cols.fields['actuator_live'], dtype=bool)
                    if live.any():
                        live_span = (min(live_span[0], int(ns[live].min())), max(live_span[1], int(ns[live].max())))
                    not_live_ns.append(ns[~live])
                    faulted += int(np.count_nonzero(np.asarray(cols.fields['fault'], dtype=bool)))
                ns.sort()
                if topic in previous:
                    ns_all = [previous[topic], *ns.tolist()]
                else:
                    ns_all = ns.tolist()
                first_ns = ns_all[0] if first_ns is None else min(first_ns, ns_all[0])
                period_ns = STAMPED[topic] * 1e9
                for a, b in zip(ns_all, ns_all[1:]):
                    gap = b - a
                    if gap > 1.5 * period_ns:
                        lost[topic] += round(gap / period_ns) - 1
                    if topic == '/load_cell/wrench':
                        hour = int((a - first_ns) // 3_600_000_000_000)
                        gaps_by_hour[hour] = max(gaps_by_hour.get(hour, 0.0), gap * 1e-6)
                        for threshold in GAP_THRESHOLDS_MS:
                            gaps_over[threshold] += gap * 1e-6 > threshold
                counts[topic] += len(ns)
                previous[topic] = ns_all[-1]
    # the hold: from the amplifier's arming at the start to the bench's ramp down at the end
    not_live_ns_all = np.concatenate(not_live_ns) if not_live_ns else np.zeros(0, dtype=np.int64)
    not_live = int(np.count_nonzero((not_live_ns_all > live_span[0]) & (not_live_ns_all < live_span[1])))
    return {'files': files, 'messages': counts, 'lost_samples': lost,
            'largest_loop_gap_ms_per_hour': [gaps_by_hour[h] for h in sorted(gaps_by_hour)],
            'loop_gaps_over_ms': gaps_over, 'not_live_samples': not_live, 'controller_fault_samples': faulted,
            'bag_bytes': sum(f.stat().st_size for f in bag.iterdir())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, default=3600.0, help='seconds to run (default 3600)')
    p.add_argument('--step-s', type=float, default=10.0, help='seconds per level of the staircase (default 10)')
    p.add_argument('--split-s', type=float, default=600.0, help="the recorder's max_bag_duration [s] (default 600)")
    p.add_argument('--sample-s', type=float, default=10.0, help='seconds between CPU and memory samples (default 10)')
    p.add_argument('--keep-bag', type=Path, default=None, help='record into this folder and keep it')
    p.add_argument('--out', type=Path, default=None)
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix='deap_soak_'))
    bag = args.keep_bag or tmp / 'soak'
    try:
        run = run_bench(bag, args.duration, args.step_s, args.split_s, args.sample_s)
        back = read_back(bag)
    finally:
        if args.keep_bag is None:
            shutil.rmtree(tmp, ignore_errors=True)
    samples = run['samples']
    t = [s['t_s'] for s in samples]
    result = {'duration_s': args.duration, 'step_s': args.step_s, 'split_s': args.split_s, **back,
              'bench_process': {'samples': samples,
                                'cpu_pct_mean': sum(s['cpu_pct'] for s in samples) / max(len(samples), 1),
                                'cpu_pct_slope_per_hour': slope_per_hour(t, [s['cpu_pct'] for s in samples]),
                                'rss_mb_first': samples[0]['rss_bytes'] / 1e6 if samples else math.nan,
                                'rss_mb_last': samples[-1]['rss_bytes'] / 1e6 if samples else math.nan,
                                'rss_mb_slope_per_hour': slope_per_hour(t, [s['rss_bytes'] / 1e6 for s in samples]),
                                # after the start-up's growth (the allocator's arenas, the first file)
                                'rss_mb_slope_per_hour_after_warmup_s': WARMUP_S,
                                'rss_mb_slope_per_hour_after_warmup': slope_per_hour(
                                    [s['t_s'] for s in samples if s['t_s'] >= WARMUP_S],
                                    [s['rss_bytes'] / 1e6 for s in samples if s['t_s'] >= WARMUP_S])},
              'machine': machine_info()}
    b = result['bench_process']
    print(f"soak {args.duration:.0f} s: {len(back['files'])} files, {back['bag_bytes'] / 1e9:.2f} GB; "
          f"lost samples {back['lost_samples']}; largest loop gap per hour "
          f"{[round(g, 1) for g in back['largest_loop_gap_ms_per_hour']]} ms (gaps over "
          f"{', '.join(f'{k} ms: {v}' for k, v in back['loop_gaps_over_ms'].items())}); amplifier not live "
          f"{back['not_live_samples'] / 1000:.3f} s, controller faulted "
          f"{back['controller_fault_samples'] / 1000:.3f} s ({LAW}); bench CPU {b['cpu_pct_mean']:.0f} % "
          f"(slope {b['cpu_pct_slope_per_hour']:+.1f} points/h), memory {b['rss_mb_first']:.0f} -> "
          f"{b['rss_mb_last']:.0f} MB (slope {b['rss_mb_slope_per_hour']:+.1f} MB/h; after {WARMUP_S:.0f} s "
          f"{b['rss_mb_slope_per_hour_after_warmup']:+.1f} MB/h)")
    print(f'wrote {write_result("soak", result, args.out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
