#!/usr/bin/env python3
"""The HIL loop side by side with the simulated bench: latency, samples lost, sampler jitter, speed.

Not a test. Two windows in one run, one after the other, each on a leased ``ROS_DOMAIN_ID``
with the project's DDS profile, each holding 4.0 N with the default PID for ``--duration``
seconds after ``--settle-s``:

* ``sim``: ``ros2 run deap_bench bench --controller`` (the composed simulated bench, its HV
  driver with ``auto_activate:=true``);
* ``hil``: ``ros2 run deap_bench hil --controller`` (the firmware in simavr with the film,
  and ``bench --hardware`` on its ptys), activated through ``/hv_amplifier/change_state`` as
  ``ros2 lifecycle set`` does (a serial amplifier is never activated automatically).

This process is the observer (``bench/common.py``'s, raw subscriptions that keep the arrival
time). Per window:

* **sensor-to-command latency**: the arrival here of each ``/hv_amplifier/command`` minus the
  stamp of the load-cell sample it answers (``/controller/state`` carries that sample's
  header; states and commands paired in order and by value, ``loop_analysis.pair_commands``).
  On the simulated bench the stamp is the plant's step; in HIL it is the board's ``t_us``
  put on the host's clock by the load cell's board clock, so the figure spans the board's
  UART, the pty and the serial driver as well;
* **samples lost**: missing 1 ms steps between consecutive ``/load_cell/wrench`` stamps;
* **the board's sampler jitter**: the intervals between those stamps minus 1 ms (in HIL the
  board's own clock, simulated);
* **simulated / wall time**: the stamps' span over the arrivals' span (1.0: real time);
* **CPU** of each process of the window (for HIL: ``hil``, the harness ``deap_sim``, ``bench``).

Targets: 0 samples lost in HIL, its latency p99 within 2x the simulated bench's.

Usage:
    scripts/in-env python bench/hil_loop.py [--duration 20] [--settle-s 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import CpuMeter, bench_observer, fmt_ms, summary, write_result
from loop_analysis import pair_commands, stamp_ns

from deap_bench.starter import BenchStarter
from deap_common import rosutil

HOLD_N = 4.0
PERIOD_NS = 1_000_000
#: Latency p99 of HIL against the simulated bench's (the issue's target).
MAX_P99_RATIO = 2.0


def _start(starter: BenchStarter, window: str) -> tuple[Any, dict[str, int]]:
    """The window's processes; the pids to meter."""
    if window == 'sim':
        bench = starter.run('deap_bench', 'bench', '--controller', name='bench',
                            params={'hv_amplifier:auto_activate': True})
        return bench, {'bench': bench.pid}
    hil = starter.run('deap_bench', 'hil', '--controller', '--link-dir', str(starter.log_dir / 'dev'), name='hil')
    hil.wait_output('the bench runs as process', timeout=60.0)
    bench_pid = int(re.search(r'the bench runs as process (\d+)', hil.output()).group(1))
    harness = subprocess.run(['pgrep', '-P', str(hil.pid), '-x', 'deap_sim'], capture_output=True, text=True)
    pids = {'hil': hil.pid, 'bench': bench_pid}
    if harness.stdout.split():
        pids['deap_sim'] = int(harness.stdout.split()[0])
    return hil, pids


