#!/usr/bin/env python3
"""Benchmark of the robustness studies (``deap_study``): cases per second on one and two Dask workers,
the time of a 1000-case study, the overhead per case, and what batching cases into one vectorised
simulation could gain.

Not a test. In one run, on the paper's staircase (``deap_sim.closed_loop.PAPER_STAIRCASE``, 17 s
simulated per case) with the nonlinear law and a Monte-Carlo cloud of the film (thickness, eps_r,
C11, load-cell noise):

1. **in-process reference**: ``run_case`` of a few cases in this process, no Dask: the wall per case
   and its ``sim_wall_s`` (law, simulation, metrics, faults: what a case costs by itself);
2. **one worker, then two**: a LocalCluster (``deap_study.runner``'s, one single-threaded worker
   process per core) started and warmed up (every worker imports the case code), then
   ``run_study`` of the first ``--scaling-cases`` cases with that client: cases per second, and the
   speed-up of two workers over one (target >= 1.8x on this 2-core machine). The two runs must give
   the same rows (every column but ``sim_wall_s``);
3. **the study**: ``--cases`` cases (default 1000) on the two-worker cluster: wall time, cases/s;
   also as a user sees it, cluster start included;
4. **overhead per case**: the Dask path's wall per case (wall x workers / cases) against the cases'
   own ``sim_wall_s``, in % (target <= 10 %);
5. **batching**: one case taken apart (``run_case``, ``simulate``, the plant's steps and the law's
   updates alone), the cost per tick of a numpy stand-in of the plant and the loop over K cases, and the
   per-case time a batched simulation (plant and loop as arrays, each case's law called once per tick)
   would then give; the printed notes say what it would gain and why the project does not batch.

Usage:
    scripts/in-env python bench/study_speed.py [--cases 1000] [--scaling-cases 120] [--out PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS_DIR, wait_for_quiet_machine, write_result

#: The Monte-Carlo cloud of the benchmark's study (about the default film).
VARY = {
    'plant.film_thickness_m': {'uniform': [0.9, 1.1], 'relative': True},
    'plant.relative_permittivity': {'uniform': [0.95, 1.05], 'relative': True},
    'plant.amplifier_offset_c11_v': {'normal': [210.0, 15.0]},
    'plant.load_cell_noise_rms_v': {'lognormal': [9.0e-7, 0.3]},
}
SPEEDUP_TARGET = 1.8
OVERHEAD_TARGET_PCT = 10.0
#: Cases batched into one vectorised step, tried by the batching estimate.
BATCH_SIZES = (1, 8, 32, 128, 512)


def study_spec(draws: int, law: str) -> Any:
    """The benchmark's study: ``law`` on the paper staircase, ``draws`` draws of :data:`VARY`."""
    from deap_study.spec import StudySpec
    return StudySpec.from_mapping({'study': 'study-speed', 'seed': 2026, 'laws': [{'controller_type': law}],
                                   'monte_carlo': {'draws': draws, 'vary': VARY}}, source='bench/study_speed.py')


def in_process(spec: Any, n: int) -> dict[str, float]:
    """Wall and ``sim_wall_s`` per case of ``run_case`` on the first ``n`` cases, here, no Dask."""
    from deap_study.case_run import run_case
    from deap_study.cases import expand
    cases = expand(spec)[:n]
    run_case(cases[0], spec)   # warm-up: imports, the nominal thickness table
    start = time.perf_counter()
    rows = [run_case(c, spec) for c in cases]
    wall = time.perf_counter() - start
    sim = sum(r['sim_wall_s'] for r in rows)
    return {'cases': n, 'wall_per_case_s': wall / n, 'sim_wall_per_case_s': sim / n,
            'real_time_factor': spec.profile.duration_s / (sim / n)}


def _warm(client: Any) -> None:
    """Every worker imports the case code (what its first task would otherwise pay)."""
    def load() -> bool:
        import deap_study.case_run  # noqa: F401
        from deap_study.spec import film_thickness
        film_thickness()   # the default film's thickness table, built once per process
        return True
    client.run(load)


