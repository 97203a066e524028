#!/usr/bin/env python3
"""Benchmark: what the live view (``ros2 run deap_bench live``) costs the 1 kHz loop.

Not a test. One graph: the composed bench with its controller (``ros2 run
deap_bench bench --controller``, HV driver armed, the controller's installed
YAML) holding 4.0 N, and ``live`` beside it, each its own process; the
benchmark's own process is the observer (raw ``/load_cell/wrench``, the set
point once a second) and, in the second window, the Foxglove client. Two
windows of ``--seconds`` each, one after the other:

* ``no_client``: ``live`` runs, nobody is connected (it subscribes nothing);
* ``client``: a Foxglove WebSocket client (:class:`deap_bench.live_client.FoxgloveClient`,
  in a thread of this process) subscribed to all seven channels, reading
  everything ``live`` sends (100 Hz per stream by default).

Per window: the **largest loop gap** (the largest interval between
consecutive ``/load_cell/wrench`` header stamps and between their arrivals
at the observer, as ``closed_loop_latency.py`` reports it), the number of
intervals over 5 ms, and the **CPU** of the ``bench`` and ``live`` processes
(user + system, all threads, % of one core, :class:`common.CpuMeter`); in
``client`` also the messages per second the client received per topic.

Targets: largest loop gap < 20 ms in both windows (the closed loop's target);
the bench process's CPU with a client at most 10 points of a core above the
window without.

Usage:
    scripts/in-env python bench/live_view_cost.py [--seconds 20] [--rate-hz 100] [--out PATH]
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import CpuMeter, bench_observer, machine_info, write_result
from loop_graph import start_bench

from deap_bench.observer import Observer
from deap_bench.starter import BenchStarter

SETPOINT_N = 4.0
#: Most the bench's CPU may rise with a client [% of one core].
CPU_RISE_TARGET_PCT = 10.0
#: The closed loop's target for the largest loop gap [ms].
GAP_TARGET_MS = 20.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class _ClientThread:
    """A Foxglove client subscribed to every served topic, counting what arrives."""

    def __init__(self, port: int) -> None:
        from deap_bench.live import LIVE_TOPICS
        from deap_bench.live_client import FoxgloveClient
        self.client = FoxgloveClient('127.0.0.1', port, timeout_s=30.0).connect()
        topics = [t.topic for t in LIVE_TOPICS]
        self.client.wait_channels(topics)
        self.client.subscribe(topics)
        self.counts: Counter[str] = Counter()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name='foxglove-client', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from deap_bench.live_client import MessageData
        try:
            while not self._stop.is_set():
                try:
                    item = self.client.receive(deadline=time.monotonic() + 0.2)
                except TimeoutError:
                    continue
                if isinstance(item, MessageData):
                    self.counts[self.client.subscriptions[item.subscription_id]] += 1
        except BaseException as exc:
            self.error = exc

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.client.close()


def _gaps_ms(stamps_ns: list[int]) -> dict[str, float]:
    intervals = [(b - a) * 1e-6 for a, b in zip(stamps_ns, stamps_ns[1:])]
    if not intervals:
        return {'max': float('nan'), 'over_5ms': 0, 'intervals': 0}
    return {'max': max(intervals), 'over_5ms': sum(i > 5.0 for i in intervals),
            'intervals': len(intervals)}


def _window(observer: Observer, rec: Any, starter: BenchStarter, pids: dict[str, int], seconds: float,
            setpoint: Any, client: _ClientThread | None) -> dict[str, Any]:
    from std_msgs.msg import Float64
    rec.clear()
    before = Counter(client.counts) if client is not None else Counter()
    cpu = CpuMeter(pids)
    cpu.start()

    def every() -> None:
        cpu.sample()
        setpoint.publish(Float64(data=SETPOINT_N))
        starter.check_alive()
    observer.spin_for(seconds, every=every)
    cpu_result = cpu.stop()
    wrenches = rec.messages()
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in wrenches]
    out: dict[str, Any] = {
        'seconds': seconds, 'wrenches': len(wrenches),
        'wrench_rate_hz': len(wrenches) / seconds,
        'largest_loop_gap_ms': {'wrench_stamps': _gaps_ms(stamps)['max'],
                                'wrench_arrivals': _gaps_ms(rec.arrival_ns)['max']},
        'intervals_over_5ms': {'wrench_stamps': _gaps_ms(stamps)['over_5ms'],
                               'wrench_arrivals': _gaps_ms(rec.arrival_ns)['over_5ms']},
        'cpu_pct': {name: r['mean_pct'] for name, r in cpu_result.items()},
        'cpu_peak_pct': {name: r['peak_pct'] for name, r in cpu_result.items()},
    }
    if client is not None:
        if client.error is not None:
            raise RuntimeError(f'the Foxglove client failed: {client.error!r}')
        out['client_rate_hz'] = {t: (client.counts[t] - before[t]) / seconds for t in sorted(client.counts)}
    return out


def measure(seconds: float, rate_hz: float) -> dict[str, Any]:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from deap_common import rosutil
    from deap_msgs.msg import ControllerState
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    port = _free_port()
    with BenchStarter() as starter:
        observer = bench_observer('live_view_observer', starter.domain_id)
        client: _ClientThread | None = None
        try:
            rec = observer.record(WrenchStamped, '/load_cell/wrench', qos)
            states: list[int] = []
            state_sub = observer.node.create_subscription(
                ControllerState, '/controller/state', lambda _data: states.append(1),
                rosutil.RELIABLE_QOS, raw=True)
            setpoint = observer.node.create_publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
            bench = start_bench(starter, controller=True, bag=None)
            live = starter.run('deap_bench', 'live', params={'port': port, 'rate_hz': float(rate_hz)},
                               name='live')
            observer.wait_until(lambda: len(states) > 100 and setpoint.get_subscription_count() >= 1
                                and f'ws://127.0.0.1:{port}' in live.output(), 120.0,
                                'the controller running and live serving', alive=starter.check_alive)
            # settle: the set point held, start-up bursts over
            observer.spin_for(3.0, every=lambda: setpoint.publish(Float64(data=SETPOINT_N)))
            observer.node.destroy_subscription(state_sub)  # only the start-up needed it
            pids = {'bench': bench.pid, 'live': live.pid}
            windows = {'no_client': _window(observer, rec, starter, pids, seconds, setpoint, None)}
            client = _ClientThread(port)
            observer.spin_for(2.0)  # live subscribes what the client watches
            windows['client'] = _window(observer, rec, starter, pids, seconds, setpoint, client)
        finally:
            if client is not None:
                client.stop()
            observer.close()
    return {'port': port, 'rate_hz': rate_hz, 'windows': windows}


def targets(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    w = result['windows']
    out = {}
    for name in ('no_client', 'client'):
        gap = max(w[name]['largest_loop_gap_ms'].values())
        out[f'largest_loop_gap_{name}'] = {
            'figure': f'largest loop gap, {name.replace("_", " ")}', 'value': gap, 'fmt': '{:.1f} ms',
            'target': f'< {GAP_TARGET_MS:g} ms', 'met': gap < GAP_TARGET_MS}
    rise = w['client']['cpu_pct']['bench'] - w['no_client']['cpu_pct']['bench']
    out['bench_cpu_rise'] = {'figure': 'bench CPU rise with a client', 'value': rise,
                             'fmt': '{:+.1f} % of a core', 'target': f'<= {CPU_RISE_TARGET_PCT:g} points',
                             'met': rise <= CPU_RISE_TARGET_PCT}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='seconds per window')
    parser.add_argument('--rate-hz', type=float, default=100.0, help="live's rate_hz")
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args()
    result = {'machine': machine_info(), **measure(args.seconds, args.rate_hz)}
    result['targets'] = targets(result)
    for name, w in result['windows'].items():
        gaps = w['largest_loop_gap_ms']
        print(f"{name:10s} wrench {w['wrench_rate_hz']:.0f} Hz, largest gap "
              f"{gaps['wrench_stamps']:.1f} ms (stamps) / {gaps['wrench_arrivals']:.1f} ms (arrivals), "
              f"over 5 ms {w['intervals_over_5ms']['wrench_stamps']}; CPU bench "
              f"{w['cpu_pct']['bench']:.1f} %, live {w['cpu_pct']['live']:.1f} %")
        if 'client_rate_hz' in w:
            print('           client received [Hz]: ' + ', '.join(
                f'{t} {v:.0f}' for t, v in w['client_rate_hz'].items()))
    for t in result['targets'].values():
        print(f"{t['figure']}: {t['fmt'].format(t['value'])} (target {t['target']}): "
              f"{'met' if t['met'] else 'MISSED'}")
    path = write_result('live_view_cost', result, args.out)
    print(f'written to {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