def run_window(window: str, duration_s: float, settle_s: float, log_dir: Path | None) -> dict[str, Any]:
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    from deap_msgs.msg import ControllerState
    with BenchStarter(log_dir / window if log_dir else None) as starter, \
            bench_observer(f'hil_loop_{window}', starter.domain_id) as observer:
        wrench = observer.record(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
        states = observer.record(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
        commands = observer.record(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
        _process, pids = _start(starter, window)
        setpoint = observer.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
        observer.wait_for_subscribers(setpoint, 1, timeout_s=60.0)
        observer.wait_until(lambda: len(wrench) > 500, 60.0, 'the load cell streaming')
        if window == 'hil':
            if not observer.activate('/hv_amplifier', attempts=10):
                raise RuntimeError('the HV driver refused activation 10 times')
        setpoint.publish(Float64(data=HOLD_N))
        observer.spin_for(settle_s, every=lambda: setpoint.publish(Float64(data=HOLD_N)))
        for rec in (wrench, states, commands):
            rec.clear()
        meter = CpuMeter(pids)
        meter.start()
        observer.spin_for(duration_s, every=meter.sample)
        cpu = meter.stop()
        return _analyse(window, wrench, states, commands, cpu)


def _analyse(window: str, wrench: Any, states: Any, commands: Any, cpu: dict[str, Any]) -> dict[str, Any]:
    import numpy as np
    w = wrench.messages()
    stamps = np.array([stamp_ns(m.header) for m in w], dtype=np.int64)
    steps = np.rint(np.diff(stamps) / PERIOD_NS).astype(np.int64) if stamps.size > 1 else np.array([], np.int64)
    lost = int(np.sum(np.clip(steps - 1, 0, None)))
    deviation_ms = np.abs(np.diff(stamps) * 1e-6 - 1.0) if stamps.size > 1 else []
    arrivals = np.array(wrench.arrival_ns, dtype=np.int64)
    speed = (float(stamps[-1] - stamps[0]) / float(arrivals[-1] - arrivals[0])
             if stamps.size > 1 and arrivals[-1] > arrivals[0] else math.nan)
    s, c = states.messages(), commands.messages()
    pairs, unpaired = pair_commands(s, c, state_arrivals_ns=states.arrival_ns,
                                    command_arrivals_ns=commands.arrival_ns)
    latency_ms = [(commands.arrival_ns[j] - stamp_ns(s[i].header)) * 1e-6 for i, j in pairs]
    forces = np.array([m.wrench.force.y for m in w])
    return {'window': window, 'samples': int(stamps.size), 'samples_lost': lost,
            'sampler_deviation_ms': summary(deviation_ms), 'sim_over_wall': speed,
            'latency_ms': summary(latency_ms), 'unpaired_states': unpaired,
            'force_mean_n': float(forces.mean()) if forces.size else math.nan,
            'force_std_n': float(forces.std()) if forces.size else math.nan,
            'cpu': cpu}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, default=20.0, help='seconds measured per window')
    p.add_argument('--settle-s', type=float, default=3.0, help='seconds held before measuring')
    p.add_argument('--log-dir', type=Path, help="keep the processes' logs here")
    p.add_argument('--out', type=Path, help='the JSON result (default bench/results/hil_loop.json)')
    args = p.parse_args()
    result: dict[str, Any] = {}
    for window in ('sim', 'hil'):
        r = run_window(window, args.duration, args.settle_s, args.log_dir)
        result[window] = r
        cpu = ', '.join(f'{name} {v["mean_pct"]:.0f} %' for name, v in r['cpu'].items())
        print(f'{window}: latency {fmt_ms(r["latency_ms"])} ({r["latency_ms"]["n"]} commands, '
              f'{r["unpaired_states"]} states unpaired); {r["samples"]} samples, {r["samples_lost"]} lost; '
              f'sampler |interval - 1 ms| p99 {r["sampler_deviation_ms"]["p99"]:.3f} / max '
              f'{r["sampler_deviation_ms"]["max"]:.3f} ms; simulated/wall {r["sim_over_wall"]:.3f}; '
              f'force {r["force_mean_n"]:.4f} +- {r["force_std_n"]:.4f} N; CPU {cpu}')
    ratio = result['hil']['latency_ms']['p99'] / result['sim']['latency_ms']['p99']
    result['targets'] = {'hil_samples_lost': {'value': result['hil']['samples_lost'], 'target': 0,
                                              'met': result['hil']['samples_lost'] == 0},
                         'hil_p99_over_sim_p99': {'value': ratio, 'target': MAX_P99_RATIO,
                                                  'met': ratio <= MAX_P99_RATIO}}
    print(f'targets: HIL samples lost {result["hil"]["samples_lost"]} (target 0); latency p99 HIL/sim '
          f'{ratio:.2f}x (target <= {MAX_P99_RATIO:g}x)')
    print(f'wrote {write_result("hil_loop", result, args.out)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
