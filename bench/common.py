"""Helpers shared by the ROS benchmarks of ``bench/``: results, statistics, CPU, the graph.

Not a test and not part of the packages: the benchmark scripts import it from
their own folder. It holds

* :func:`write_result` (JSON to ``bench/results/<name>.json``) and
  :func:`machine_info` (CPU model, core count, load average, Python, RMW),
  which every result carries;
* :func:`summary` (p50/p99/max/mean of a sample, in the unit it is given in);
* :class:`CpuMeter`: CPU use of processes from ``/proc/<pid>/stat`` (user +
  system time of every thread), over a window and as the busiest interval
  between two :meth:`CpuMeter.sample` calls;
* :func:`bench_observer`: the benchmark's own node, the product's
  :class:`deap_bench.observer.Observer` spun with the **EventsExecutor with
  timeouts** from the calling thread (its ``spin()`` without a timeout ignores
  SIGINT and spins at 100 % CPU); :meth:`~deap_bench.observer.Observer.record`
  subscribes a topic *raw* and keeps only ``(arrival time, CDR bytes)`` per
  message, so that the observer's own callbacks stay short and the messages
  are deserialised after the run.

The graph itself is started with :class:`deap_bench.starter.BenchStarter`: a
leased ``ROS_DOMAIN_ID``, the nodes started exactly as ``ros2 run`` starts
them with the project's DDS settings, every one stopped at the end.

Times: message stamps are the nodes' ROS clock (system time, CLOCK_REALTIME);
arrival times here are ``time.time_ns()`` on the same host, so their difference
is a latency with no clock offset.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RESULTS_DIR = REPO / 'bench' / 'results'

try:
    import deap_bench.processes  # noqa: F401
except ImportError:  # a source checkout without the workspace sourced
    for _pkg in ('deap_bench', 'deap_bag', 'deap_analysis', 'deap_common', 'deap_model', 'deap_sim', 'deap_control',
                 'deap_driver'):
        sys.path.insert(0, str(REPO / 'src' / _pkg))

from deap_bench.observer import Observer
from deap_bench.processes import dds_env

CLK_TCK = os.sysconf('SC_CLK_TCK')


# ---------------------------------------------------------------------- results
def _lscpu_model() -> str:
    try:
        out = subprocess.run(['lscpu'], capture_output=True, text=True, timeout=5, check=False).stdout
    except (OSError, subprocess.SubprocessError):
        out = ''
    for line in out.splitlines():
        if line.startswith('Model name:'):
            return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown'


def machine_info() -> dict[str, Any]:
    """What the figures were measured on: cores, CPU model, load average, Python, RMW."""
    load1, load5, load15 = os.getloadavg()
    try:
        from importlib.metadata import version
        rclpy_version = version('ros-jazzy-rclpy')
    except Exception:  # not installed from PyPI wheels
        rclpy_version = 'unknown'
    return {
        'nproc': os.cpu_count(),
        'cpu_model': _lscpu_model(),
        'load_average': {'1min': load1, '5min': load5, '15min': load15},
        'python': platform.python_version(),
        'platform': platform.platform(),
        'rclpy': rclpy_version,
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'unix_time': time.time(),
    }


def write_result(name: str, result: Mapping[str, Any], out: Path | None = None) -> Path:
    """Write ``result`` (plus ``machine``) as JSON to ``out`` or ``bench/results/<name>.json``."""
    path = out if out is not None else RESULTS_DIR / f'{name}.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {'benchmark': name, **result}
    payload.setdefault('machine', machine_info())
    path.write_text(json.dumps(payload, indent=2, default=_json_default) + '\n', encoding='utf-8')
    return path


def _json_default(value: Any) -> Any:
    try:
        import numpy as np
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
    except ImportError:
        pass
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def summary(values: Sequence[float], percentiles: Sequence[float] = (50.0, 99.0)) -> dict[str, float]:
    """``{'n', 'mean', 'p50', 'p99', 'max', 'min'}`` of ``values`` (NaN when empty)."""
    import numpy as np
    a = np.asarray(values, dtype=float)
    out: dict[str, float] = {'n': int(a.size)}
    if a.size == 0:
        out.update({'mean': math.nan, 'min': math.nan, 'max': math.nan,
                    **{f'p{p:g}': math.nan for p in percentiles}})
        return out
    out['mean'] = float(a.mean())
    out['min'] = float(a.min())
    for p in percentiles:
        out[f'p{p:g}'] = float(np.percentile(a, p))
    out['max'] = float(a.max())
    return out


def fmt_ms(stats: Mapping[str, float], keys: Sequence[str] = ('p50', 'p99', 'max')) -> str:
    """``p50 0.412 / p99 0.901 / max 3.210 ms`` from a :func:`summary` in milliseconds."""
    return ' / '.join(f'{k} {stats[k]:.3f}' for k in keys) + ' ms'


# ---------------------------------------------------------------------- CPU
def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (all its threads).

    Raises:
        ProcessLookupError: no such process.
    """
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except FileNotFoundError:
        raise ProcessLookupError(pid) from None
    # the command name (field 2) may hold spaces and parentheses: split after the last ')'
    fields = text[text.rindex(')') + 2:].split()
    utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of proc(5)
    return (utime + stime) / CLK_TCK


