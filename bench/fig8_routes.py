#!/usr/bin/env python3
"""Fig. 8 routes not taken: the PID's ring below 3.1 N on plants with a steeper loop.

Not a test. Reproduces the rows of docs/controllers.md ("Four loop structures")
that today's parameters can express: the spreading strip
(``electrode_spread_modulus_pa`` 28 MPa, 7.72 mm electrodes) with lags only, and
with a transport delay (``LoopElements.delay_samples``). For each route it runs
the PID on :data:`~deap_sim.closed_loop.PAPER_STAIRCASE` offline, prints the
swings of the noise-free film force after each step (signed extremes between
crossings of the ±3 mN band, mN), and then, with the load cell's noise (seeds
0-3, three delays), how often the measured force and the true force reach the
same oscillation verdict (``deap_analysis.metrics``) at 3.1 and 2.8 N, and
the ring's frequency there. About 10 s of CPU per route.

Usage:
    scripts/in-env python bench/fig8_routes.py
"""

from __future__ import annotations

from dataclasses import dataclass

from deap_analysis.loop_report import staircase_metrics
from deap_control import settings
from deap_control.laws.film_model import thickness_table
from deap_model import DEFAULT_PARAMETERS, Parameters
from deap_sim.closed_loop import PAPER_STAIRCASE, ClosedLoopRun, LoopElements, simulate

SEEDS = (0, 1, 2, 3)
LEVELS = (3.4, 3.1, 2.8)
BAND_N = 0.003


@dataclass(frozen=True)
class Route:
    name: str
    plant: dict[str, float]
    delay_samples: int
    kp: float
    ti_s: float
    td_s: float = 0.0


STRIP = {'electrode_spread_modulus_pa': 28e6, 'electrode_width_m': 7.72e-3}
ROUTES = (
    Route('lags only (drive lag 50 ms, amplifier 20 ms)',
          {**STRIP, 'film_drive_tau_s': 0.05, 'amplifier_tau_s': 0.02}, 0, kp=1.53, ti_s=0.0685),
    Route('transport delay 60 samples (drive lag 20 ms)', {**STRIP, 'film_drive_tau_s': 0.02}, 60,
          kp=1.6748, ti_s=0.1673),
    Route('transport delay 25 samples (drive lag 20 ms)', {**STRIP, 'film_drive_tau_s': 0.02}, 25,
          kp=2.2269, ti_s=0.1457),
)


def pid(params: Parameters, route: Route):
    values = {s.name: s.default for s in settings.CONTROLLER_PARAMS}
    values.update({'controller_type': 'pid', 'pid.kp': route.kp, 'pid.ti_s': route.ti_s, 'pid.td_s': route.td_s})
    return settings.build_law(values, params, thickness_table(params))


def swings_mn(run: ClosedLoopRun, index: int) -> list[float]:
    """Signed extremes of the film force about the new set point between band crossings [mN]."""
    t0 = PAPER_STAIRCASE.step_times_s[index]
    to = PAPER_STAIRCASE.levels_n[index + 1]
    sel = (run.time_s >= t0) & (run.time_s < t0 + PAPER_STAIRCASE.dwell_s)
    e = run.force_n[sel] - to
    out, sign, extreme = [], 1.0 if e[0] > 0 else -1.0, 0.0
    for v in e:
        if sign * v < -BAND_N:
            out.append(extreme)
            sign, extreme = -sign, v
        elif sign * v > sign * extreme:
            extreme = v
    out.append(extreme)
    return [round(1e3 * float(x), 1) for x in out[1:]]


def report(route: Route) -> str:
    params = DEFAULT_PARAMETERS.replace(**route.plant)
    quiet = params.replace(load_cell_noise_rms_v=0.0)
    clean = simulate(pid(quiet, route), PAPER_STAIRCASE, params=quiet,
                     elements=LoopElements(delay_samples=route.delay_samples), seed=0)
    lines = [f'### {route.name}: kp {route.kp} V/N, ti_s {route.ti_s} s, td_s {route.td_s} s', '',
             f'- breakdown at {clean.breakdown_time_s:.2f} s (the step to 2.5 N starts at '
             f'{PAPER_STAIRCASE.step_times_s[-1]:.1f} s)']
    first = staircase_metrics(clean.time_s, clean.force_n, PAPER_STAIRCASE)[4.0]
    lines.append(f'- overshoot at 4.0 N: {first.overshoot_pct:.1f} %')
    for k, f in enumerate(PAPER_STAIRCASE.levels_n[1:]):
        if f in LEVELS:
            lines.append(f'- swings after the step to {f} N [mN]: {swings_mn(clean, k)[:7]}')
    agree = {f: 0 for f in LEVELS}
    said = {f: [0, 0] for f in LEVELS}
    freq: dict[float, list[float]] = {f: [] for f in LEVELS}
    runs = 0
    for d in range(route.delay_samples, route.delay_samples + 3):
        for seed in SEEDS:
            run = simulate(pid(params, route), PAPER_STAIRCASE, params=params,
                           elements=LoopElements(delay_samples=d), seed=seed)
            measured = staircase_metrics(run.time_s, run.raw_force_n, PAPER_STAIRCASE)
            true = staircase_metrics(run.time_s, run.force_n, PAPER_STAIRCASE)
            runs += 1
            for f in LEVELS:
                om = measured[f].oscillation_amplitude_n > 0
                ot = true[f].oscillation_amplitude_n > 0
                agree[f] += om == ot
                said[f][0] += om
                said[f][1] += ot
                if om:
                    freq[f].append(measured[f].oscillation_frequency_hz)
    for f in LEVELS:
        fr = (f'{min(freq[f]):.1f}-{max(freq[f]):.1f} Hz' if freq[f] else '-')
        lines.append(f'- {f} N with noise: oscillating by the measured force in {said[f][0]} of {runs} runs, '
                     f'by the true force in {said[f][1]}; the same verdict in {agree[f]} of {runs}; '
                     f'measured frequency {fr}')
    return '\n'.join(lines)


def main() -> int:
    print('\n\n'.join(report(r) for r in ROUTES))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
