"""Part 1 of the closed-loop benchmark: the paper's staircase simulated offline, no ROS.

``deap_sim.closed_loop.simulate`` runs the paper's staircase
(``deap_sim.closed_loop.PAPER_STAIRCASE``) with the gains of
``src/deap_control/config/force_controller.yaml``, both laws; the real-time
factor is simulated seconds per wall-clock second (median of ``repeats``).
``bench/closed_loop_latency.py`` runs it first (``--no-batch`` skips it).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import REPO


def controller_values(yaml_path: Path) -> dict[str, Any]:
    """The controller's parameter values: the ParamSpec defaults overlaid with ``yaml_path``."""
    import yaml

    from deap_control.settings import CONTROLLER_PARAMS
    values: dict[str, Any] = {spec.name: spec.default for spec in CONTROLLER_PARAMS}
    doc = yaml.safe_load(yaml_path.read_text(encoding='utf-8'))
    params = doc['force_controller']['ros__parameters']

    def flatten(prefix: str, node: Any) -> None:
        for key, value in node.items():
            name = f'{prefix}{key}'
            if isinstance(value, dict):
                flatten(name + '.', value)
            elif name in values:
                values[name] = value
    flatten('', params)
    return values


def batch_staircase(repeats: int = 3,
                    yaml_path: Path = REPO / 'src' / 'deap_control' / 'config' / 'force_controller.yaml'
                    ) -> dict[str, Any]:
    """Real-time factor of ``simulate`` on the paper's staircase with the YAML gains, per law."""
    from deap_control.settings import build_law
    from deap_sim.closed_loop import PAPER_STAIRCASE, LoopElements, simulate

    values = controller_values(yaml_path)
    elements = LoopElements(lowpass_cutoff_hz=float(values['measurement_lowpass_hz']))
    out: dict[str, Any] = {'profile': {'levels_n': list(PAPER_STAIRCASE.levels_n),
                                       'dwell_s': PAPER_STAIRCASE.dwell_s,
                                       'lead_in_s': PAPER_STAIRCASE.lead_in_s,
                                       'duration_s': PAPER_STAIRCASE.duration_s},
                           'gains_from': str(yaml_path.relative_to(REPO)), 'repeats': repeats,
                           'sample_period_s': elements.sample_period_s, 'laws': {}}
    for law_name in ('pid', 'nonlinear'):
        law_values = {**values, 'controller_type': law_name}
        walls, cpus, simulated_s, breakdown = [], [], 0.0, math.nan
        for _ in range(repeats):
            law = build_law(law_values)
            w0, c0 = time.perf_counter(), time.thread_time()
            run = simulate(law, PAPER_STAIRCASE, elements=elements)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.thread_time() - c0)  # this thread only: idle BLAS threads may spin
            simulated_s = len(run.time_s) * elements.sample_period_s
            breakdown = run.breakdown_time_s
        wall = statistics.median(walls)
        out['laws'][law_name] = {
            'simulated_s': simulated_s,
            'breakdown_time_s': breakdown,
            'wall_s_median': wall,
            'cpu_s_median': statistics.median(cpus),
            'us_per_step': wall / (simulated_s / elements.sample_period_s) * 1e6,
            'real_time_factor': simulated_s / wall,
            'real_time_factor_cpu': simulated_s / statistics.median(cpus),
        }
    return out


def print_batch(r: dict[str, Any]) -> None:
    print(f"batch staircase ({r['profile']['duration_s']:g} s, gains of {r['gains_from']}):")
    for name, law in r['laws'].items():
        note = (f", film broke down at {law['breakdown_time_s']:.3f} s"
                if math.isfinite(law['breakdown_time_s']) else '')
        print(f"  {name:9s} {law['simulated_s']:.3f} s simulated in {law['wall_s_median']:.3f} s: "
              f"{law['real_time_factor']:.0f}x real time ({law['real_time_factor_cpu']:.0f}x in CPU time; "
              f"{law['us_per_step']:.1f} us/step{note})")


__all__ = ['batch_staircase', 'controller_values', 'print_batch']
