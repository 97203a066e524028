#!/usr/bin/env python3
"""The latency floor of this machine's rclpy: a bare two-process ping-pong at 1 kHz.

Not a test. What the closed-loop benchmark (``bench/closed_loop_latency.py``)
compares its latency with: the same rclpy, the same executor (the
EventsExecutor, spun with timeouts), the same QoS and message types as the
bench's loop, and nothing else.

* The **pinger** (this process) publishes ``geometry_msgs/WrenchStamped`` on
  ``/bench/ping`` from a 1 kHz timer, as the load cell publishes its wrench:
  publisher reliable (``SENSOR_PUB_QOS``), stamped with the system clock just
  before ``publish``, the sequence number in ``force.y``.
* The **ponger** (a second process, started like a node) subscribes it
  best-effort (``SENSOR_SUB_QOS``) and raw (``rosutil.subscribe_decoded``), as the
  controller subscribes the load cell,
  notes the one-way latency (arrival minus stamp, one clock on one host) and
  answers at once with ``std_msgs/Float64`` (the sequence number) on
  ``/bench/pong``, reliable both sides (``RELIABLE_QOS``, as the controller's
  command).
* The pinger takes the arrival time of each pong first thing in its (raw)
  callback: the round trip.

Figures: one-way ping latency, round trip (two hops: the same path shape as the
loop's sensor-to-command latency, load cell -> controller -> subscriber), half
the round trip, pings or pongs lost, CPU % of both processes (a bare 1 kHz
subscriber-publisher: the CPU floor of a node). JSON to
``bench/results/ping_pong_floor.json``.

Usage:
    scripts/in-env python bench/ping_pong_floor.py [--duration 20] [--rate-hz 1000]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import CpuMeter, bench_observer, fmt_ms, summary, write_result

from deap_bench.starter import BenchStarter

PING_TOPIC = '/bench/ping'
PONG_TOPIC = '/bench/pong'


# ---------------------------------------------------------------------- ponger (child process)
def ponger_main(out_path: Path) -> int:
    """The ponger process: answer every ping; write ``[[seq, one_way_ns], ...]`` at exit."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from deap_common import rosutil
    from deap_common.scheduling import THREAD_PRIORITY_PARAM

    class Ponger(Node):
        def __init__(self) -> None:
            super().__init__('bench_ponger')
            # scheduled as the controller is (thread_priority, deap_common.scheduling)
            rosutil.ParameterBinding(self, (THREAD_PRIORITY_PARAM,))
            self.samples: list[tuple[int, int]] = []
            self._pub = self.create_publisher(Float64, PONG_TOPIC, rosutil.RELIABLE_QOS)
            # taken raw and decoded, as the controller takes the load cell (deap_common.cdr)
            rosutil.subscribe_decoded(self, WrenchStamped, PING_TOPIC, self._on_ping,
                                      rosutil.SENSOR_SUB_QOS)

        def _on_ping(self, msg) -> None:
            arrival_ns = time.time_ns()
            self._pub.publish(Float64(data=msg.force_y_n))
            self.samples.append((int(msg.force_y_n),
                                 arrival_ns - (msg.sec * 1_000_000_000 + msg.nanosec)))

        def destroy_node(self) -> None:
            out_path.write_text(json.dumps(self.samples), encoding='utf-8')
            super().destroy_node()

    return rosutil.run(Ponger, None)


# ---------------------------------------------------------------------- pinger (this process)
@dataclass
class PingWindow:
    """What the pinger saw: its pings' send times, the window's pings, the pongs, the ponger's one-way times."""

    sent_ns: list[int]
    first_seq: int
    last_seq: int  # pings [first_seq, last_seq) are the window
    pongs: list[Any]
    pong_arrival_ns: list[int]
    one_way_ns: dict[int, int]
    cpu: dict[str, dict[str, float]]


def _ping(starter: BenchStarter, duration_s: float, rate_hz: float, warmup_s: float, say: Any) -> PingWindow:
    """Start the ponger, ping it at ``rate_hz`` for ``warmup_s`` + ``duration_s``, collect both sides."""
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    from deap_common import rosutil
    out_path = starter.log_dir / 'ponger_samples.json'
    observer = bench_observer('bench_pinger', starter.domain_id)
    try:
        pong = observer.record(Float64, PONG_TOPIC, rosutil.RELIABLE_QOS)
        ping_pub = observer.publisher(WrenchStamped, PING_TOPIC, rosutil.SENSOR_PUB_QOS)
        ponger = starter.start([sys.executable, str(Path(__file__).resolve()), '--ponger', str(out_path)],
                               name='ponger')
        observer.wait_until(lambda: ping_pub.get_subscription_count() >= 1
                            and observer.node.count_publishers(PONG_TOPIC) >= 1, 30.0,
                            'the ponger', alive=starter.check_alive)
        sent_ns: list[int] = []
        msg = WrenchStamped()

        def ping() -> None:
            seq = len(sent_ns)
            msg.wrench.force.y = float(seq)
            now_ns = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
            sent_ns.append(now_ns)
            ping_pub.publish(msg)

        timer = observer.node.create_timer(1.0 / rate_hz, ping)
        observer.spin_for(warmup_s)
        cpu = CpuMeter({'pinger': os.getpid(), 'ponger': ponger.pid})
        first_seq = len(sent_ns)
        cpu.start()
        observer.spin_for(duration_s, every=cpu.sample)
        cpu_result = cpu.stop()
        last_seq = len(sent_ns)
        timer.cancel()
        observer.spin_for(0.5)  # the last pongs
        pongs, pong_arrival = pong.messages(), pong.arrival_ns
    finally:
        observer.close()
    starter.stop(ponger, 5.0)
    try:
        one_way = {seq: ns for seq, ns in json.loads(out_path.read_text(encoding='utf-8'))}
    except (OSError, ValueError):
        one_way = {}
        say(f'warning: no one-way samples from the ponger ({out_path}); its log:\n{ponger.tail(10)}')
    return PingWindow(sent_ns, first_seq, last_seq, pongs, pong_arrival, one_way, cpu_result)


