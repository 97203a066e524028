"""``sweep``: run a robustness study of the force laws on Dask (:mod:`.runner`).

Usage::

    ros2 run deap_bench sweep SPEC.yaml -o RESULTS/ [--scheduler tcp://HOST:PORT] [--workers N]
                                                    [--batch-size N]

Expands SPEC.yaml (:mod:`.spec`, :mod:`.cases`) into cases, runs them in batches on a local
Dask cluster (one single-threaded worker process per usable core, or ``--workers N``) or
on the running cluster at ``--scheduler``, and writes RESULTS/ (:mod:`.store`): a Parquet
part per batch as it finishes, then ``results.parquet``, ``results.csv`` and
``summary.csv``. The cluster, the dashboard link and one line per finished batch (cases
done/total, elapsed, ETA) go to stderr; the summary per law to stdout.

The same command on the same RESULTS/ resumes a study that was interrupted: only the
batches whose part is missing run, and the final tables are those of an uninterrupted
study. A RESULTS/ of another spec, or started with another ``--batch-size``, is refused.
SIGTERM stops a study as Ctrl-C does.

A cluster of its own (the workers need the project's environment, and one thread each)::

    scripts/in-env dask scheduler                                   # prints tcp://HOST:8786
    scripts/in-env dask worker tcp://HOST:8786 --nthreads 1 --nworkers 2   # on every machine
    ros2 run deap_bench sweep SPEC.yaml -o RESULTS/ --scheduler tcp://HOST:8786

On a batch system or Kubernetes, dask-jobqueue or dask-kubernetes start the scheduler and
workers; their scheduler address goes to ``--scheduler`` the same way. Only the client
writes RESULTS/ (the workers need no shared disk).

Exit status: 0 when the tables are written; 1 on a bad spec, an unusable folder, an
unreachable scheduler or a failed batch (one line ``sweep: error: ...``); 130 on Ctrl-C
(the cluster is closed, the parts written stay, the message repeats the command that
resumes; 143 on SIGTERM); 2 on bad usage.
"""

from __future__ import annotations

import argparse
import math
import shlex
import signal
import sys
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

