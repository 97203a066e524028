"""Whether the machine itself ran: one 1 kHz wake-up probe per CPU, and the pauses of every CPU at once.

The demo's "max loop gap" says that the loop did not run for a while; it
does not say whether anything ran. This module answers that, as
``cyclictest`` does. One probe process per CPU, pinned to it, on
``SCHED_FIFO`` 99 where that is permitted, with its memory locked and its
garbage collector off, sleeps to an absolute 1 ms deadline and records
every wake-up later than a threshold as an interval of system time
``[deadline, wake-up]``. Nothing in the guest below priority 99 holds such
a thread for more than a context switch, so

* a late wake-up on one CPU is that CPU taken away (the kernel's own work,
  or, in a virtual machine, the host not running that virtual CPU);
* a **machine pause** is an interval in which the probes of *every* CPU
  were late at once: no thread of the machine ran, the loop's included, and
  nothing the project does can ride through it;
* the host's share: each probe also reads its CPU's *steal* time
  (``/proc/stat``, the time a hypervisor ran something else while this
  virtual CPU was ready) at its start and end. Steal in slices shorter than
  the threshold is no late wake-up, yet it is CPU the guest did not get;
* how busy the machine was: its CPU's *idle* time over the same span (near 0
  when the machine's threads needed every CPU).

At the normal priority the probes prove nothing (any busy thread delays
them); :class:`MachineProbe` then still runs if asked, and says so in
:attr:`ProbeResult.priority`. The interval functions are pure and tested
without processes. Two probes cost about 5 % of a core each at 1 kHz.

Usage: ``with MachineProbe(99) as probe: ...`` then ``probe.result``; or
:func:`main` as the child process (``python -m deap_common.machine_probe``).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import IO, Any

from deap_common.scheduling import lock_memory

#: The probes' SCHED_FIFO priority: above every thread of the bench (the loop runs at 50).
PROBE_PRIORITY = 99
PERIOD_S = 1e-3
#: Wake-ups later than this are recorded [s].
DEFAULT_THRESHOLD_S = 2e-3
#: The name of the result the demo keeps in its run folder (beside the bags).
RESULT_FILE = 'machine_probe.json'
_LATE_BINS_MS = (1, 5, 20)

Interval = tuple[float, float]


# ------------------------------------------------------------------ intervals
def permitted_priority() -> int:
    """:data:`PROBE_PRIORITY` where this process may put a thread on SCHED_FIFO at it, else 0."""
    from deap_common.scheduling import fifo_permitted
    return PROBE_PRIORITY if fifo_permitted(PROBE_PRIORITY) else 0


def merge(intervals: Sequence[Interval]) -> list[Interval]:
    """The sorted, non-overlapping union of ``intervals``."""
    out: list[Interval] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def intersect(a: Sequence[Interval], b: Sequence[Interval]) -> list[Interval]:
    """The intervals that lie in both sorted, disjoint lists ``a`` and ``b``."""
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if hi > lo:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def covered_s(window: Interval, intervals: Sequence[Interval]) -> float:
    """How much of ``window`` the disjoint ``intervals`` cover [s]."""
    return sum(max(0.0, min(hi, window[1]) - max(lo, window[0])) for lo, hi in intervals)


def machine_pauses(late_by_cpu: dict[int, Sequence[Interval]], min_s: float = 0.0) -> list[Interval]:
    """The intervals in which every CPU's probe was late, each longer than ``min_s``."""
    if not late_by_cpu:
        return []
    cpus = sorted(late_by_cpu)
    pauses = merge(late_by_cpu[cpus[0]])
    for cpu in cpus[1:]:
        pauses = intersect(pauses, merge(late_by_cpu[cpu]))
    return [p for p in pauses if p[1] - p[0] > min_s]


