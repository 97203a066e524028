#!/usr/bin/env python3
"""Benchmark of ``deap_sim.plant.Plant.step``: steps per second and real-time factor at 1 kHz.

Not a test. Runs the default plant through a varying command (a slow sine of
the amplifier input between 0 and 6.5 V, amplifier enabled, noise on) for a
number of steps, repeats it, and reports the best and median cost per step.
The real-time factor is how many simulated seconds one wall-clock second
holds at dt = 1 ms (the bench needs >= 50).

Usage:
    PYTHONPATH=src/deap_sim python3 bench/plant_speed.py [--steps N] [--repeats R] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'src' / p) for p in ('deap_sim', 'deap_model', 'deap_control', 'deap_common')]

from deap_model import DEFAULT_PARAMETERS
from deap_sim.plant import Plant

DT_S = 1e-3


def run_once(steps: int) -> float:
    """Seconds of wall time for ``steps`` plant steps."""
    plant = Plant(DEFAULT_PARAMETERS, seed=0, dt_s=DT_S)
    commands = [3.25 + 3.25 * math.sin(2.0 * math.pi * 0.05 * i * DT_S) for i in range(steps)]
    step = plant.step
    start = time.perf_counter()
    for v_sig in commands:
        step(v_sig, True)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--steps', type=int, default=200_000, help='steps per repeat (default 200000)')
    parser.add_argument('--repeats', type=int, default=5, help='repeats (default 5)')
    parser.add_argument('--out', type=Path, default=REPO / 'bench' / 'results' / 'plant_speed.json',
                        help='JSON output (default bench/results/plant_speed.json)')
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error('--steps and --repeats must be >= 1')

    run_once(min(args.steps, 10_000))  # warm-up
    times = [run_once(args.steps) for _ in range(args.repeats)]
    per_step = [t / args.steps for t in times]
    best, median = min(per_step), statistics.median(per_step)
    result = {
        'benchmark': 'deap_sim.plant.Plant.step',
        'steps_per_repeat': args.steps,
        'repeats': args.repeats,
        'dt_s': DT_S,
        'us_per_step_best': best * 1e6,
        'us_per_step_median': median * 1e6,
        'steps_per_s_median': 1.0 / median,
        'real_time_factor_at_1khz_median': 1.0 / (median / DT_S),
        'python': platform.python_version(),
        'implementation': platform.python_implementation(),
        'machine': platform.machine(),
        'unix_time': time.time(),
    }
    print(f"Plant.step: {result['us_per_step_median']:.2f} us/step median "
          f"({result['us_per_step_best']:.2f} best), {result['steps_per_s_median']:.0f} steps/s, "
          f"real-time factor at 1 kHz: {result['real_time_factor_at_1khz_median']:.0f}x")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + '\n', encoding='utf-8')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
