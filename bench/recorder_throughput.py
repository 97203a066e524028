#!/usr/bin/env python3
"""Throughput of the bag writer and the data lost when it is killed (SIGKILL).

Measures, on this machine:

1. messages per second the writer sustains with the bench's message mix (load cell,
   command, HV monitor, controller state, actuator state: five topics, 12-140 B each,
   bench time advancing 1 ms per five messages as at 1 kHz), for the default flush policy
   (chunk closed every 50 ms of bench time or 128 KiB, fsync in the background), the same
   without fsync, and without the time bound (1 MiB chunks, the mcap library's default):
   the cost of crash safety;
2. the bench time lost on SIGKILL: a child process writes (paced at the real 1 kHz, and
   flat out), publishing the stamp of each message it has written through shared memory;
   the parent kills it at a random moment, recovers the bag and compares the last stamp
   recovered with the last stamp written.

Prints a summary and writes JSON to ``--out`` (default ``bench/results/recorder.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import deap_bag  # noqa: F401
except ImportError:  # running from a source checkout without PYTHONPATH
    for _pkg in ('deap_bag', 'deap_analysis', 'deap_common', 'deap_model', 'deap_sim', 'deap_control'):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / _pkg))

from deap_bag import BagReader, BagWriter, bench_typestore
from deap_bag.schemas import BENCH_TOPICS

TICK_NS = 1_000_000  # 1 kHz
START_NS = 1_700_000_000_000_000_000


def sample_messages() -> list[tuple[str, str, bytes]]:
    """(topic, type, CDR bytes) of one bench tick: five topics."""
    store = bench_typestore()
    T = store.types
    stamp = T['builtin_interfaces/msg/Time'](sec=1, nanosec=2)
    hdr = T['std_msgs/msg/Header'](stamp=stamp, frame_id='load_cell')
    v3 = T['geometry_msgs/msg/Vector3']
    msgs = {
        'wrench': T['geometry_msgs/msg/WrenchStamped'](
            header=hdr, wrench=T['geometry_msgs/msg/Wrench'](force=v3(x=0.0, y=3.2, z=0.0),
                                                              torque=v3(x=0.0, y=0.0, z=0.0))),
        'command': T['std_msgs/msg/Float64'](data=4.1),
        'hv_voltage': T['std_msgs/msg/Float64'](data=4600.0),
        'controller_state': T['deap_msgs/msg/ControllerState'](
            header=hdr, controller_type='nonlinear', setpoint_n=3.0, measured_force_n=3.01,
            error_n=-0.01, p_term_v=0.1, i_term_v=4.0, d_term_v=0.0, gain_factor=0.98, raw_gain_factor=0.98,
            electrostatic_force_estimate_n=1.2,
            thickness_estimate_m=21.7e-6, command_v=4.1, saturated=False, fault=False, fault_reason=''),
        'actuator_state': T['deap_msgs/msg/ActuatorState'](
            header=hdr, voltage_v=4600.0, force_n=3.0, electrostatic_force_n=1.2, thickness_m=21.7e-6,
            stretch_x=5.0, stretch_y=4.6, electric_field_v_per_m=2.1e8, maxwell_pressure_pa=1.6e5,
            breakdown=False),
    }
    return [(BENCH_TOPICS[r].topic, BENCH_TOPICS[r].msgtype, store.serialize_cdr(m, BENCH_TOPICS[r].msgtype))
            for r, m in msgs.items()]


def measure_throughput(tmp: Path, seconds_of_bench: float, **writer_kw: object) -> dict:
    tick = sample_messages()
    ticks = int(seconds_of_bench * 1000)
    path = tmp / f'tp_{len(os.listdir(tmp))}'
    w = BagWriter(path, **writer_kw)
    for topic, msgtype, _ in tick:
        w.add_topic(topic, msgtype)
    t0 = time.perf_counter()
    for i in range(ticks):
        ns = START_NS + i * TICK_NS
        for k, (topic, _, data) in enumerate(tick):
            w.write(topic, data, ns + k * 1000)
    elapsed = time.perf_counter() - t0
    flushes = w.flush_count
    fsyncs = w.fsync_count
    fsync_max = w._fsyncer.max_s if w._fsyncer else 0.0
    w.close()
    n = ticks * len(tick)
    size = sum(f.stat().st_size for f in path.iterdir())
    shutil.rmtree(path)
    return {
        'messages': n,
        'seconds': elapsed,
        'msg_per_s': n / elapsed,
        'mb_per_s': size / elapsed / 1e6,
        'bench_rate_multiple': n / elapsed / (len(tick) * 1000),
        'flushes': flushes,
        'fsyncs': fsyncs,
        'fsync_max_ms': fsync_max * 1e3,
        'bytes': size,
    }


CHILD = r'''
import mmap, struct, sys, time
from pathlib import Path
sys.path[:0] = [p for p in sys.argv[4].split(':') if p]
from deap_bag import BagWriter
sys.path.insert(0, str(Path(sys.argv[5]).parent))
from recorder_throughput import sample_messages, START_NS, TICK_NS
bag, shm_path, paced = sys.argv[1], sys.argv[2], sys.argv[3] == 'paced'
fh = open(shm_path, 'r+b')
shm = mmap.mmap(fh.fileno(), 8)
tick = sample_messages()
w = BagWriter(bag)
for topic, msgtype, _ in tick:
    w.add_topic(topic, msgtype)
print('READY', flush=True)
t_wall = time.perf_counter()
i = 0
while True:
    ns = START_NS + i * TICK_NS
    for k, (topic, _, data) in enumerate(tick):
        w.write(topic, data, ns + k * 1000)
        struct.pack_into('<Q', shm, 0, ns + k * 1000)
    i += 1
    if paced:
        w.poll()
        delay = t_wall + i * 1e-3 - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
'''


def measure_kill_loss(tmp: Path, trials: int, paced: bool, max_run_s: float, rng: random.Random) -> dict:
    losses, recovered = [], []
    script = Path(__file__).resolve()
    for trial in range(trials):
        bag = tmp / f'kill_{"paced" if paced else "fast"}_{trial}'
        shm_file = tmp / f'shm_{trial}'
        shm_file.write_bytes(b'\0' * 8)
        proc = subprocess.Popen(
            [sys.executable, '-c', CHILD, str(bag), str(shm_file), 'paced' if paced else 'fast',
             os.pathsep.join(sys.path), str(script)],
            stdout=subprocess.PIPE, text=True,
        )
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != 'READY':
            proc.kill()
            raise RuntimeError('child did not start')
        time.sleep(rng.uniform(0.2, max_run_s))  # a benchmark: sample random kill moments
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        (last_written,) = struct.unpack('<Q', shm_file.read_bytes()[:8])
        with BagReader(bag) as r:
            end = r.end_ns if r.end_ns is not None else START_NS
            recovered.append(r.message_count)
        losses.append((last_written - end) * 1e-6)
        shutil.rmtree(bag)
        shm_file.unlink()
    return {
        'trials': trials,
        'max_loss_ms': max(losses),
        'mean_loss_ms': sum(losses) / len(losses),
        'min_loss_ms': min(losses),
        'losses_ms': losses,
        'recovered_messages': recovered,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=Path(__file__).resolve().parent / 'results' / 'recorder.json')
    p.add_argument('--bench-seconds', type=float, default=60.0,
                   help='bench time written per throughput run (default 60 s = 300 000 messages)')
    p.add_argument('--trials', type=int, default=10, help='SIGKILL trials per pacing (default 10)')
    p.add_argument('--seed', type=int, default=1)
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix='deap_bench_recorder_'))
    try:
        tp = {
            'default_50ms_128KiB_fsync': measure_throughput(tmp, args.bench_seconds),
            'no_fsync': measure_throughput(tmp, args.bench_seconds, fsync=False),
            'no_time_bound_1MiB': measure_throughput(tmp, args.bench_seconds, flush_interval_s=3600.0,
                                                     flush_bytes=1 << 20, fsync=False),
        }
        loss = {
            'paced_1kHz': measure_kill_loss(tmp, args.trials, True, 1.5, rng),
            'flat_out': measure_kill_loss(tmp, args.trials, False, 1.0, rng),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result = {
        'flush_interval_ms': 50.0,
        'flush_bytes': 128 * 1024,
        'throughput': tp,
        'sigkill_loss': loss,
        'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                    'cpus': os.cpu_count(), 'load_average_1min': os.getloadavg()[0]},
    }
    for name, r in tp.items():
        print(f'{name:28s} {r["msg_per_s"]:10.0f} msg/s  ({r["bench_rate_multiple"]:.1f}x the bench), '
              f'{r["flushes"]} flushes, fsync max {r["fsync_max_ms"]:.2f} ms')
    for name, r in loss.items():
        print(f'SIGKILL {name:12s} loss: max {r["max_loss_ms"]:.1f} ms, mean {r["mean_loss_ms"]:.1f} ms '
              f'of bench time over {r["trials"]} kills')
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2), encoding='utf-8')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