# --------------------------------------------------------------------- result
@dataclass
class ProbeResult:
    """What the probes saw.

    Attributes:
        priority: their SCHED_FIFO priority; 0 = the normal scheduler (the figures prove nothing).
        threshold_s: wake-ups later than this were recorded [s].
        duration_s: how long they ran [s].
        per_cpu: per CPU, ``{'wakeups', 'max_ms', 'over_ms': {'1', '5', '20'}, 'steal_s', 'idle_s'}``
            (``steal_s``, ``idle_s``: that CPU's steal and idle time over the run, absent where
            ``/proc/stat`` has none).
        late: per CPU, the late wake-ups as ``(deadline, wake-up)`` in system time [s].
    """

    priority: int
    threshold_s: float
    duration_s: float = 0.0
    per_cpu: dict[int, dict[str, Any]] = field(default_factory=dict)
    late: dict[int, list[Interval]] = field(default_factory=dict)

    @cached_property
    def pauses(self) -> list[Interval]:
        """The machine pauses: every CPU late at once, for longer than the threshold.

        Computed once, on first use: a result is complete when :meth:`MachineProbe.stop` or
        :meth:`from_json` returns it, and :meth:`pause_in_s` is asked once per loop gap."""
        return machine_pauses(self.late, self.threshold_s)

    @property
    def longest_pause_s(self) -> float:
        return max((hi - lo for lo, hi in self.pauses), default=0.0)

    @property
    def latest_wakeup_s(self) -> float:
        return max((c['max_ms'] for c in self.per_cpu.values()), default=0.0) * 1e-3

    @property
    def steal_s(self) -> float:
        """The CPUs' steal time over the run, summed [s] (0 where not known)."""
        return sum(c.get('steal_s', 0.0) for c in self.per_cpu.values())

    @property
    def idle_s(self) -> float | None:
        """The CPUs' idle time over the run, summed [s]; None where not known.

        Near 0 on a machine whose threads needed every CPU all along."""
        known = [c['idle_s'] for c in self.per_cpu.values() if 'idle_s' in c]
        return sum(known) if known else None

    def pause_in_s(self, window: Interval) -> float:
        """How much of ``window`` (system time) lay in machine pauses [s]."""
        return covered_s(window, self.pauses)

    def summary(self) -> str:
        """One line for a report's header."""
        how = f'SCHED_FIFO {self.priority}' if self.priority else 'the normal priority (proves nothing)'
        pauses = self.pauses
        return (f'one probe per CPU ({len(self.per_cpu)}) at {how}, {self.duration_s:.0f} s: latest wake-up '
                f'{self.latest_wakeup_s * 1e3:.1f} ms; {len(pauses)} pauses of every CPU at once over '
                f'{self.threshold_s * 1e3:g} ms, the longest {self.longest_pause_s * 1e3:.1f} ms; '
                f'steal {self.steal_s:.2f} s'
                + ('' if self.idle_s is None else f', idle {self.idle_s:.1f} s'))

    def to_json(self) -> dict[str, Any]:
        return {'priority': self.priority, 'threshold_s': self.threshold_s, 'duration_s': self.duration_s,
                'per_cpu': {str(k): v for k, v in self.per_cpu.items()},
                'late': {str(k): [list(iv) for iv in v] for k, v in self.late.items()},
                'machine_pauses': [list(iv) for iv in self.pauses]}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ProbeResult:
        return cls(priority=int(doc['priority']), threshold_s=float(doc['threshold_s']),
                   duration_s=float(doc.get('duration_s', 0.0)),
                   per_cpu={int(k): v for k, v in doc.get('per_cpu', {}).items()},
                   late={int(k): [(float(a), float(b)) for a, b in v] for k, v in doc.get('late', {}).items()})

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_json()) + '\n', encoding='utf-8')

    @classmethod
    def read(cls, path: Path) -> ProbeResult:
        return cls.from_json(json.loads(path.read_text(encoding='utf-8')))

    @classmethod
    def read_run_folder(cls, run_dir: Path) -> ProbeResult | None:
        """The result kept in a run folder (its :data:`RESULT_FILE`), or None: none kept, or unreadable."""
        try:
            return cls.read(Path(run_dir) / RESULT_FILE)
        except (OSError, ValueError, KeyError, TypeError):
            return None


