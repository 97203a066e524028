#!/usr/bin/env python3
"""Closed-loop latency, jitter, loss and CPU of the bench's ROS graph at 1 kHz, in two arrangements.

Not a test. Three parts, in this order (each can be skipped):

1. **Batch staircase** (no ROS): the paper's staircase
   (``deap_sim.closed_loop.PAPER_STAIRCASE``) simulated offline by
   ``deap_sim.closed_loop.simulate`` with the gains of
   ``src/deap_control/config/force_controller.yaml``, both laws; the
   real-time factor is simulated seconds per wall-clock second.
2. **Floor**: the bare rclpy ping-pong of ``bench/ping_pong_floor.py`` (same
   executor, QoS and message types as the loop), once, right before the loop;
   every arrangement's latency is set against it.
3. **The loop**, in each arrangement of ``--arrangement`` (default ``both``),
   one after the other, each on a private ``ROS_DOMAIN_ID`` with the project's
   DDS profile (UDP on localhost, shared memory off), each for ``--duration``
   seconds:

   * ``processes``: ``plant`` (1 kHz), ``load_cell``, ``hv_amplifier``
     (``auto_activate:=true``), ``force_controller`` (its installed YAML) and
     ``recorder`` (``bag:=`` a new folder), each its own process started as
     ``ros2 run`` starts it;
   * ``composed``: ``ros2 run deap_bench bench --controller --recorder``, the
     same five nodes in one process on one EventsExecutor
     (``-p hv_amplifier:auto_activate:=true -p recorder:bag:=...``, the
     controller's YAML as ``--params-file``);
   * then, for ``composed``, a shorter window ``composed_sim``
     (``--sim-bench-duration``): ``bench`` *without* ``--controller`` and
     ``--recorder``, with ``force_controller`` and ``recorder`` as processes of
     their own. The CPU of that ``bench`` process is the composed **simulated
     bench** (plant and both drivers): one executor thread runs all nodes of a
     process, so their CPU cannot be told apart inside the composed process.
     The simulated bench then carries the same load (1 kHz loop, commands, the
     same subscribers: controller, recorder, observer) except that its
     messages to the controller and the recorder leave the process through
     UDP instead of Fast DDS's in-process delivery; the figure errs, if
     anything, high.

   This process is the observer (rclpy, EventsExecutor spun with timeouts,
   raw subscriptions that keep only the arrival time and the bytes, reliable
   with deep queues so that the observer itself loses nothing). Set point
   4.3 N for ``--approach-s``, then 4.0 N; after ``--settle-s`` the
   measurement window of ``--duration`` seconds starts. The set point is sent
   again every second, as an experiment holds one: after a sensor-timeout
   fault (a gap of more than 150 ms in the load cell on a busy machine) the
   controller resumes at the next one; the faults are counted.

Method of the loop's figures (the same in every arrangement):

* **Sensor-to-command latency**: the controller publishes, for each load-cell
  sample, ``/hv_amplifier/command`` and then ``/controller/state`` whose
  header *is* the sample's header. Commands and states are paired in order,
  each pair checked by value (``state.command_v == command.data``, bit for
  bit); the latency of a sample is *command arrival at the observer minus the
  sample's stamp*. The stamp is the load-cell driver's: when the sample was
  taken. With the sim backend that is the plant's own stamp of the bridge
  sample (``deap_msgs/WireSample``, the end of its physics step; a bridge of
  std_msgs/Float64 instead is stamped when it reaches the driver), so the
  figure spans the plant-to-load-cell wire (the simulated ADC), load-cell
  processing and publish, the best-effort hop to the controller, the
  controller's filter, law and publish, and the reliable hop to a subscriber
  of the command, up to that subscriber's callback: the floor's two hops plus
  the wire (composed: the wire and the controller hop stay in the process,
  only the last crosses processes). p50, p99 and max are each also given as a
  ratio to the floor's round trip of the same run. Bias: the arrival time is
  the first statement of the observer's Python callback, so the observer's
  own queueing (it takes ~5 kHz of messages) adds to the figure, as a busy
  ``hv_amplifier`` would for its own copy. One clock (CLOCK_REALTIME) on one
  host: no offset.
* **Period jitter** of ``/load_cell/wrench``: the intervals between
  consecutive header stamps and between consecutive arrivals at the observer;
  the deviation from the nominal 1 ms as p50/p99/max of its absolute value.
  The same for the plant's bridge wire (its timer, seen from outside). The
  **largest loop gap** is the largest of those wrench intervals (stamps and
  arrivals, each reported) in the window.
* **Loss**: per topic, messages arriving within the window against the rate
  (the count in the window is exact to +-1 at its edges); along the chain:
  plant ticks (one bridge sample each; a late tick runs the physics steps
  due and publishes only the last) -> wrenches -> controller states
  (matched to wrenches by stamp: exact) -> commands (paired as above). The
  recorder's own counts (received and DDS SAMPLE_LOST per topic, read from
  the ``deap_bench.recorder_stats`` record of its bag after it stopped) span
  its whole run, not only the window.
* **CPU** of each process: user + system time from ``/proc/<pid>/stat``
  over the window, in % of one core (and the busiest second). The **whole
  graph** is the sum over the arrangement's processes (the observer
  excluded); the **simulated bench** is plant + load_cell + hv_amplifier:
  the sum of those three processes (``processes``), the ``bench`` process of
  the ``composed_sim`` window (``composed``, see above).

``--stages SECONDS`` instead measures each node's CPU as the graph grows
(``loop_graph.run_stages``, separate processes); ``--profile NODE`` runs one
node of the ``processes`` arrangement under cProfile timed by its thread's CPU
time (``loop_graph.profile_child``) and prints the top entries.

The code: this file is the command line; part 1 is ``bench/batch_staircase.py``,
part 2 ``bench/ping_pong_floor.py``, the graph of part 3 (starting a window,
holding the set point, recording) ``bench/loop_graph.py``, and its figures and
targets ``bench/loop_analysis.py``.

Targets (``bench/README.md``), per arrangement: no sample lost (along the
chain, at the rate, and by the recorder); p99 sensor-to-command latency
within 1.5x the floor's; largest loop gap under 20 ms; the whole graph with
controller and recorder within 1.2 cores (120 %); the composed simulated
bench within 0.6 of one core (60 %; for ``processes`` only shown); and, for
``processes``, every node under 30 % of one core. JSON to
``bench/results/closed_loop_latency.json``: ``arrangements.<name>``, each
with ``targets.<key>`` = ``{figure, value, fmt, target, met}`` as
``bench/common.py targets`` prints them.

Usage:
    scripts/in-env python bench/closed_loop_latency.py [--duration 60] [--floor-duration 20]
        [--arrangement processes|composed|both] [--sim-bench-duration S]
        [--no-floor] [--no-batch] [--no-loop] [--wait-load 1.5] [--keep-bags] [--thread-priority 50]
    scripts/in-env python bench/closed_loop_latency.py --no-batch --no-floor --stages 15
    scripts/in-env python bench/closed_loop_latency.py --no-batch --no-floor --profile load_cell
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from batch_staircase import batch_staircase, print_batch
from common import RESULTS_DIR, wait_for_quiet_machine, write_result
from loop_analysis import (
    MAX_GRAPH_CPU_PCT,
    MAX_LATENCY_RATIO,
    MAX_LOOP_GAP_MS,
    MAX_NODE_CPU_PCT,
    MAX_SIM_BENCH_CPU_PCT,
    RATE_HZ,
    analyse,
    attach_simulated_bench,
    print_comparison,
    print_loop,
)
from loop_graph import ARRANGEMENTS, NODES, WINDOWS, profile_child, run_loop, run_stages


def print_profile(path: Path, top: int = 25) -> list[str]:
    """The ``top`` entries of a cProfile file by own time, as printed lines."""
    import io
    import pstats
    buf = io.StringIO()
    pstats.Stats(str(path), stream=buf).strip_dirs().sort_stats('tottime').print_stats(top)
    text = buf.getvalue()
    print(text)
    return text.splitlines()


def run_arrangements(chosen: list[str], args: argparse.Namespace, floor: dict[str, Any] | None,
                     sim_s: float, profile_dir: Path | None) -> dict[str, dict[str, Any]]:
    """Measure each arrangement in ``chosen`` (and ``composed_sim`` after ``composed``); the analyses."""
    def window(name: str, duration_s: float) -> dict[str, Any]:
        print(f'[{name}] {WINDOWS[name]}: {duration_s:g} s (load average {os.getloadavg()[0]:.2f})', flush=True)
        data = run_loop(duration_s, approach_n=args.approach_n, hold_n=args.setpoint_n,
                        approach_s=args.approach_s, settle_s=args.settle_s, window=name,
                        log_dir=args.log_dir / name if args.log_dir else None,
                        profile=args.profile if name == 'processes' else None, profile_dir=profile_dir,
                        keep_bag=args.keep_bags, thread_priority=args.thread_priority)
        r = analyse(data, floor)
        r['setpoints_n'] = {'approach': args.approach_n, 'hold': args.setpoint_n}
        return r

    out: dict[str, dict[str, Any]] = {}
    for name in chosen:
        out[name] = window(name, args.duration)
        if name == 'composed' and sim_s > 0:
            sim = window('composed_sim', sim_s)
            print_loop(sim)
            attach_simulated_bench(out[name], sim)
            out[name]['simulated_bench_window'] = sim
        print_loop(out[name])
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    p.add_argument('--duration', type=float, default=60.0, help='measured seconds of the loop (default 60)')
    p.add_argument('--floor-duration', type=float, default=20.0, help='seconds of the ping-pong floor (default 20)')
    p.add_argument('--approach-n', type=float, default=4.3, help='first set point (default 4.3 N)')
    p.add_argument('--setpoint-n', type=float, default=4.0, help='held set point (default 4.0 N)')
    p.add_argument('--approach-s', type=float, default=3.0, help='seconds at the first set point (default 3)')
    p.add_argument('--settle-s', type=float, default=2.0, help='seconds at the held set point before '
                   'measuring (default 2)')
    p.add_argument('--no-batch', action='store_true', help='skip the batch staircase')
    p.add_argument('--no-floor', action='store_true', help='skip the ping-pong floor')
    p.add_argument('--no-loop', action='store_true', help='skip the ROS graph')
    p.add_argument('--arrangement', choices=(*ARRANGEMENTS, 'both'), default='both',
                   help='the graph as one process per node, as the composed bench, or both, one after '
                        'the other (default both)')
    p.add_argument('--sim-bench-duration', type=float, default=None, metavar='SECONDS',
                   help="seconds of the composed_sim window that measures the composed simulated bench's "
                        'CPU (default: --duration, at most 20; 0 = skip)')
    p.add_argument('--thread-priority', type=int, default=0, metavar='N',
                   help='SCHED_FIFO priority of the loop nodes (thread_priority; the recorder 10 '
                        'lower), as on a lab PC; default 0, the normal scheduler')
    p.add_argument('--keep-bags', action='store_true', help="keep the recorder's bags (in the log folder)")
    p.add_argument('--wait-load', type=float, default=None, metavar='LOAD',
                   help='first wait (up to --wait-max-s) until the 1-minute load average is below LOAD')
    p.add_argument('--wait-max-s', type=float, default=2400.0)
    p.add_argument('--stages', type=float, default=None, metavar='SECONDS',
                   help='instead: CPU of each node as the graph grows, SECONDS per stage')
    p.add_argument('--profile', choices=sorted(NODES), default=None,
                   help='run this node under cProfile, in the processes arrangement only (the figures '
                        'of such a run are not for reporting); the profile goes to '
                        'bench/results/profiles/<node>.prof')
    p.add_argument('--log-dir', type=Path, default=None, help="the nodes' logs (default a folder in /tmp)")
    p.add_argument('--out', type=Path, default=None,
                   help='JSON output (default bench/results/closed_loop_latency.json)')
    return p


def _result_head(thread_priority: int) -> dict[str, Any]:
    """The JSON's first keys: the rate, the scheduling and the targets."""
    return {'rate_hz': RATE_HZ,
            'scheduling': (f'SCHED_FIFO {thread_priority} for the loop nodes, '
                           f'{max(thread_priority - 10, 1)} for the recorder'
                           if thread_priority else 'the normal scheduler'),
            'targets_spec': {'lost_samples': 0, 'p99_latency_ratio_max': MAX_LATENCY_RATIO,
                             'largest_loop_gap_ms_max': MAX_LOOP_GAP_MS,
                             'composed_simulated_bench_cpu_pct_max': MAX_SIM_BENCH_CPU_PCT,
                             'whole_graph_cpu_pct_max': MAX_GRAPH_CPU_PCT,
                             'node_cpu_pct_max (processes)': MAX_NODE_CPU_PCT}}