def run_on(client: Any, spec: Any, out_dir: Path) -> tuple[Any, list[dict[str, Any]]]:
    """``run_study`` of ``spec`` with ``client``; its result and rows."""
    import pyarrow.parquet as pq

    from deap_study.runner import run_study
    result = run_study(spec, out_dir, client=client, progress=False)
    return result, pq.read_table(result.results_parquet).to_pylist()


def same_rows(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    """Rows equal in every column but ``sim_wall_s`` (NaN equal to NaN)."""
    def key(row: dict[str, Any]) -> dict[str, Any]:
        return {k: ('nan' if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()
                if k != 'sim_wall_s'}
    return len(a) == len(b) and all(key(x) == key(y) for x, y in zip(a, b))


def dask_figures(result: Any, workers: int) -> dict[str, float]:
    """Cases/s, wall and simulation per case, and the overhead of the Dask path, of one study."""
    wall_per_case = result.wall_s * workers / result.cases
    sim_per_case = result.sim_wall_s / result.cases
    return {'workers': workers, 'cases': result.cases, 'batch_size': result.batch_size, 'batches': result.batches,
            'wall_s': result.wall_s, 'cases_per_s': result.cases / result.wall_s,
            'worker_wall_per_case_s': wall_per_case, 'sim_wall_per_case_s': sim_per_case,
            'overhead_pct': 100.0 * (wall_per_case / sim_per_case - 1.0)}


# --------------------------------------------------------------------------- batching estimate
def _best_of(repeats: int, run: Any) -> float:
    """The shortest of ``repeats`` wall times of ``run()`` [s] (the machine's other work only adds)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return min(times)


def case_parts(spec: Any, repeats: int = 3) -> dict[str, float]:
    """One case taken apart (best of ``repeats`` each): ``run_case``; ``simulate``; the plant's steps
    alone (the run's V_sig replayed); the law's updates alone (the run's set point and measured force
    replayed); the loop's own work (``simulate`` less both); metrics, faults and the law's build
    (``run_case`` less ``simulate``)."""
    from deap_sim.closed_loop import simulate
    from deap_sim.plant import Plant
    from deap_study.case_run import run_case
    from deap_study.cases import build_law, case_loop, case_plant, case_values, expand

    case = expand(spec)[0]
    run_case(case, spec)
    t_case = _best_of(repeats, lambda: run_case(case, spec))
    values = case_values(case, spec)
    elements = case_loop(case, values)
    plant_params = case_plant(case, spec)
    runs = []

    def sim() -> None:
        law = build_law(values, elements, spec.nominal_plant)
        runs.append(simulate(law, spec.profile, params=plant_params, elements=elements, seed=case.seed))
    t_sim = _best_of(repeats, sim)
    run = runs[-1]
    v_sig = run.v_sig_v.tolist()

    def plant_steps() -> None:
        step = Plant(plant_params, seed=case.seed, dt_s=elements.sample_period_s).step
        for u in v_sig:
            step(u, True)
    t_plant = _best_of(repeats, plant_steps)
    samples = list(zip(run.setpoint_n.tolist(), run.measured_force_n.tolist(), run.time_s.tolist()))

    def law_updates() -> None:
        law = build_law(values, elements, spec.nominal_plant)
        law.reset(command_v=0.0)
        update = law.update
        for sp, f, t in samples:
            update(sp, f, t)
    t_law = _best_of(repeats, law_updates)
    return {'ticks': len(run.time_s), 'run_case_s': t_case, 'simulate_s': t_sim, 'plant_steps_s': t_plant,
            'law_updates_s': t_law, 'loop_own_s': max(0.0, t_sim - t_plant - t_law),
            'metrics_faults_build_s': max(0.0, t_case - t_sim),
            'plant_share_pct': 100.0 * t_plant / t_case,
            'per_case_share_pct': 100.0 * (t_law + max(0.0, t_case - t_sim)) / t_case}


def vector_tick_s(k: int, ticks: int = 2000) -> float:
    """Seconds per tick of a numpy stand-in of one tick of ``simulate`` over ``k`` cases without the law:
    the plant (``Plant.step``'s operations: amplifier lag, slew and clip; four Newton steps on
    ln u + a/u^2; the breakdown test; Eq. 13; three Prony states; the clamp mode's 2x2 update; noise and
    quantisation) and the loop (the transport delay, the HV driver's clamp and slew, the measurement
    low-pass, the set point) and the hand-over of each case's float to its law and back (the laws
    themselves not run). The same operations, not the same physics: a cost, not a model."""
    import numpy as np
    rng = np.random.default_rng(0)
    v = np.zeros(k)
    u = np.ones(k)
    h = np.zeros((3, k))
    x_prev = np.zeros(k)
    force = np.full(k, 4.6)
    rate = np.zeros(k)
    filtered = np.full(k, 4.6)
    applied = np.zeros(k)
    broken = np.zeros(k, dtype=bool)
    pending = np.zeros((2, k))
    levels = np.array([4.3, 4.0, 3.7])
    command = np.full(k, 3.0)
    decay = np.array([0.999, 0.9999, 0.99999])[:, None]
    coeff = np.array([-0.01, -0.01, -0.01])[:, None]
    start = time.perf_counter()
    for i in range(ticks):
        pending[i % 2] = command
        delivered = np.minimum(pending[(i + 1) % 2], 6.76)
        applied = np.clip(delivered, applied - 0.02, applied + 0.02)
        target = np.clip(1071.0 * applied + 210.0, 0.0, 10_000.0)
        v = v + np.clip((target - v) * 0.095, -20.0, 20.0)
        a = 1e-9 * v * v
        for _ in range(4):
            inv = 1.0 / u
            inv2 = inv * inv
            u = u - (np.log(u) + a * inv2) / (inv - 2.0 * a * inv2 * inv)
        z = 2.2e-5 * u
        broken |= v >= 4e8 * u ** -1.2 * z
        f_es = np.where(broken, 0.0, 1e-12 * v * v / z)
        h = decay * h + coeff * (f_es - x_prev)
        x_prev = f_es
        film = 4.6 - (f_es + h.sum(axis=0))
        deviation = force - film
        force, rate = film + 0.99 * deviation + 1e-3 * rate, -0.06 * deviation + 0.99 * rate
        raw = np.clip(np.round((1.35e-4 * force + rng.normal(0.0, 9e-7, k)) * 8.6e8), -8e6, 8e6) / 1.16e5
        filtered = filtered + 0.0187 * (raw - filtered)
        # each case's law gets its floats and gives one back: [law.update(sp, f, t) for f in ...]
        error = (filtered - levels[min(i // 1000, 2)]).tolist()
        command = np.clip(np.array(error) + 3.0, 0.0, 10.0)
    return (time.perf_counter() - start) / ticks


def batching(spec: Any) -> dict[str, Any]:
    """The batching estimate (module docstring, 5): a batched ``simulate`` that stepped the plant and
    the loop of K cases as numpy arrays and called each case's law once per tick."""
    parts = case_parts(spec)
    ticks = parts['ticks']
    per_case = parts['law_updates_s'] + parts['metrics_faults_build_s']
    per_k = {}
    for k in BATCH_SIZES:
        tick = vector_tick_s(k)
        case_s = per_case + ticks * tick / k
        per_k[str(k)] = {'vector_tick_us': tick * 1e6, 'vectorised_per_case_s': ticks * tick / k,
                         'case_s': case_s, 'speedup': parts['run_case_s'] / case_s}
    return {'one_case': parts, 'batched': per_k, 'speedup_bound': parts['run_case_s'] / per_case}


# --------------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--cases', type=int, default=1000, help='cases of the study (default 1000)')
    parser.add_argument('--scaling-cases', type=int, default=120,
                        help='cases of the one-worker / two-worker comparison (default 120)')
    parser.add_argument('--reference-cases', type=int, default=6, help='cases run in-process (default 6)')
    parser.add_argument('--law', default='nonlinear', help='the law of the study (default nonlinear)')
    parser.add_argument('--workers', type=int, default=2, help='workers of the scaled run (default 2)')
    parser.add_argument('--no-batching', action='store_true', help='skip the batching estimate')
    parser.add_argument('--wait-load', type=float, default=None, metavar='LOAD',
                        help='first wait (up to 10 min) for the 1-minute load average to fall below LOAD')
    parser.add_argument('--out', type=Path, default=RESULTS_DIR / 'study_speed.json',
                        help='JSON output (default bench/results/study_speed.json)')
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if min(args.cases, args.scaling_cases, args.reference_cases) < 1 or args.workers < 2:
        parser.error('--cases, --scaling-cases and --reference-cases must be >= 1, --workers >= 2')
    if args.wait_load is not None:
        wait_for_quiet_machine(args.wait_load, check_every_s=15.0, max_wait_s=600.0)
    scaling = study_spec(args.scaling_cases, args.law)
    study = study_spec(args.cases, args.law)
    out: dict[str, Any] = {'law': args.law, 'profile_s': study.profile.duration_s, 'vary': VARY}
    print(f'study_speed: {args.law} on the paper staircase ({study.profile.duration_s:g} s simulated per case)')
    ref = in_process(scaling, args.reference_cases)
    out['in_process'] = ref
    print(f'in-process run_case: {ref["wall_per_case_s"] * 1e3:.0f} ms per case '
          f'(sim_wall_s {ref["sim_wall_per_case_s"] * 1e3:.0f} ms, {ref["real_time_factor"]:.0f}x real time)')
    _dask_runs(args, scaling, study, out)
    if not args.no_batching:
        _batching_report(scaling, out)
    path = write_result('study_speed', out, args.out)
    print(f'wrote {path}')
    return 0


def _dask_runs(args: argparse.Namespace, scaling: Any, study: Any, out: dict[str, Any]) -> None:
    """The scaling runs on 1 and ``args.workers`` workers and the big study on the latter, into ``out``."""
    from deap_study.runner import connected

    tmp = Path(tempfile.mkdtemp(prefix='study_speed_'))
    try:
        runs: dict[str, Any] = {}
        rows: dict[int, list[dict[str, Any]]] = {}
        for workers in (1, args.workers):
            t0 = time.perf_counter()
            with connected(None, workers) as client:
                _warm(client)
                start_s = time.perf_counter() - t0
                result, rows[workers] = run_on(client, scaling, tmp / f'scaling-{workers}')
                fig = dask_figures(result, workers)
                fig['cluster_start_s'] = start_s
                fig['load_average_1min_after'] = os.getloadavg()[0]
                runs[str(workers)] = fig
                print(f'{workers} worker{"s" if workers > 1 else ""}: {fig["cases"]} cases in {fig["wall_s"]:.1f} s = '
                      f'{fig["cases_per_s"]:.2f} cases/s (batches of {fig["batch_size"]}; cluster start and warm-up '
                      f'{start_s:.1f} s); overhead {fig["overhead_pct"]:+.1f} % of the cases\' own '
                      f'{fig["sim_wall_per_case_s"] * 1e3:.0f} ms')
                if workers > 1:
                    t1 = time.perf_counter()
                    result, _ = run_on(client, study, tmp / 'study')
                    big = dask_figures(result, workers)
                    big['with_cluster_start_s'] = start_s + (time.perf_counter() - t1)
                    big['load_average_1min_after'] = os.getloadavg()[0]
                    out['study'] = big
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out['scaling'] = runs
    out['same_rows_1_and_n_workers'] = same_rows(rows[1], rows[args.workers])
    out['targets'] = _targets(args, runs, out['study'])
    big = out['study']
    speedup = out['targets']['speedup']['value']
    print(f'{args.cases}-case study on {args.workers} workers: {big["wall_s"]:.1f} s '
          f'({big["with_cluster_start_s"]:.1f} s with the cluster start) = {big["cases_per_s"]:.2f} cases/s; '
          f'overhead {big["overhead_pct"]:+.1f} % of the cases\' own {big["sim_wall_per_case_s"] * 1e3:.0f} ms')
    print(f'speed-up 1 -> {args.workers} workers: {speedup:.2f}x (target >= {SPEEDUP_TARGET}x: '
          f'{"met" if speedup >= SPEEDUP_TARGET else "MISSED"}); overhead per case on 1 worker '
          f'{runs["1"]["overhead_pct"]:.1f} % (target <= {OVERHEAD_TARGET_PCT:g} %: '
          f'{"met" if runs["1"]["overhead_pct"] <= OVERHEAD_TARGET_PCT else "MISSED"}); '
          f'rows of 1 and {args.workers} workers identical: {out["same_rows_1_and_n_workers"]}')


def _targets(args: argparse.Namespace, runs: dict[str, Any], big: dict[str, Any]) -> dict[str, Any]:
    """The benchmark's targets and figures (``common.target_rows`` prints them)."""
    speedup = runs[str(args.workers)]['cases_per_s'] / runs['1']['cases_per_s']
    return {
        'speedup': {'figure': f'1 -> {args.workers} workers', 'value': speedup, 'fmt': '{:.2f}x',
                    'target': f'>= {SPEEDUP_TARGET}x', 'met': speedup >= SPEEDUP_TARGET},
        'overhead': {'figure': 'Dask overhead per case (1 worker)', 'value': runs['1']['overhead_pct'],
                     'fmt': '{:.1f} %', 'target': f'<= {OVERHEAD_TARGET_PCT:g} %',
                     'met': runs['1']['overhead_pct'] <= OVERHEAD_TARGET_PCT},
        'overhead_scaled': {'figure': f'Dask overhead per case ({args.workers} workers, {args.cases}-case study)',
                            'value': big['overhead_pct'], 'fmt': '{:.1f} %',
                            'target': f'<= {OVERHEAD_TARGET_PCT:g} %',
                            'met': big['overhead_pct'] <= OVERHEAD_TARGET_PCT},
        'study_s': {'figure': f'{args.cases}-case study on {args.workers} workers', 'value': big['wall_s'],
                    'fmt': '{:.0f} s', 'target': '(figure)', 'met': None},
    }


def _batching_report(scaling: Any, out: dict[str, Any]) -> None:
    """The estimate of batching cases into one vectorised simulation, printed and into ``out``."""
    b = batching(scaling)
    out['batching'] = b
    one = b['one_case']
    print(f'one case taken apart ({one["ticks"]} ticks, best of 3): run_case {one["run_case_s"] * 1e3:.0f} ms = '
          f'simulate {one["simulate_s"] * 1e3:.0f} ms (plant steps {one["plant_steps_s"] * 1e3:.0f} ms, law '
          f'updates {one["law_updates_s"] * 1e3:.0f} ms, the loop\'s own {one["loop_own_s"] * 1e3:.0f} ms) + '
          f'metrics, HV driver detectors and build {one["metrics_faults_build_s"] * 1e3:.0f} ms')
    for k, v in b['batched'].items():
        print(f'  plant and loop as numpy over K={k:>3s} cases: {v["vector_tick_us"]:6.1f} us per tick = '
              f'{v["vectorised_per_case_s"] * 1e3:6.1f} ms per case -> {v["case_s"] * 1e3:4.0f} ms per case '
              f'({v["speedup"]:.2f}x)')
    print(f'  bound (plant and loop free; law, metrics and detectors per case): {b["speedup_bound"]:.2f}x')
    best_k, best = max(b['batched'].items(), key=lambda kv: kv[1]['speedup'])
    notes = [
        f'Batching K cases into one vectorised simulation (plant and loop as numpy arrays over the cases, each '
        f'case\'s law called once per tick) would make a case at best {best["speedup"]:.2f}x faster (K = '
        f'{best_k}; at most {b["speedup_bound"]:.2f}x if the plant and the loop cost nothing). What stays per '
        f'case is {one["per_case_share_pct"]:.0f} % of it: the laws are per-case Python objects built through '
        'the law registry (a lab\'s own law is a plug-in with its own state, stepped by its update()), and '
        'the HV driver\'s fault detectors and the step metrics run per sample / per step per case. These are '
        'estimates from a stand-in kernel with the operations of Plant.step and the loop, not a vectorised '
        'plant: one would be a second implementation of deap_sim.plant.Plant and closed_loop.simulate to keep '
        'equal to them (noise streams, breakdown stops a case mid-batch). Not done here; the studies scale '
        'with worker processes, one case at a time each, no shared state.']
    out['notes'] = notes
    print('notes: ' + notes[0])


if __name__ == '__main__':
    sys.exit(main())