# --------------------------------------------------------------------- probes
class MachineProbe:
    """One probe process per CPU of this process's affinity, from :meth:`start` to :meth:`stop`."""

    def __init__(self, priority: int = PROBE_PRIORITY, threshold_s: float = DEFAULT_THRESHOLD_S,
                 cpus: Sequence[int] | None = None) -> None:
        if not 0 <= priority <= 99:
            raise ValueError(f'a SCHED_FIFO priority is 0-99, got {priority}')
        if threshold_s <= 0:
            raise ValueError(f'threshold_s must be > 0, got {threshold_s}')
        self.priority = priority
        self.threshold_s = threshold_s
        self.cpus = sorted(os.sched_getaffinity(0)) if cpus is None else sorted(cpus)
        self.result: ProbeResult | None = None
        self._procs: list[subprocess.Popen[str]] = []
        self._outputs: list[IO[str]] = []
        self._started = 0.0

    def start(self, ready_timeout_s: float = 10.0) -> MachineProbe:
        """Start the probes; returns when every one is in its loop. RuntimeError if one is not in time.

        Each writes to a file of its own, read at :meth:`stop`: a pipe that nobody drains
        while the probes run would fill and block a probe that wakes late often (one below
        a busy bench's priority), and a blocked write is a late wake-up of its own."""
        self._started = time.time()
        self._outputs = [tempfile.TemporaryFile('w+', encoding='utf-8') for _ in self.cpus]
        self._procs = [subprocess.Popen(
            [sys.executable, '-m', 'deap_common.machine_probe', '--cpu', str(cpu), '--priority', str(self.priority),
             '--threshold-ms', repr(self.threshold_s * 1e3)],
            stdout=out, text=True, start_new_session=True) for cpu, out in zip(self.cpus, self._outputs)]
        deadline = time.monotonic() + ready_timeout_s
        for cpu, proc, out in zip(self.cpus, self._procs, self._outputs):
            while '"ready"' not in _read_all(out) and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.01)
            if '"ready"' not in _read_all(out):
                self.stop(timeout_s=1.0)
                raise RuntimeError(f'the machine probe on CPU {cpu} did not start within {ready_timeout_s:g} s'
                                   + (f' (it exited {proc.returncode})' if proc.poll() is not None else ''))
        return self

    def stop(self, timeout_s: float = 5.0) -> ProbeResult:
        """Stop the probes and collect what they saw (also :attr:`result`)."""
        result = ProbeResult(self.priority, self.threshold_s, time.time() - self._started)
        for proc in self._procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)        # the probe's cue to write its summary and end
        try:
            for cpu, proc, out in zip(self.cpus, self._procs, self._outputs):
                try:
                    proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                result.late.setdefault(cpu, [])
                for line in _read_all(out).splitlines():
                    try:
                        row = json.loads(line)
                    except ValueError:
                        continue
                    if 'summary' in row:
                        result.per_cpu[cpu] = row['summary']
                    elif 'from_s' in row:
                        result.late[cpu].append((row['from_s'], row['to_s']))
        finally:
            for out in self._outputs:
                out.close()
            self._procs, self._outputs = [], []
        self.result = result
        return result

    def __enter__(self) -> MachineProbe:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        if self._procs:
            self.stop()


def _read_all(out: IO[str]) -> str:
    """All a probe has written to its file so far.

    Read with ``os.pread`` from offset 0, leaving the file offset alone: the probe writes
    through a copy of the same descriptor, so both share one offset, and a probe (on a real-time
    priority) that wrote between a ``seek(0)`` here and the read would put its line over the
    start of the file, its ``ready`` line among them.
    """
    fd, chunks, offset = out.fileno(), [], 0
    while chunk := os.pread(fd, 1 << 16, offset):
        chunks.append(chunk)
        offset += len(chunk)
    return b''.join(chunks).decode('utf-8', errors='replace')


