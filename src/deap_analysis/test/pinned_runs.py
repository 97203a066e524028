"""Demo-like runs whose step metrics are pinned (``data/pinned_step_metrics.json``).

The offline closed loop of the shipped PID and nonlinear laws over the paper's staircase
(the demo's, at 1 kHz with the load cell's noise), written as the simulated bench's bags,
and a 1-minute synthetic staircase with 20 s holds (several Welch segments each, as an
hours-long run's holds).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from deap_analysis import analyze_run, load_run
from deap_analysis.synthetic import write_bench_run, write_staircase_run
from deap_sim.closed_loop import PAPER_STAIRCASE, simulate
from deap_testing.shipped_laws import nonlinear_from_config, pid_from_config

PINNED = Path(__file__).resolve().parent / 'data' / 'pinned_step_metrics.json'


def write_runs(folder: Path) -> dict[str, Path]:
    """Write the pinned runs' bags under ``folder``; return them by name."""
    bags = {}
    for name, make in (('pid', pid_from_config), ('nonlinear', nonlinear_from_config)):
        run = simulate(make(), PAPER_STAIRCASE)
        bags[name] = write_bench_run(folder / name, t_s=run.time_s, setpoint_n=run.setpoint_n,
                                     measured_force_n=run.raw_force_n, true_force_n=run.force_n,
                                     load_cell_force_n=run.load_cell_force_n,
                                     voltage_v=run.voltage_v, controller_type=name)
    bags['staircase'] = write_staircase_run(
        folder / 'staircase', duration_s=60.0, rate_hz=1000.0, initial_n=4.0,
        steps=[(20.0, 3.6), (40.0, 3.2)], noise_n=0.002, zeta=0.35, wn_rad_s=10.0,
        include_actuator=False)
    return bags


def step_metrics_of(bags: dict[str, Path]) -> dict[str, list[dict[str, Any]]]:
    """Every step's metrics of every run (and of the true force where the run has it)."""
    out = {}
    for name, bag in bags.items():
        run = load_run(bag)
        for force in ('measured', 'true') if len(run.actuator) else ('measured',):
            steps = analyze_run(run, force=force).steps
            out[f'{name}/{force}'] = [
                {k: (None if isinstance(v, float) and math.isnan(v) else v)
                 for k, v in dataclasses.asdict(s).items()} for s in steps]
    return out