def _loop(args: argparse.Namespace, floor: dict[str, Any] | None, result: dict[str, Any]) -> str:
    """Part 3 (or ``--stages``) into ``result``; the result's name."""
    if args.stages is not None:
        print(f'CPU % of one core per node as the graph grows ({args.stages:g} s per stage):')
        result['stages'] = run_stages(args.stages, hold_n=args.setpoint_n,
                                      log_dir=args.log_dir / 'stages' if args.log_dir else None,
                                      thread_priority=args.thread_priority)
        return 'closed_loop_cpu_stages'
    if args.no_loop:
        return 'closed_loop_latency'
    profile_dir = RESULTS_DIR / 'profiles' if args.profile else None
    chosen = ['processes'] if args.profile else (
        list(ARRANGEMENTS) if args.arrangement == 'both' else [args.arrangement])
    sim_s = min(args.duration, 20.0) if args.sim_bench_duration is None else args.sim_bench_duration
    result['arrangements'] = run_arrangements(chosen, args, floor, sim_s, profile_dir)
    if len(result['arrangements']) > 1:
        print_comparison(result['arrangements'])
    if not args.profile:
        return 'closed_loop_latency'
    prof = profile_dir / f'{args.profile}.prof'
    if prof.is_file():
        print(f'profile of {args.profile} ({prof}), by own time:')
        result['profile'] = {'node': args.profile, 'path': str(prof), 'top': print_profile(prof)}
    else:
        print(f'no profile written at {prof}')
    return f'closed_loop_profile_{args.profile}'


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['--profile-child']:  # a node started by loop_graph.start_node(profile_dir=...)
        return profile_child(Path(argv[1]), argv[2], argv[3:])
    args = p.parse_args(argv)
    if args.duration <= 0 or args.floor_duration <= 0:
        p.error('--duration and --floor-duration must be > 0')
    if args.sim_bench_duration is not None and args.sim_bench_duration < 0:
        p.error('--sim-bench-duration must be >= 0')
    if not 0 <= args.thread_priority <= 99:
        p.error('--thread-priority must be 0-99')
    result = _result_head(args.thread_priority)
    if not args.no_batch:
        result['batch_staircase'] = batch_staircase()
        print_batch(result['batch_staircase'])
    if args.wait_load is not None:
        result['load_average_1min_before_waiting'] = os.getloadavg()[0]
        wait_for_quiet_machine(args.wait_load, max_wait_s=args.wait_max_s)
    floor = None
    if not args.no_floor:
        from ping_pong_floor import print_floor, run_floor
        floor = run_floor(args.floor_duration, RATE_HZ, log_dir=args.log_dir / 'floor' if args.log_dir else None)
        result['floor'] = floor
        print_floor(floor)
    name = _loop(args, floor, result)
    print(f'wrote {write_result(name, result, args.out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