def cpu_times_s(cpu: int, stat: Path = Path('/proc/stat')) -> dict[str, float]:
    """``cpu``'s ``/proc/stat`` times since boot [s]: ``idle`` (idle and iowait) and ``steal``.

    Each is absent where the line has no such figure; the dict is empty if there is no such CPU."""
    try:
        for line in stat.read_text(encoding='ascii').splitlines():
            fields = line.split()
            if fields and fields[0] == f'cpu{cpu}':
                tick = os.sysconf('SC_CLK_TCK')
                times = {'idle': (int(fields[4]) + int(fields[5])) / tick} if len(fields) > 5 else {}
                if len(fields) > 8:
                    times['steal'] = int(fields[8]) / tick
                return times
    except (OSError, ValueError):
        return {}
    return {}


def cpu_steal_s(cpu: int, stat: Path = Path('/proc/stat')) -> float | None:
    """The steal time of ``cpu`` since boot [s] (the 8th figure of its ``/proc/stat`` line); None if unknown."""
    return cpu_times_s(cpu, stat).get('steal')


def _probe_loop(cpu: int, priority: int, threshold_s: float, seconds: float) -> None:
    """The child: wake every 1 ms on ``cpu``; a JSON line per late wake-up, a summary at the end
    (on SIGTERM, after ``seconds``, or when its parent has gone)."""
    stopped: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, _frame: stopped.append(signum))
    os.sched_setaffinity(0, {cpu})
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            print(f'machine_probe: SCHED_FIFO {priority} refused ({exc}); at the normal priority', file=sys.stderr)
    lock_memory()       # a probe that page-faults would report the disk, not the CPU
    gc.disable()
    out = sys.stdout
    over = dict.fromkeys(_LATE_BINS_MS, 0)
    worst, n = 0.0, 0
    t_end = time.monotonic() + seconds
    parent = os.getppid()
    times_from = cpu_times_s(cpu)
    deadline = time.monotonic()     # before "ready": a pause from here on is counted
    out.write('{"ready": true}\n')
    out.flush()
    while True:
        deadline += PERIOD_S
        now = time.monotonic()
        if deadline > now:
            time.sleep(deadline - now)
            now = time.monotonic()
        late = now - deadline
        n += 1
        worst = max(worst, late)
        for ms in _LATE_BINS_MS:
            if late > ms * 1e-3:
                over[ms] += 1
        if late > threshold_s:
            wall = time.time()
            out.write(json.dumps({'from_s': wall - late, 'to_s': wall}) + '\n')
            out.flush()
        if late > PERIOD_S:
            deadline = now          # do not replay the periods that were missed
        if n % 250 == 0 and (stopped or now > t_end or os.getppid() != parent):
            break
    summary: dict[str, Any] = {'wakeups': n, 'max_ms': worst * 1e3, 'over_ms': {str(k): v for k, v in over.items()}}
    times_to = cpu_times_s(cpu)
    for name in ('steal', 'idle'):
        if name in times_from and name in times_to:
            summary[f'{name}_s'] = times_to[name] - times_from[name]
    out.write(json.dumps({'summary': summary}) + '\n')
    out.flush()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='One wake-up probe (the child of MachineProbe).')
    parser.add_argument('--cpu', type=int, required=True)
    parser.add_argument('--priority', type=int, default=PROBE_PRIORITY)
    parser.add_argument('--threshold-ms', type=float, default=DEFAULT_THRESHOLD_S * 1e3)
    parser.add_argument('--seconds', type=float, default=24 * 3600.0, help='stop after this long at the latest')
    args = parser.parse_args(argv)
    _probe_loop(args.cpu, args.priority, args.threshold_ms * 1e-3, args.seconds)
    return 0


__all__ = ['DEFAULT_THRESHOLD_S', 'MachineProbe', 'PROBE_PRIORITY', 'ProbeResult', 'RESULT_FILE', 'covered_s',
           'cpu_steal_s', 'cpu_times_s', 'intersect', 'machine_pauses', 'merge', 'permitted_priority']

if __name__ == '__main__':
    sys.exit(main())
