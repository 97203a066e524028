#!/usr/bin/env python3
"""Benchmark: what one 1 kHz message costs an rclpy process here, taken as objects or raw.

Not a test. One process, one node, one EventsExecutor spun with timeouts (as
``deap_common.rosutil.spin`` does), a 1 kHz timer that publishes a
``geometry_msgs/WrenchStamped`` as the load cell does, and, per case, a
subscription to it in the same process:

* ``timer``: the timer alone (what an event costs before any message);
* ``publish``: the timer publishing, nobody subscribed;
* ``objects``: publishing, and subscribed the usual way (rclpy builds the
  message's Python objects for every sample);
* ``raw``: publishing, and subscribed raw, the few numbers read with
  ``deap_common.cdr`` (``rosutil.subscribe_decoded``, what the loop's nodes do).

Each case runs in a fresh process for ``--seconds`` after a 1.5 s warm-up;
its CPU (user + system, of every thread) is divided by the wall time. The
differences are the figures: a subscription's cost either way, and what the
raw path saves at 1 kHz.

Usage:
    scripts/in-env python bench/subscription_cost.py [--seconds 8] [--repeats 2] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine_info, write_result

CASES = ('timer', 'publish', 'objects', 'raw')
TOPIC = '/bench/subscription_cost'


def _run_case(case: str, seconds: float) -> dict:
    """In a child process: one case; returns CPU as a fraction of a core and the counts."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.experimental import EventsExecutor

    from deap_common import rosutil

    rclpy.init()
    node = rclpy.create_node('bench_subscription_cost')
    publisher = node.create_publisher(WrenchStamped, TOPIC, rosutil.SENSOR_PUB_QOS)
    received = [0]

    def count(_msg) -> None:
        received[0] += 1

    if case == 'objects':
        node.create_subscription(WrenchStamped, TOPIC, count, rosutil.SENSOR_SUB_QOS)
    elif case == 'raw':
        rosutil.subscribe_decoded(node, WrenchStamped, TOPIC, count, rosutil.SENSOR_SUB_QOS)
    msg = WrenchStamped()
    msg.header.frame_id = 'load_cell'
    sent = [0]

    def tick() -> None:
        if case == 'timer':
            return
        msg.wrench.force.y = 3.0 + (sent[0] % 7) * 1e-3
        publisher.publish(msg)
        sent[0] += 1

    node.create_timer(1e-3, tick)
    executor = EventsExecutor()
    executor.add_node(node)

    def spin(duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)

    spin(1.5)
    before, start = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
    sent0, received0 = sent[0], received[0]
    spin(seconds)
    after, wall_s = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - start
    cpu_s = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.shutdown()
    return {'cpu_core': cpu_s / wall_s, 'sent_per_s': (sent[0] - sent0) / wall_s,
            'received_per_s': (received[0] - received0) / wall_s}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--out', type=Path)
    parser.add_argument('--case', choices=CASES, help=argparse.SUPPRESS)  # the child's part
    args = parser.parse_args(argv)
    if args.case:
        print(json.dumps(_run_case(args.case, args.seconds)))
        return 0
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('BENCH_DOMAIN_ID', '231'))
    runs: dict[str, list[dict]] = {case: [] for case in CASES}
    for _ in range(args.repeats):
        for case in CASES:
            out = subprocess.run([sys.executable, __file__, '--case', case, '--seconds',
                                  str(args.seconds)], env=env, check=True, capture_output=True,
                                 text=True, timeout=args.seconds + 60).stdout
            runs[case].append(json.loads(out.strip().splitlines()[-1]))
    cpu = {case: statistics.median(r['cpu_core'] for r in runs[case]) for case in CASES}
    result = {
        'machine': machine_info(),
        'seconds': args.seconds, 'repeats': args.repeats,
        'cases': runs,
        'cpu_core_median': cpu,
        'publish_core_per_khz': cpu['publish'] - cpu['timer'],
        'subscription_objects_core_per_khz': cpu['objects'] - cpu['publish'],
        'subscription_raw_core_per_khz': cpu['raw'] - cpu['publish'],
    }
    for case in CASES:
        received = statistics.median(r['received_per_s'] for r in runs[case])
        print(f'{case:8s} {cpu[case] * 100:5.1f} % of a core   ({received:6.0f} msg/s received)')
    print(f'a 1 kHz subscription: {result["subscription_objects_core_per_khz"] * 100:.1f} % of a '
          f'core as objects, {result["subscription_raw_core_per_khz"] * 100:.1f} % raw; a 1 kHz '
          f'publish {result["publish_core_per_khz"] * 100:.1f} %, a 1 kHz timer '
          f'{cpu["timer"] * 100:.1f} %')
    path = write_result('subscription_cost', result, args.out)
    print(f'written {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