def run_floor(duration_s: float = 20.0, rate_hz: float = 1000.0, *, warmup_s: float = 2.0,
              log_dir: Path | None = None, say: Any = print) -> dict[str, Any]:
    """Run the ping-pong for ``duration_s`` (after ``warmup_s``) and return its figures (ms, %)."""
    import rclpy.time  # noqa: F401  (rclpy loaded before the messages)

    from deap_common import rosutil

    if duration_s <= 0 or rate_hz <= 0 or warmup_s < 0:
        raise ValueError('duration_s and rate_hz must be > 0 and warmup_s >= 0')
    with BenchStarter(log_dir) as starter:
        w = _ping(starter, duration_s, rate_hz, warmup_s, say)

    rtt_ms, ping_ms, pong_ms = [], [], []
    answered = set()
    for m, arrival in zip(w.pongs, w.pong_arrival_ns):
        seq = int(m.data)
        if w.first_seq <= seq < w.last_seq and seq not in answered:
            answered.add(seq)
            rtt = (arrival - w.sent_ns[seq]) * 1e-6
            rtt_ms.append(rtt)
            if seq in w.one_way_ns:
                pong_ms.append(rtt - w.one_way_ns[seq] * 1e-6)
    for seq in range(w.first_seq, w.last_seq):
        if seq in w.one_way_ns:
            ping_ms.append(w.one_way_ns[seq] * 1e-6)
    sent = w.last_seq - w.first_seq
    rtt = summary(rtt_ms)
    return {
        'duration_s': duration_s,
        'rate_hz': rate_hz,
        'executor': 'EventsExecutor, spin_once(timeout) loop',
        'qos': {'ping': f'WrenchStamped, publisher reliable depth {rosutil.STREAM_HISTORY_DEPTH} -> '
                        'subscriber best-effort, taken raw (SENSOR_PUB_QOS -> SENSOR_SUB_QOS, as '
                        '/load_cell/wrench -> controller)',
                'pong': f'Float64, reliable depth {rosutil.STREAM_HISTORY_DEPTH} both sides '
                        '(RELIABLE_QOS, as /hv_amplifier/command)'},
        'pings_sent': sent,
        'pings_received_by_ponger': len(ping_ms),
        'pongs_received': len(rtt_ms),
        'lost': sent - len(rtt_ms),
        'one_way_ping_ms': summary(ping_ms),
        'one_way_pong_ms': summary(pong_ms),
        'round_trip_ms': rtt,
        'half_round_trip_ms': {k: (v / 2.0 if k != 'n' else v) for k, v in rtt.items()},
        'cpu_pct': w.cpu,
    }


def print_floor(r: dict[str, Any]) -> None:
    print(f"ping-pong floor at {r['rate_hz']:g} Hz over {r['duration_s']:g} s "
          f"({r['pings_sent']} pings, {r['lost']} lost):")
    print(f"  one-way ping (best-effort)   {fmt_ms(r['one_way_ping_ms'])}")
    print(f"  one-way pong (reliable)      {fmt_ms(r['one_way_pong_ms'])}")
    print(f"  round trip (two hops)        {fmt_ms(r['round_trip_ms'])}")
    print(f"  half round trip              {fmt_ms(r['half_round_trip_ms'])}")
    print('  CPU: ' + ', '.join(f"{name} {c['mean_pct']:.1f} % (peak {c['peak_pct']:.0f} %)"
                               for name, c in r['cpu_pct'].items()))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    p.add_argument('--duration', type=float, default=20.0, help='measured seconds (default 20)')
    p.add_argument('--rate-hz', type=float, default=1000.0, help='ping rate (default 1000)')
    p.add_argument('--out', type=Path, default=None, help='JSON output (default bench/results/ping_pong_floor.json)')
    p.add_argument('--ponger', type=Path, default=None, metavar='SAMPLES_JSON', help=argparse.SUPPRESS)
    args, _ros_args = p.parse_known_args(argv)
    if args.ponger is not None:
        return ponger_main(args.ponger)
    if args.duration <= 0 or args.rate_hz <= 0:
        p.error('--duration and --rate-hz must be > 0')
    result = run_floor(args.duration, args.rate_hz)
    print_floor(result)
    print(f'wrote {write_result("ping_pong_floor", result, args.out)}')
    return 0 if math.isfinite(result['round_trip_ms']['p99']) else 1


if __name__ == '__main__':
    sys.exit(main())
