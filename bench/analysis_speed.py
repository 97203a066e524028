#!/usr/bin/env python3
"""Seconds to analyse a 10-minute run recorded at 1 kHz.

Generates a synthetic closed-loop run (set point, load cell, command, HV monitor and
controller state at 1 kHz: five topics, three million messages over 600 s; a staircase of
a step every 30 s, second-order response with noise), then times loading it into arrays
(:func:`deap_analysis.load_run`), the step metrics (:func:`analyze_run`) and the
figures, in wall and CPU seconds. Generation is not timed. JSON to ``--out`` (default
``bench/results/analysis.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

try:
    import deap_analysis  # noqa: F401
except ImportError:  # running from a source checkout without PYTHONPATH
    for _pkg in ('deap_bag', 'deap_analysis', 'deap_common', 'deap_model', 'deap_sim', 'deap_control'):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / _pkg))

from deap_analysis import analyze_run, load_run
from deap_analysis.open_loop import ramp_samples
from deap_analysis.plots import figure_force_vs_voltage, figure_run, save_png
from deap_analysis.synthetic import write_staircase_run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=Path(__file__).resolve().parent / 'results' / 'analysis.json')
    p.add_argument('--duration-s', type=float, default=600.0, help='length of the run (default 600 s)')
    p.add_argument('--rate-hz', type=float, default=1000.0)
    p.add_argument('--bag', type=Path, default=None,
                   help='analyse this bag instead of generating one (kept afterwards)')
    args = p.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix='deap_bench_analysis_'))
    try:
        bag = args.bag
        gen_s = None
        if bag is None:
            bag = tmp / 'run'
            levels = [4.0, 3.6, 3.2, 3.6, 4.0, 3.4]
            steps = [(30.0 * k, levels[k % len(levels)]) for k in range(1, int(args.duration_s // 30))]
            t0 = time.perf_counter()
            write_staircase_run(bag, duration_s=args.duration_s, rate_hz=args.rate_hz, initial_n=4.0,
                                steps=steps, noise_n=0.002, zeta=0.35, wn_rad_s=10.0,
                                include_actuator=False)
            gen_s = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in Path(bag).iterdir())

        def timed(fn):  # wall and CPU seconds (CPU is the fairer number on a shared machine)
            w0, c0 = time.perf_counter(), time.process_time()
            value = fn()
            return value, time.perf_counter() - w0, time.process_time() - c0

        run, t_load, c_load = timed(lambda: load_run(bag))
        report, t_metrics, c_metrics = timed(lambda: analyze_run(run))

        def plots():
            save_png(figure_run(run), tmp / 'time.png')
            v, f = ramp_samples(run, until_breakdown=False)
            save_png(figure_force_vs_voltage(v, f), tmp / 'fv.png')

        _, t_plots, c_plots = timed(plots)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    messages = sum(len(s) for s in (run.setpoint, run.force, run.command, run.hv_voltage,
                                    run.controller, run.actuator))
    result = {
        'duration_s': run.duration_s,
        'messages': messages,
        'bag_bytes': size,
        'steps': len(report.steps),
        'generate_s': gen_s,
        'load_s': t_load,
        'metrics_s': t_metrics,
        'plots_s': t_plots,
        'total_s': t_load + t_metrics + t_plots,
        'load_msg_per_s': messages / t_load,
        'cpu_s': {'load': c_load, 'metrics': c_metrics, 'plots': c_plots,
                  'total': c_load + c_metrics + c_plots},
        'load_average_1min': os.getloadavg()[0],
        'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                    'cpus': os.cpu_count()},
    }
    print(f'{messages} messages ({size / 1e6:.0f} MB, {run.duration_s:.0f} s of bench time, '
          f'{len(report.steps)} steps): load {t_load:.2f} s, metrics {t_metrics:.2f} s, '
          f'plots {t_plots:.2f} s, total {result["total_s"]:.2f} s wall '
          f'({result["cpu_s"]["total"]:.2f} s CPU, load average {result["load_average_1min"]:.1f})')
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2), encoding='utf-8')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
