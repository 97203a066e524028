"""Replay one case of a study: ``ros2 run deap_bench replay_case RESULTS CASE_ID [--bench] [-o OUT]``.

Offline (always): the case is listed again from the folder's ``spec.yaml``
(:func:`deap_study.cases.expand`), its inputs checked against its row of ``results.parquet``
(or of the study's parts, for a study not finished), and run again with the study's own code
(:func:`deap_study.case_run.run_case`); the command prints the case's metrics beside the
table's and says whether they match (a case no file holds yet is run and shown alone), and writes a
time-series picture ``OUT/case-<id>.png`` (the load cell's force, the film's force and the
set point; the high voltage; the fault and breakdown times). The rerun gives the table's
numbers exactly (every column but ``sim_wall_s``): a difference means another version of the
code or of its dependencies, and the command then exits 1.

With ``--bench`` it also writes what the simulated bench (the ROS graph, ``ros2 run
deap_bench bench``) needs to run the same case, and prints the commands:

* ``OUT/case-<id>.params.yaml``, one section per node: ``plant`` (every
  :class:`deap_model.Parameters` field of the case's plant, and its noise seed),
  ``load_cell`` (the calibration C2 of that plant, as the offline driver's), ``hv_amplifier``
  (armed by itself; its clamp and slew from the case's loop), ``force_controller`` (the law,
  its gains and the shared settings of the case; the study's film model: with a ``film:`` in the
  spec, ``OUT/case-<id>.film.yaml`` as its ``film_params_file``),
  ``recorder`` (the bag) and ``experiment`` (the profile file);
* ``OUT/case-<id>.profile.yaml``, the study's staircase as an experiment profile, then a step
  back to its first level (so that the last study step ends after its dwell on the bench too).

What the graph cannot take from the case is printed as a note: the transport delay
(``loop.delay_samples``: the graph has its own), a driver without a slew limit or clamp
(the HV driver always has both), and the noise sequence (the graph's timing differs from
the offline loop's, so the run is the same case, not the same samples).

Errors (no study folder, no such case, a table of another spec, a case that fails to run) are
one line on stderr and exit code 1. A replay that does not match the table exits 1 after its report.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import textwrap
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .cases import Case, case_loop, case_plant, case_values
from .spec import StudySpec

#: Columns that may differ between two runs of a case (the wall time).
UNCOMPARED = frozenset({'sim_wall_s'})
#: Relative tolerance of a float that counts as the same.
REL_TOLERANCE = 1e-9
#: The HV driver's full scale, its ``v_kv_max_v`` when the case's loop has no clamp [V].
HV_FULL_SCALE_V = 10_000.0
#: The HV driver's ``slew_rate_v_per_s`` range; its fastest when the case's loop has no slew limit [V/s].
HV_SLEW_RANGE_V_PER_S = (0.01, 100.0)
#: The plant node's largest noise seed.
PLANT_SEED_MAX = 2**31 - 1
#: The plant node's rate range [Hz].
PLANT_RATE_RANGE_HZ = (10.0, 10000.0)


class ReplayError(Exception):
    """The case cannot be replayed; the message (one line) says why."""


@dataclass
class Replay:
    """A replayed case: what the table says, what the rerun gives, and where they differ.

    Attributes:
        case: the case, as listed from the spec.
        table_row: its row of the results (None: no file holds it yet).
        row: the rerun's row.
        mismatches: ``(column, table value, rerun value)`` of every column that differs.
        wall_s: the rerun's wall time [s].
    """

    case: Case
    table_row: dict[str, Any] | None
    row: dict[str, Any]
    mismatches: list[tuple[str, Any, Any]] = field(default_factory=list)
    wall_s: float = 0.0


# ---------------------------------------------------------------------- reading
def results_folder(path: str | Path) -> Path:
    """The results folder ``path`` names (the folder, or its ``results.parquet``): it must hold ``spec.yaml``."""
    path = Path(path)
    folder = path.parent if path.name == 'results.parquet' else path
    if not (folder / 'spec.yaml').is_file():
        raise ReplayError(f'{folder}: no spec.yaml (a study folder of ros2 run deap_bench sweep)')
    return folder


def find_row(folder: Path, case_id: int) -> tuple[dict[str, Any] | None, str]:
    """The row of case ``case_id`` and the file it is in: ``results.parquet``, else the study's parts
    (a study still running, stopped, or with a failed batch); ``(None, '')`` when no file holds it."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    results = folder / 'results.parquet'
    files = [results] if results.is_file() else sorted((folder / 'parts').glob('batch-*.parquet'))
    for path in files:
        try:
            rows = pq.read_table(path, filters=[('case_id', '==', case_id)]).to_pylist()
        except (OSError, pa.ArrowException) as exc:
            raise ReplayError(f'{path}: cannot read it ({exc})') from None
        if len(rows) > 1:
            raise ReplayError(f'{path}: {len(rows)} rows of case {case_id}, expected one')
        if rows:
            return rows[0], str(path)
    return None, ''


