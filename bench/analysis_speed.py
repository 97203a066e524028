#!/usr/bin/env python3
"""Seconds and peak memory to analyse a 1 kHz run of 10 minutes, 1 hour and 4 hours.

Generates synthetic closed-loop runs (set point, load cell, command, HV monitor and
controller state at 1 kHz: five topics, 5,000 messages a second; a staircase of a step
every 30 s, second-order response with noise), then analyses each as ``analyze`` does, in
a process of its own: one pass over the bag for the step metrics
(:func:`deap_analysis.run_stream.analyze_bag`) and the figures of its envelopes. Reports
the wall and CPU seconds of each part, the peak resident memory of the analysing process,
and the ratios to the 10-minute run against the targets (4 h ≤ 26× 10 min, 10 min ≤ 10 s,
peak memory ≤ 1.5 GB at every length). Generation is not timed; ``--bags DIR`` keeps the
runs there (``run_<seconds>s``) and reuses them. JSON to ``--out`` (default
``bench/results/analysis.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

try:
    import deap_analysis  # noqa: F401
except ImportError:  # running from a source checkout without PYTHONPATH
    for _pkg in ('deap_bag', 'deap_analysis', 'deap_common', 'deap_model', 'deap_sim', 'deap_control', 'deap_driver'):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / _pkg))

#: Lengths of the runs [s] (10 minutes, 1 hour, 4 hours).
DURATIONS_S = (600.0, 3600.0, 14400.0)
LEVELS_N = (4.0, 3.6, 3.2, 3.6, 4.0, 3.4)
#: Targets: the longest run's time over the shortest's at most this times their length ratio
#: (26x for 4 h against 10 min, whose length ratio is 24); the 10-minute wall time; memory.
LINEAR_SLACK = 26.0 / 24.0
TEN_MINUTES_MAX_S = 10.0
PEAK_MEMORY_MAX_B = 1.5e9


def generate(bag: Path, duration_s: float) -> float:
    """Write the staircase run of ``duration_s`` to ``bag``; return the seconds it took."""
    from deap_analysis.synthetic import write_staircase_run
    steps = [(30.0 * k, LEVELS_N[k % len(LEVELS_N)]) for k in range(1, int(duration_s // 30))]
    t0 = time.perf_counter()
    write_staircase_run(bag, duration_s=duration_s, rate_hz=1000.0, initial_n=4.0, steps=steps,
                        noise_n=0.002, zeta=0.35, wn_rad_s=10.0, include_actuator=False)
    return time.perf_counter() - t0


def analyse(bag: Path) -> dict:
    """Analyse ``bag`` in this process as ``analyze`` does; the figures of it (run as a child)."""
    from deap_analysis.open_loop import ramp_samples
    from deap_analysis.plots import figure_force_vs_voltage, figure_run, save_png
    from deap_analysis.run_stream import analyze_bag

    def timed(fn):  # wall and CPU seconds (CPU is the fairer number on a shared machine)
        w0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        return value, time.perf_counter() - w0, time.process_time() - c0

    (report, run), t_pass, c_pass = timed(lambda: analyze_bag(bag))
    out = Path(tempfile.mkdtemp(prefix='deap_bench_figures_'))

    def plots():
        save_png(figure_run(run, report.label), out / 'time.png')
        v, f = ramp_samples(run, until_breakdown=False)
        save_png(figure_force_vs_voltage(v, f, title=report.label), out / 'fv.png')

    try:
        _, t_plots, c_plots = timed(plots)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {'duration_s': report.duration_s, 'steps': len(report.steps), 'pass_s': t_pass, 'plots_s': t_plots,
            'total_s': t_pass + t_plots, 'cpu_s': {'pass': c_pass, 'plots': c_plots, 'total': c_pass + c_plots},
            'peak_rss_bytes': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def _target(figure: str, value: float, fmt: str, target: str, met: bool) -> dict:
    return {'figure': figure, 'value': value, 'fmt': fmt, 'target': target, 'met': met}


def targets(runs: list[dict]) -> dict:
    """The targets of bench/README.md from the runs (shortest first)."""
    first, last = runs[0], runs[-1]
    length_ratio = last['duration_s'] / first['duration_s']
    time_ratio = last['total_s'] / first['total_s']
    peak = max(r['peak_rss_bytes'] for r in runs)
    return {
        'linear': _target(f'analysis time, {last["label"]} over {first["label"]} (length ratio {length_ratio:.0f})',
                          time_ratio, '{:.1f}x', f'<= {LINEAR_SLACK * length_ratio:.0f}x',
                          time_ratio <= LINEAR_SLACK * length_ratio),
        'ten_minutes': _target(f'analysis of the {first["label"]} run (wall)', first['total_s'], '{:.1f} s',
                               f'<= {TEN_MINUTES_MAX_S:.0f} s', first['total_s'] <= TEN_MINUTES_MAX_S),
        'memory': _target('peak memory of the analysis, every length', peak / 1e9, '{:.2f} GB',
                          f'<= {PEAK_MEMORY_MAX_B / 1e9:.1f} GB', peak <= PEAK_MEMORY_MAX_B),
    }


def _label(duration_s: float) -> str:
    return f'{duration_s / 3600:g} h' if duration_s >= 3600 else f'{duration_s / 60:g} min'


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=Path(__file__).resolve().parent / 'results' / 'analysis.json')
    p.add_argument('--durations-s', type=lambda s: [float(x) for x in s.split(',')], default=list(DURATIONS_S),
                   help='lengths of the runs, comma-separated (default 600,3600,14400)')
    p.add_argument('--bags', type=Path, default=None, help='keep (and reuse) the generated runs in this folder')
    p.add_argument('--analyse', type=Path, default=None, help=argparse.SUPPRESS)   # the child's part
    args = p.parse_args(argv)
    if args.analyse is not None:
        print(json.dumps(analyse(args.analyse)))
        return 0
    folder = args.bags or Path(tempfile.mkdtemp(prefix='deap_bench_analysis_'))
    runs = []
    try:
        for duration_s in sorted(args.durations_s):
            bag = folder / f'run_{duration_s:.0f}s'
            gen_s = None
            if not (bag / 'metadata.yaml').exists():
                shutil.rmtree(bag, ignore_errors=True)
                gen_s = generate(bag, duration_s)
            size = sum(f.stat().st_size for f in bag.iterdir())
            child = subprocess.run([sys.executable, __file__, '--analyse', str(bag)], capture_output=True,
                                   text=True, check=True, env={**os.environ, 'MPLBACKEND': 'Agg'})
            run = {'label': _label(duration_s), 'bag_bytes': size, 'generate_s': gen_s,
                   **json.loads(child.stdout.strip().splitlines()[-1])}
            runs.append(run)
            print(f'{run["label"]:>7}: {size / 1e9:.2f} GB bag, {run["steps"]} steps: one pass {run["pass_s"]:.1f} s, '
                  f'figures {run["plots_s"]:.1f} s, total {run["total_s"]:.1f} s wall '
                  f'({run["cpu_s"]["total"]:.1f} s CPU), peak memory {run["peak_rss_bytes"] / 1e9:.2f} GB', flush=True)
    finally:
        if args.bags is None:
            shutil.rmtree(folder, ignore_errors=True)
    first = runs[0]
    for run in runs[1:]:
        print(f'{run["label"]} over {first["label"]}: length x{run["duration_s"] / first["duration_s"]:.1f}, '
              f'time x{run["total_s"] / first["total_s"]:.1f}, '
              f'CPU x{run["cpu_s"]["total"] / first["cpu_s"]["total"]:.1f}')
    result = {'runs': runs, 'targets': targets(runs), 'load_average_1min': os.getloadavg()[0],
              'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                          'cpus': os.cpu_count()}}
    for t in result['targets'].values():
        print(f"{t['figure']}: {t['fmt'].format(t['value'])} (target {t['target']}: {'met' if t['met'] else 'MISSED'})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2), encoding='utf-8')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