#: How the command is typed (the resume hint repeats it).
COMMAND = 'ros2 run deap_bench sweep'


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}')
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='sweep', description='Run a robustness study of the force laws (a grid and/or '
                                'Monte-Carlo draws of film, amplifier, loop and gain errors) on Dask.')
    p.add_argument('spec', type=Path, metavar='SPEC.yaml', help='the study spec')
    p.add_argument('-o', '--output', type=Path, required=True, metavar='RESULTS',
                   help='results folder (created; the same folder resumes an interrupted study)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='address of a running Dask scheduler (default: a local cluster)')
    p.add_argument('--workers', type=_positive_int, metavar='N',
                   help='worker processes of the local cluster (default: the usable cores)')
    p.add_argument('--batch-size', type=_positive_int, metavar='N',
                   help='cases per task (default: about 60 s of simulated time per task; a resumed '
                        'study keeps its own)')
    p.add_argument('--no-pictures', action='store_true',
                   help='skip the maps, the settling-time distribution and the worst cases '
                        '(RESULTS/pictures; later: python -m deap_study.pictures RESULTS)')
    return p


def _number(value: Any, unit: str = '') -> str:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return str(value)
    if math.isnan(value):
        return '-'
    if math.isinf(value):
        return 'inf'
    return f'{value:.3g}{unit}'


def summary_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """One line per law of the summary (:func:`deap_study.store.summarize`)."""
    lines = []
    for row in rows:
        faults = ', '.join(f'{row[key]} {key[len("faults_"):]}' for key in row
                           if key.startswith('faults_') and row[key])
        parts = [f'{row["law"]}: {row["cases"]} cases']
        if 'stable_fraction' in row:
            parts.append(f'{100.0 * row["stable_fraction"]:.0f} % stable')
        parts.append(f'faults: {faults or "none"}')
        if 'overshoot_pct_max_p95' in row:
            parts.append(f'overshoot p95 {_number(row["overshoot_pct_max_p95"], " %")}')
        if 'settling_time_s_max_p95' in row:
            parts.append(f'settling p95 {_number(row["settling_time_s_max_p95"], " s")}')
        lines.append(', '.join(parts))
    return lines


def main(argv: Sequence[str] | None = None, *, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """Entry point of ``ros2 run deap_bench sweep``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    err = stderr or sys.stderr
    terminated: list[int] = []
    previous = _interrupt_handlers(terminated)
    try:
        code = _sweep(args, argv, stdout or sys.stdout, err)
    except KeyboardInterrupt:  # before the cluster started or after it closed
        print('sweep: interrupted; the same command resumes the study:', file=err)
        print(f'  {COMMAND} {shlex.join(argv)}', file=err, flush=True)
        code = 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 128 + signal.SIGTERM if terminated and code == 130 else code


def _interrupt_handlers(terminated: list[int]) -> dict[int, Any]:
    """Ctrl-C and SIGTERM end the study alike (the cluster closed, the parts kept); the previous handlers.

    SIGINT gets Python's KeyboardInterrupt handler even when the process was started with it
    ignored (``nohup``, ``sweep &`` in a script, a CI runner): ``kill -INT`` must stop it
    however it was started. SIGTERM raises KeyboardInterrupt too, and is noted in
    ``terminated``. Main thread only (elsewhere nothing changes).
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def terminate(signum: int, _frame: Any) -> None:
        terminated.append(signum)
        raise KeyboardInterrupt

    return {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
            signal.SIGTERM: signal.signal(signal.SIGTERM, terminate)}


def _sweep(args: argparse.Namespace, argv: Sequence[str], out: TextIO, err: TextIO) -> int:

    def fail(message: str) -> int:
        print(f'sweep: error: {message}', file=err, flush=True)
        return 1

    if args.workers is not None and args.scheduler is not None:
        return fail('--workers sizes the local cluster; with --scheduler the cluster\'s own workers run the study')
    try:
        from .runner import StudyError, StudyInterrupted, run_study
        from .spec import SpecError, load_spec
        from .store import StoreError, summarize
    except ImportError as exc:  # a broken install: still one line
        return fail(f'cannot load the study modules: {exc}')
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f'{args.spec}: cannot read the spec: {exc.strerror or exc}')
    try:
        result = run_study(spec, args.output, scheduler=args.scheduler, n_workers=args.workers,
                           batch_size=args.batch_size, progress=True, stream=err)
    except StudyInterrupted as exc:
        print(f'sweep: interrupted: {exc.batches_done} of {exc.batches} batches are written to '
              f'{exc.out_dir / "parts"}; the same command resumes the study:', file=err)
        print(f'  {COMMAND} {shlex.join(argv)}', file=err, flush=True)
        return 130
    except (StoreError, StudyError, SpecError) as exc:
        return fail(str(exc))
    import pyarrow.parquet as pq
    print('\n'.join(summary_lines(summarize(pq.read_table(result.results_parquet)))), file=out)
    ran = (f'{result.batches_run} batches run, {result.batches_skipped} already written'
           if result.batches_skipped else f'{result.batches_run} batches')
    print(f'sweep: {result.cases} cases ({ran}) in {result.wall_s:.1f} s -> {result.results_parquet}, '
          f'{result.results_csv.name}, {result.summary_csv.name}', file=err, flush=True)
    if not args.no_pictures:
        from .pictures import write_pictures
        from .results import ResultsError
        try:
            written = write_pictures(result.out_dir, result.out_dir / 'pictures',
                                     say=lambda text: print(f'sweep: pictures: {text}', file=err))
        except ResultsError as exc:
            return fail(f'the pictures: {exc}')
        print(f'sweep: {len(written)} pictures and lists -> {result.out_dir / "pictures"} '
              '(pictures.md lists them)', file=err, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