@dataclass
class CpuMeter:
    """CPU use of named processes between :meth:`start` and :meth:`stop`, in % of one core.

    :meth:`sample` (call it about once a second) also records the busiest
    interval of each process. Resolution: one clock tick (10 ms) per sample.
    """

    pids: Mapping[str, int]
    _t0: float = 0.0
    _c0: dict[str, float] = field(default_factory=dict)
    _last_t: float = 0.0
    _last_c: dict[str, float] = field(default_factory=dict)
    _peak: dict[str, float] = field(default_factory=dict)
    result: dict[str, dict[str, float]] = field(default_factory=dict)

    def _read(self) -> dict[str, float]:
        values = {}
        for name, pid in self.pids.items():
            with contextlib.suppress(ProcessLookupError):
                values[name] = cpu_seconds(pid)
        return values

    def start(self) -> None:
        self._t0 = self._last_t = time.monotonic()
        self._c0 = self._read()
        self._last_c = dict(self._c0)
        self._peak = {name: 0.0 for name in self.pids}

    def sample(self) -> None:
        now, values = time.monotonic(), self._read()
        dt = now - self._last_t
        if dt > 0.2:
            for name, c in values.items():
                if name in self._last_c:
                    self._peak[name] = max(self._peak[name], 100.0 * (c - self._last_c[name]) / dt)
        self._last_t, self._last_c = now, values

    def stop(self) -> dict[str, dict[str, float]]:
        """``{name: {'mean_pct', 'peak_pct', 'cpu_s', 'wall_s'}}`` over the window."""
        self.sample()
        wall = self._last_t - self._t0
        self.result = {}
        for name in self.pids:
            if name in self._c0 and name in self._last_c:
                used = self._last_c[name] - self._c0[name]
                self.result[name] = {'mean_pct': 100.0 * used / wall if wall > 0 else math.nan,
                                     'peak_pct': self._peak.get(name, math.nan),
                                     'cpu_s': used, 'wall_s': wall}
        return self.result


# ---------------------------------------------------------------------- ROS side
def bench_observer(name: str, domain_id: int) -> Observer:
    """The benchmark's own node on ``domain_id`` (:class:`deap_bench.observer.Observer`).

    With the project's DDS settings, spun from the calling thread with the
    EventsExecutor (``spin_for``, ``wait_until``), so that every callback runs
    in the benchmark's one thread between its measurements.
    """
    os.environ.update(dds_env(os.environ))
    return Observer(domain_id, name, executor='events', spin_in_thread=False)


def wait_for_quiet_machine(max_load: float, check_every_s: float = 60.0, max_wait_s: float = 2400.0,
                           say: Callable[[str], None] = print) -> float:
    """Wait (up to ``max_wait_s``) until the 1-minute load average is below ``max_load``.

    Returns the load average when measuring starts (it may still be above).
    """
    deadline = time.monotonic() + max_wait_s
    while (load := os.getloadavg()[0]) >= max_load and time.monotonic() < deadline:
        say(f'load average {load:.2f} >= {max_load:g}: waiting {check_every_s:g} s')
        time.sleep(check_every_s)  # a benchmark's wait for the machine, not a synchronisation
    if load >= max_load:
        say(f'load average still {load:.2f} after {max_wait_s:g} s: measuring anyway')
    return load


# ---------------------------------------------------------------------- summary
def nested_get(doc: Any, *keys: str) -> Any:
    """``doc[k1][k2]...`` of a JSON result, or None where a key is missing."""
    for key in keys:
        if not isinstance(doc, Mapping) or key not in doc:
            return None
        doc = doc[key]
    return doc


