"""``analyze``: metrics, tables and figures of recorded runs.

Usage::

    analyze BAG [--compare BAG2] [--out DIR] [--json FILE]
            [--band 0.01] [--band-basis step|setpoint] [--min-step 0.001]
            [--model MODULE:CALLABLE] [--force measured|true] [--no-plots]

Prints a Markdown table of the step metrics of BAG (both runs in one table with
``--compare``), writes PNG figures to DIR (default ``./<bag name>_analysis``) and the
metrics as JSON to FILE. ``--model`` names a callable ``F(V)`` [V -> N] for the
open-loop comparison of a ramp run (e.g. one built on ``deap_model``). ``--force``
chooses the force of the step metrics: the load cell's ``/load_cell/wrench`` (default) or
the simulator's ground truth ``/sim/actuator_state``; the table says which, and the band
rule (:mod:`.metrics`).

A damaged bag is analysed from what is readable: each damaged part is one line
``analyze: warning: FILE: byte N: what is wrong; what was skipped`` on stderr (a damaged
chunk costs its own messages only), and the exit status stays 0. An unusable ``metadata.yaml``
is a warning too when the bag's ``.mcap`` files can be read without it.

Exit status: 0 on success (also with warnings), 1 if a bag cannot be read at all or not
analysed (one line ``analyze: error: ...``), 2 on bad usage.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from deap_bag.reader import BagError

from .loader import RunData, load_for_cli
from .open_loop import ForceModel, ramp_samples
from .plots import figure_comparison, figure_force_vs_voltage, figure_run, save_png
from .report import RunReport, comparison_table_markdown, open_loop_markdown, steps_table_markdown
from .run_stream import analyze_bag


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='analyze',
        description='Step-response metrics, tables and figures of DEAP bench runs (rosbag2 MCAP bags).',
    )
    p.add_argument('bag', type=Path, help='bag folder (or .mcap file) of the run')
    p.add_argument('--compare', type=Path, metavar='BAG2', help='a second run to compare with')
    p.add_argument('--out', type=Path, metavar='DIR', help='folder for the PNG figures')
    p.add_argument('--json', type=Path, metavar='FILE', help='write the metrics as JSON here')
    p.add_argument('--band', type=float, default=0.01, help='settling band fraction (default 0.01 = 1 %%)')
    p.add_argument('--band-basis', choices=('step', 'setpoint'), default='step',
                   help='band relative to the step size (default) or to the set point')
    p.add_argument('--min-step', type=float, default=1e-3, metavar='N',
                   help='smallest set-point change counted as a step [N] (default 0.001)')
    p.add_argument('--model', metavar='MODULE:CALLABLE', help='force model F(V) for an open-loop run')
    p.add_argument('--force', choices=('measured', 'true'), default='measured',
                   help='force for the step metrics: the load cell\'s /load_cell/wrench (default, all a real '
                        'bench has) or the simulator\'s /sim/actuator_state')
    p.add_argument('--no-plots', action='store_true', help='do not write figures')
    return p


def load_model(spec: str) -> ForceModel:
    """Import ``module:callable`` (dots allowed in both parts).

    Raises:
        ValueError: Bad spec, missing module or attribute, or not callable.
    """
    if ':' not in spec:
        raise ValueError(f'--model must be MODULE:CALLABLE, got {spec!r}')
    mod_name, attr = spec.split(':', 1)
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ValueError(f'--model: cannot import {mod_name!r}: {exc}') from None
    for part in attr.split('.'):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f'--model: {mod_name!r} has no attribute {attr!r}') from None
    if not callable(obj):
        raise ValueError(f'--model: {spec} is not callable')
    return obj


def _jsonable(obj: Any) -> Any:
    """Replace non-finite floats by None, recursively (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float('inf'), float('-inf')) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def _slug(text: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', text).strip('_') or 'run'


def _check_bench_topics(run: RunData, path: Path) -> None:
    """Raise :class:`~deap_bag.reader.BagError` when ``run`` has none of the bench topics."""
    if not (len(run.force) or len(run.setpoint) or len(run.hv_voltage)):
        if run.damage:
            raise BagError(f'no message of the bench topics in {path} can be read: {run.damage[0]}'
                           + (f' (and {len(run.damage) - 1} more damaged part(s))' if len(run.damage) > 1 else ''))
        raise BagError(f'{path} holds none of the bench topics (/load_cell/wrench, /force_setpoint, '
                       '/hv_amplifier/voltage)')


def _figures(run: RunData, report: RunReport, out: Path, model: ForceModel | None) -> list[Path]:
    name = _slug(run.path.name if run.path.is_dir() else run.path.stem)
    paths = [save_png(figure_run(run), out / f'{name}_time.png')]
    if len(run.force) and len(run.hv_voltage):
        v, f = ramp_samples(run, until_breakdown=not report.steps)
        paths.append(save_png(figure_force_vs_voltage(v, f, model, run.label), out / f'{name}_force_vs_voltage.png'))
    return paths


def _machine_pauses(bag: Path) -> list[tuple[float, float]] | None:
    """The machine pauses the demo's probe saw, from the run folder the bag lies in (its
    ``machine_probe.json``, :mod:`deap_common.machine_probe`), or None where there is none."""
    from deap_common.machine_probe import ProbeResult
    folder = Path(bag).resolve()
    for run_dir in (folder.parent, folder.parent.parent):
        if (result := ProbeResult.read_run_folder(run_dir)) is not None:
            return result.pauses
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``analyze`` console command."""
    args = _parser().parse_args(argv)
    err = sys.stderr
    if not 0 < args.band < 1:
        print(f'analyze: error: --band must be in (0, 1), got {args.band}', file=err)
        return 2
    try:
        model = load_model(args.model) if args.model else None
    except ValueError as exc:
        print(f'analyze: error: {exc}', file=err)
        return 2
    paths = [args.bag] + ([args.compare] if args.compare else [])
    runs: list[RunData] = []
    reports: list[RunReport] = []

    def analysed(path: Path) -> RunData:   # one pass over the bag: the report, the figures' envelopes
        report, run = analyze_bag(path, settling_band=args.band, band_basis=args.band_basis,
                                  min_step_n=args.min_step, model=model, force=args.force,
                                  machine_pauses=_machine_pauses(path))
        _check_bench_topics(run, path)
        reports.append(report)
        return run

    for path in paths:
        try:
            run = load_for_cli(path, 'analyze', err, load=analysed, passthrough=(ValueError,))
        except ValueError as exc:
            print(f'analyze: error: {exc}', file=err)
            return 1
        if run is None:
            return 1
        runs.append(run)

    for run, rep in zip(runs, reports):
        if not run.complete:
            print(f'note: {run.path} is unfinished (writer did not close it); analysed up to its last '
                  'complete chunk. Recover it with: python -m deap_bag.recover', file=err)
        for msg in rep.skipped_steps:
            print(f'note: skipped a step: {msg}', file=err)
    if len(reports) == 2:
        print(comparison_table_markdown(*reports))
    else:
        print(steps_table_markdown(reports[0]))
    for rep in reports:
        if rep.open_loop is not None:
            print()
            print(open_loop_markdown(rep))

    if not args.no_plots:
        out = args.out or Path.cwd() / f'{_slug(args.bag.name if args.bag.is_dir() else args.bag.stem)}_analysis'
        written: list[Path] = []
        for run, rep in zip(runs, reports):
            written += _figures(run, rep, out, model)
        if len(runs) == 2:
            written.append(save_png(figure_comparison(*runs), out / 'comparison.png'))
        print(f'\nfigures: {", ".join(str(p) for p in written)}', file=err)

    if args.json:
        doc = _jsonable({'runs': [rep.to_dict() for rep in reports]})
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2, default=str, allow_nan=False), encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