def load_case(folder: Path, case_id: int) -> tuple[StudySpec, Case, dict[str, Any] | None, str]:
    """The spec of ``folder``, case ``case_id`` listed from it, its row in the results (None when no
    file holds it yet) and that file."""
    from .cases import expand
    from .spec import SpecError, load_spec
    try:
        spec = load_spec(folder / 'spec.yaml')
        cases = expand(spec)
    except SpecError as exc:
        raise ReplayError(str(exc)) from None
    if not 0 <= case_id < len(cases):
        raise ReplayError(f'no case {case_id}: the study {spec.study!r} has cases 0..{len(cases) - 1}')
    case = cases[case_id]
    row, where = find_row(folder, case_id)
    if row is not None:
        check_inputs(case, row)
    return spec, case, row, where


def check_inputs(case: Case, row: Mapping[str, Any]) -> None:
    """ReplayError if the table's inputs of the case are not those the spec lists for it."""
    expected: dict[str, Any] = {'law': case.law, 'controller_type': case.controller_type,
                                'grid_index': case.grid_index, 'draw': case.draw, 'seed': case.seed}
    applied = case.values()
    for name in row:
        if name.startswith(('plant.', 'loop.', 'controller.')):
            expected[name] = applied.get(name, math.nan)
    wrong = [name for name, value in expected.items() if name in row and not same(row[name], value)]
    if wrong:
        name = wrong[0]
        raise ReplayError(f'case {case.case_id}: the table has {name} = {row[name]!r}, spec.yaml gives '
                          f'{expected[name]!r}: the results are not of this spec')


def same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN, floats within :data:`REL_TOLERANCE`."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        a, b = float(a), float(b)
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or math.isclose(a, b, rel_tol=REL_TOLERANCE, abs_tol=0.0)
    return a == b