def target_rows(results_dir: Path = RESULTS_DIR, since: float | None = None
                ) -> list[tuple[str, str, str, str]]:
    """``(figure, value, target, verdict)`` for every target of bench/README.md found in the results.

    A result file written before ``since`` (unix time) is left out: its row says
    "not measured (stale file of <date>)". The closed loop's targets are read as
    written, ``arrangements.<processes|composed>.targets.<key>`` =
    ``{figure, value, fmt, target, met}`` (``met`` None: a figure, no verdict).
    """
    stale: dict[str, str] = {}

    def load(name: str) -> Any:
        path = results_dir / name
        try:
            if since is not None and path.stat().st_mtime < since:
                stale[name] = time.strftime('%Y-%m-%d %H:%M', time.localtime(path.stat().st_mtime))
                return None
            return json.loads(path.read_text(encoding='utf-8'))
        except (OSError, ValueError):
            return None

    rows: list[tuple[str, str, str, str]] = []
    source = ''

    def row(figure: str, value: float | None, fmt: str, target: str, ok: bool | None) -> None:
        if value is None:
            note = f' (stale file of {stale[source]})' if source in stale else ''
            rows.append((figure, 'not measured' + note, target, '-'))
        else:
            rows.append((figure, fmt.format(value), target,
                         '-' if ok is None else ('met' if ok else 'MISSED')))

    source = 'plant_speed.json'
    plant = load(source)
    rtf = nested_get(plant, 'real_time_factor_at_1khz_median')
    row('Plant.step real-time factor at 1 kHz', rtf, '{:.0f}x', '>= 50x', None if rtf is None else rtf >= 50)
    source = 'closed_loop_latency.json'
    loop = load(source)
    for law in ('pid', 'nonlinear'):
        v = nested_get(loop, 'batch_staircase', 'laws', law, 'real_time_factor')
        row(f'batch paper staircase ({law}) real-time factor', v, '{:.0f}x', '>= 50x', None if v is None else v >= 50)
    source = 'recorder.json'
    rec = load(source)
    v = nested_get(rec, 'throughput', 'default_50ms_128KiB_fsync', 'bench_rate_multiple')
    row('recorder throughput (default flush policy)', v, '{:.1f}x the bench rate', '>= 10x',
        None if v is None else v >= 10)
    v = nested_get(rec, 'sigkill_loss', 'paced_1kHz', 'max_loss_ms')
    row('recorder bench time lost on SIGKILL (max)', v, '{:.0f} ms', '<= 100 ms', None if v is None else v <= 100)
    for source, label, prefix in (('analysis.json', 'analysis of 10-minute to 4-hour bags', 'analysis'),
                                  ('live_view_cost.json', 'live view (Foxglove) beside the loop', 'live view'),
                                  ('study_speed.json', 'robustness studies on Dask', 'studies')):
        result = load(source)   # its targets as written: {figure, value, fmt, target, met}
        if result is None:
            row(label, None, '', '(every target)', None)
        for t in (nested_get(result, 'targets') or {}).values():
            row(f"{prefix}: {t['figure']}", t.get('value'), t.get('fmt', '{}'), t.get('target', ''), t.get('met'))
    source = 'wakeup_latency.json'
    wake = load(source)
    latest = max((c['max_ms'] for c in (nested_get(wake, 'per_cpu') or {}).values()), default=None)
    row('machine: latest 1 kHz wake-up of a SCHED_FIFO 99 probe', latest, '{:.1f} ms', '(figure)', None)
    row('machine: longest pause of every CPU at once', nested_get(wake, 'machine_pause_max_ms'), '{:.1f} ms',
        '(figure)', None)
    source = 'closed_loop_latency.json'
    arrangements = nested_get(loop, 'arrangements') or {}
    for arrangement in ('processes', 'composed'):
        targets = nested_get(arrangements, arrangement, 'targets')
        if targets is None:
            row(f'closed loop [{arrangement}]', None, '', '(every target)', None)
        for t in (targets or {}).values():  # each {figure, value, fmt, target, met}; met None: a figure
            row(f"closed loop [{arrangement}]: {t['figure']}", t.get('value'), t.get('fmt', '{}'),
                t.get('target', ''), t.get('met'))
    return rows


def print_targets(results_dir: Path = RESULTS_DIR, since: float | None = None) -> bool:
    """Print the targets table (results written before ``since`` left out); True when none is missed."""
    rows = target_rows(results_dir, since)
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print('  '.join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())
    return all(r[3] != 'MISSED' for r in rows)


__all__ = ['CLK_TCK', 'CpuMeter', 'REPO', 'RESULTS_DIR', 'bench_observer', 'cpu_seconds', 'fmt_ms', 'machine_info',
           'print_targets', 'summary', 'target_rows', 'wait_for_quiet_machine', 'write_result']


if __name__ == '__main__':
    import argparse
    _p = argparse.ArgumentParser(description='Benchmark helpers: `targets` prints the targets table '
                                 'of bench/results; `wait-quiet` waits for a low load average.')
    _p.add_argument('command', choices=('targets', 'wait-quiet'))
    _p.add_argument('--max-load', type=float, default=1.5)
    _p.add_argument('--max-wait-s', type=float, default=2400.0)
    _p.add_argument('--since', type=float, default=None, metavar='UNIX_TIME',
                    help='targets: leave out result files written before this time')
    _a = _p.parse_args()
    if _a.command == 'targets':
        sys.exit(0 if print_targets(since=_a.since) else 1)
    wait_for_quiet_machine(_a.max_load, max_wait_s=_a.max_wait_s)