def compare(table_row: Mapping[str, Any], row: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """``(column, table value, rerun value)`` of each column that differs (``sim_wall_s`` aside)."""
    out = []
    for name in dict.fromkeys([*table_row, *row]):
        if name in UNCOMPARED:
            continue
        a, b = table_row.get(name, '<missing>'), row.get(name, '<missing>')
        if not same(a, b):
            out.append((name, a, b))
    return out


# ---------------------------------------------------------------------- offline
def replay_offline(spec: StudySpec, case: Case, table_row: dict[str, Any] | None) -> tuple[Replay, Any]:
    """Run the case again; the :class:`Replay` and the run's time series (a ``ClosedLoopRun``).

    The row and the time series come from one run of the study's own code
    (:func:`deap_study.case_run.run_case_and_series`). Without a
    ``table_row`` there is nothing to compare.

    Raises:
        ReplayError: the case fails to run (the study's batch with it failed the same way).
    """
    from .case_run import CaseError, run_case_and_series
    start = time.perf_counter()
    try:
        row, run = run_case_and_series(case, spec)
    except CaseError as exc:
        raise ReplayError(str(exc)) from None
    wall_s = time.perf_counter() - start
    return Replay(case, table_row, row, compare(table_row, row) if table_row is not None else [], wall_s), run


def write_time_series(run: Any, spec: StudySpec, replay: Replay, path: Path) -> Path:
    """The case's force, set point and high voltage against time, with its fault, as PNG."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    row = replay.row
    fig = Figure(figsize=(9.0, 6.4), layout='constrained')
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    if run.raw_force_n.size:
        top.plot(run.time_s, run.raw_force_n, lw=0.5, color='C0', alpha=0.6, label='load cell (raw_force_n)')
    top.plot(run.time_s, run.force_n, lw=1.0, color='C1', label='film (force_n)')
    top.plot(run.time_s, run.setpoint_n, lw=1.0, ls='--', color='black', drawstyle='steps-post', label='set point')
    top.set_ylabel('force [N]')
    bottom.plot(run.time_s, np.asarray(run.voltage_v) * 1e-3, lw=0.8, color='C3', label='high voltage')
    bottom.set_ylabel('high voltage [kV]')
    bottom.set_xlabel('time [s]')
    marks = []
    if row.get('fault'):
        marks.append((row['fault_time_s'], f'{row["fault"]} would latch', 'red'))
    if math.isfinite(run.breakdown_time_s):
        marks.append((run.breakdown_time_s, 'breakdown', 'purple'))
    for t_s, label, colour in marks:
        if math.isfinite(t_s):
            for ax in (top, bottom):
                ax.axvline(t_s, color=colour, lw=1.2, ls=':', label=label if ax is top else None)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize='small')
    case = replay.case
    params = textwrap.fill(', '.join(f'{k} = {v:.6g}' for k, v in case.values().items()), 110)
    top.set_title(f'{spec.study}, case {case.case_id}: {case.law}, grid point {case.grid_index}, draw {case.draw}'
                  + (f'\n{params}' if params else ''), fontsize='medium')
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format='png', dpi=120)
    return path


# ---------------------------------------------------------------------- the simulated bench
def bench_parameters(spec: StudySpec, case: Case, out_dir: Path
                     ) -> tuple[dict[str, Any], dict[str, Any] | None, list[str]]:
    """What runs ``case`` on the simulated bench: the params file (one section per node); the film
    file the controller's laws model (``film_params_file``), None when the study's film is the default
    one; and the notes on what the graph cannot take from the case."""
    from deap_driver.hv_settings import HvSafetySettings

    values = case_values(case, spec)
    elements = case_loop(case, values)
    plant = case_plant(case, spec)
    notes: list[str] = []
    rate_hz = 1.0 / elements.sample_period_s
    lo, hi = PLANT_RATE_RANGE_HZ
    if not lo <= rate_hz <= hi:
        notes.append(f'loop.sample_period_s {elements.sample_period_s:g} s is outside the plant node\'s rate range; '
                     f'rate_hz {min(max(rate_hz, lo), hi):g} Hz')
        rate_hz = min(max(rate_hz, lo), hi)
    if elements.delay_samples:
        notes.append(f'loop.delay_samples {elements.delay_samples}: the graph has its own transport delay (within '
                     'the sample on the composed bench, more with jitter on a busy machine), not this one')
    driver = HvSafetySettings()
    if elements.driver_v_sig_limit_v > 0.0:
        v_kv_max_v = driver.c11_v + driver.c10_v_per_v * elements.driver_v_sig_limit_v
    else:
        v_kv_max_v = HV_FULL_SCALE_V
        notes.append(f'the case\'s loop has no HV clamp: v_kv_max_v {HV_FULL_SCALE_V:g} V, the amplifier\'s full '
                     'scale')
    v_kv_max_v = min(v_kv_max_v, HV_FULL_SCALE_V)
    slew = elements.driver_slew_v_per_s
    lo, hi = HV_SLEW_RANGE_V_PER_S
    if not lo <= slew <= hi:
        bench_slew = hi if slew <= 0.0 else min(max(slew, lo), hi)   # 0: no slew limit, the fastest there is
        notes.append(f'loop.driver_slew_v_per_s {slew:g} V/s: the HV driver allows {lo:g}-{hi:g} V/s; '
                     f'slew_rate_v_per_s {bench_slew:g}')
        slew = bench_slew
    notes.append(f'the bench\'s profile ends with a step back to {spec.profile.levels_n[0]:g} N, after the study\'s '
                 f'last dwell, so that the last study step ends as the offline one does; its analysis is the extra '
                 'last row')
    seed = case.seed % (PLANT_SEED_MAX + 1)
    notes.append(f'the load-cell noise seed {case.seed} is seed {seed} on the plant node; the graph\'s timing '
                 'differs from the offline loop\'s, so the run is the same case, not the same samples')
    stem = f'case-{case.case_id}'
    film = None
    film_file = ''
    if spec.film:
        film = {'plant': {'ros__parameters': spec.nominal_plant.to_dict()}}
        film_file = str((out_dir / f'{stem}.film.yaml').resolve())
    sections = {
        'plant': {'rate_hz': float(rate_hz), 'seed': int(seed), **plant.to_dict()},
        'load_cell': {'c2_v_per_n': float(plant.load_cell_sensitivity_v_per_n), 'offset_v': 0.0},
        'hv_amplifier': {'auto_activate': True, 'v_kv_max_v': float(v_kv_max_v), 'slew_rate_v_per_s': float(slew)},
        'force_controller': {**controller_section(values), 'measurement_lowpass_hz': float(elements.lowpass_cutoff_hz),
                             'film_params_file': film_file},
        'recorder': {'bag': str((out_dir / f'{stem}-bag').resolve())},
        'experiment': {'profile_file': str((out_dir / f'{stem}.profile.yaml').resolve()), 'bench_timeout_s': 60.0},
    }
    return {node: {'ros__parameters': params} for node, params in sections.items()}, film, notes


def controller_section(values: Mapping[str, Any]) -> dict[str, Any]:
    """The ``force_controller`` parameters of ``values``: the law, its own (nested under its name, as
    in ``config/force_controller.yaml``) and the shared settings; other laws' parameters left out."""
    from deap_control import settings
    law = values['controller_type']
    shared = {spec.name for spec in settings.NODE_LAW_PARAMS}
    out: dict[str, Any] = {'controller_type': law}
    own: dict[str, Any] = {}
    for name, value in values.items():
        if name.startswith(f'{law}.'):
            own[name[len(law) + 1:]] = _plain(value)
        elif name in shared:
            out[name] = _plain(value)
    out[law] = own
    return out


def _plain(value: Any) -> Any:
    """A YAML-plain value (numpy scalars as Python numbers)."""
    return value.item() if hasattr(value, 'item') else value


def profile_mapping(spec: StudySpec, case: Case) -> dict[str, Any]:
    """The study's staircase as an experiment profile (``deap_bench.profiles`` form), with one more
    level, back to the first: the bench's last study step then ends after its dwell, as the offline
    one does (the analysis of a bag runs the last step to the end of the bag, into the HV driver's
    ramp to 0 when the bench stops)."""
    p = spec.profile
    levels = [float(f) for f in p.levels_n]
    return {'name': f'{spec.study}-case-{case.case_id}',
            'description': f'the set-point profile of study {spec.study}, replayed for case {case.case_id}, '
                           f'then back to {levels[0]:g} N',
            'type': 'staircase', 'levels_n': levels + levels[:1], 'dwell_s': float(p.dwell_s),
            'lead_in_s': float(p.lead_in_s)}


def write_bench_files(spec: StudySpec, case: Case, out_dir: Path) -> tuple[Path, Path, list[str], list[str]]:
    """Write the params and profile files (and the film file of a study with its own film); (params path,
    profile path, commands, notes)."""
    params, film, notes = bench_parameters(spec, case, out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f'case-{case.case_id}'
    params_path, profile_path = out_dir / f'{stem}.params.yaml', out_dir / f'{stem}.profile.yaml'
    header = (f'# Case {case.case_id} of study {spec.study} on the simulated bench '
              '(written by ros2 run deap_bench replay_case ... --bench).\n')
    params_path.write_text(header + yaml.safe_dump(params, sort_keys=False), encoding='utf-8')
    if film is not None:
        film_path = Path(params['force_controller']['ros__parameters']['film_params_file'])
        film_path.write_text(f'# The film the laws of study {spec.study} model (its spec\'s film:).\n'
                             + yaml.safe_dump(film, sort_keys=False), encoding='utf-8')
    profile_path.write_text(yaml.safe_dump(profile_mapping(spec, case), sort_keys=False), encoding='utf-8')
    file = shlex.quote(str(params_path.resolve()))
    bag = params['recorder']['ros__parameters']['bag']
    commands = [
        f'ros2 run deap_bench bench --controller --recorder --ros-args --params-file {file}',
        f'ros2 run deap_bench experiment --ros-args --params-file {file}',
        f'ros2 run deap_analysis analyze {shlex.quote(bag)}',
    ]
    if Path(bag).exists():
        notes.append(f'{bag} exists: the recorder refuses it; remove it first')
    return params_path, profile_path, commands, notes


# ---------------------------------------------------------------------- the command
METRIC_COLUMNS = ('steps', 'settled_steps', 'overshoot_pct_max', 'overshoot_pct_mean', 'settling_time_s_max',
                  'settling_time_s_mean', 'steady_state_error_n_max', 'oscillation_amplitude_n_max',
                  'ring_growth_per_s_max', 'stability', 'hv_peak_v', 'fault', 'fault_time_s', 'breakdown', 'stable')


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return repr(value) if isinstance(value, str) else str(value)


def report_lines(folder: Path, spec: StudySpec, replay: Replay, where: str = '') -> list[str]:
    """What the command prints of the offline replay (``where``: the file of the table's row)."""
    case = replay.case
    lines = [f'case {case.case_id} of {folder} (study {spec.study}): {case.law} ({case.controller_type}), '
             f'grid point {case.grid_index}, draw {case.draw}, noise seed {case.seed}']
    lines += [f'  {name} = {value:.6g}' for name, value in case.values().items()]
    lines.append(f'replayed offline in {replay.wall_s:.2f} s ({spec.profile.duration_s:g} s simulated)')
    width = max(len(name) for name in METRIC_COLUMNS)
    table_row = replay.table_row if replay.table_row is not None else {}
    lines.append(f'  {"metric":<{width}}  {"table":>12}  {"replay":>12}')
    for name in METRIC_COLUMNS:
        if name in replay.row or name in table_row:
            a, b = table_row.get(name, '-'), replay.row.get(name, '-')
            flag = '' if same(a, b) or replay.table_row is None else '  <- differs'
            lines.append(f'  {name:<{width}}  {_text(a):>12}  {_text(b):>12}{flag}')
    if replay.row.get('fault_reason'):
        lines.append(f'  fault_reason: {replay.row["fault_reason"]}')
    compared = len([n for n in replay.row if n not in UNCOMPARED])
    if replay.table_row is None:
        lines.append(f'case {case.case_id} is in no results file of {folder} yet (its batch has not run, or '
                     'failed): nothing to compare')
    elif replay.mismatches:
        names = ', '.join(name for name, _, _ in replay.mismatches)
        lines.append(f'the replay does NOT match the table: {len(replay.mismatches)} column(s) differ ({names})')
    else:
        lines.append(f'the replay matches the table ({Path(where).name or "results"}): all {compared} columns '
                     'but sim_wall_s')
    return lines


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='ros2 run deap_bench replay_case',
        description='Run one case of a study again offline, check its metrics against the results table and plot '
                    'it; with --bench, also write the files and print the commands that run it on the simulated '
                    'bench.')
    p.add_argument('results', type=Path, help='the study\'s results folder (with results.parquet and spec.yaml)')
    p.add_argument('case_id', type=int, help='the case (its case_id in results.parquet)')
    p.add_argument('--bench', action='store_true', help='also write the params and profile files of the simulated '
                                                        'bench and print its commands')
    p.add_argument('-o', '--out', type=Path, default=None, help='output folder (default RESULTS/replay)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run deap_bench replay_case``."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        folder = results_folder(args.results)
        spec, case, table_row, where = load_case(folder, args.case_id)
        out_dir = args.out if args.out is not None else folder / 'replay'
        replay, run = replay_offline(spec, case, table_row)
        picture = write_time_series(run, spec, replay, out_dir / f'case-{case.case_id}.png')
        bench = write_bench_files(spec, case, out_dir) if args.bench else None
    except (ReplayError, OSError) as exc:
        print(f'replay_case: error: {exc}', file=sys.stderr)
        return 1
    for line in report_lines(folder, spec, replay, where):
        print(line)
    print(f'time series: {picture}')
    if bench is not None:
        params_path, profile_path, commands, notes = bench
        print(f'simulated bench: {params_path} (plant, load_cell, hv_amplifier, force_controller, recorder, '
              f'experiment) and {profile_path}')
        print(f'  1. {commands[0]}')
        print(f'  2. (another terminal, once it is up) {commands[1]}')
        print(f'  3. once the experiment has exited, Ctrl-C the bench (the recorder closes its bag), then: '
              f'{commands[2]}')
        for note in notes:
            print(f'  note: {note}')
    return 1 if replay.mismatches else 0


if __name__ == '__main__':
    raise SystemExit(main())
