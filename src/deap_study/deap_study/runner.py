"""Run a study on Dask distributed: cases in batches, one task per batch, parts written as batches return.

:func:`run_study` expands the spec (:func:`deap_study.cases.expand`), opens the results
folder (:class:`deap_study.store.StudyFolder`: a new one, or the same study to resume),
and submits one task per batch still missing. A task is :func:`run_batch`, a pure
function of its cases and the spec (:func:`deap_study.case_run.run_cases`): no state,
no files, the same rows wherever and however often it runs. The rows come back to the
client, which writes each batch's part as it arrives (the workers need no shared disk),
prints one progress line per batch and, when every part is there, the final tables.

The cluster:

* default: a :class:`distributed.LocalCluster` of worker processes with one thread each
  (a case is a Python loop that holds the GIL), as many as the cores this process may run
  on (``os.sched_getaffinity``), or ``n_workers``; its dashboard on port 8787 (another
  free port if taken).
* ``scheduler='tcp://HOST:PORT'``: a running cluster (``dask scheduler`` and ``dask
  worker`` started in the project's environment, ``scripts/in-env dask worker ...``, or
  one of dask-jobqueue / dask-kubernetes); its own workers run the study.
* ``client``: a :class:`distributed.Client` the caller owns (left open).

A worker lost mid-study (killed, out of memory, a node gone): the scheduler runs its
tasks again on the others; a batch that was running on :data:`ALLOWED_FAILURES` + 1
workers that all died is given up (``KilledWorker``; a running scheduler applies its own
``distributed.scheduler.allowed-failures``, default 3 too), its failure reported after
the other batches are written. The spec travels inside every task (it is small):
scattered data would be lost with the worker that holds it.

Ctrl-C (:class:`StudyInterrupted`): the local cluster's worker processes are started with
SIGINT ignored, so the terminal's Ctrl-C, which reaches the whole process group, stops
the client only; it closes the cluster (a second Ctrl-C meanwhile is ignored) and the
parts written stay.

Batches: consecutive case ids; the default size (:func:`default_batch_size`) makes a
task of about :data:`TASK_SIMULATED_S` seconds of simulated time, a few seconds of wall
time. What the Dask path adds (scheduling, transfer, the parts and the final tables)
measured 15-20 ms per batch on one local worker: 3.4-9.4 ms per case with the default
batches of 5 and 2 of small studies, 2-5 % of the cases' simulation (76-380 ms each);
larger studies and longer profiles make larger tasks and a smaller share.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from .store import FinalPaths, StoreError, StudyFolder

#: Simulated seconds per task the default batch size aims at: a case (law, closed loop,
#: metrics, the driver's fault detectors) runs at 15-30x real time on this project's
#: 2-core machine, so 2-4 s of wall time per task.
TASK_SIMULATED_S = 60.0
#: The default batch size splits a study into at least this many batches (parallelism,
#: progress, what a kill loses) ...
MIN_BATCHES = 8
#: ... unless that makes a task shorter than this many simulated seconds.
MIN_TASK_SIMULATED_S = 12.0
#: Times a task may be on a worker that dies before it is given up (``KilledWorker``):
#: distributed's ``distributed.scheduler.allowed-failures`` of the local cluster. A task
#: is pure, so a rerun gives the same rows; a task that itself kills its workers stops
#: after this many.
ALLOWED_FAILURES = 3
#: How long to try to reach a ``scheduler`` address [s].
CONNECT_TIMEOUT_S = 10.0
#: Where the local cluster's dashboard listens (another free port if taken): this machine
#: only, as a lab PC's other services (a study's parameters are not for the network).
DASHBOARD_ADDRESS = '127.0.0.1:8787'
#: Time the local cluster has to close [s].
CLOSE_TIMEOUT_S = 10.0
#: Prefix of the task keys (the dashboard's task stream shows them).
KEY_PREFIX = 'deap-study-batch'


class StudyError(Exception):
    """A study that could not run or finish; the message is one line."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: the cluster was closed, the parts written stay."""

    def __init__(self, out_dir: Path, batches_done: int, batches: int) -> None:
        super().__init__(f'{batches_done} of {batches} batches written to {out_dir}')
        self.out_dir = out_dir
        self.batches_done = batches_done
        self.batches = batches


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` did."""

    out_dir: Path
    results_parquet: Path
    results_csv: Path
    summary_csv: Path
    cases: int
    batch_size: int
    batches: int
    #: Batches this call ran (the others were already in ``parts/``).
    batches_run: int
    #: Wall time of this call [s].
    wall_s: float
    #: Sum of the cases' simulation wall times of the batches this call ran [s].
    sim_wall_s: float
    #: The dashboard's address, '' without one.
    dashboard_link: str

    @property
    def batches_skipped(self) -> int:
        return self.batches - self.batches_run


def usable_cores() -> int:
    """The number of cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def profile_duration_s(spec: Any) -> float:
    """The simulated length of one case [s]: the spec's set-point profile (a ``Staircase`` or its mapping)."""
    profile = getattr(spec, 'profile', None)
    duration = getattr(profile, 'duration_s', None)
    if duration is not None:
        return float(duration)
    mapping = profile if isinstance(profile, dict) else spec.to_mapping().get('profile')
    if mapping:
        return float(mapping['lead_in_s']) + (len(mapping['levels_n']) - 1) * float(mapping['dwell_s'])
    from deap_sim.closed_loop import PAPER_STAIRCASE
    return PAPER_STAIRCASE.duration_s


def default_batch_size(case_simulated_s: float, n_cases: int) -> int:
    """Cases per task: about :data:`TASK_SIMULATED_S` of simulated time, at least :data:`MIN_BATCHES`
    batches unless tasks would fall below :data:`MIN_TASK_SIMULATED_S`; always >= 1.

    It depends on the spec only (not on the cluster), so that a study resumes on any cluster.
    """
    if not case_simulated_s > 0.0:
        raise ValueError(f'case_simulated_s must be > 0, got {case_simulated_s!r}')
    size = math.ceil(TASK_SIMULATED_S / case_simulated_s)
    spread = max(math.ceil(n_cases / MIN_BATCHES), math.ceil(MIN_TASK_SIMULATED_S / case_simulated_s))
    return max(1, min(size, spread))


def run_batch(cases: Sequence[Any], spec: Any) -> list[dict[str, Any]]:
    """The task: the rows of ``cases`` (:func:`deap_study.case_run.run_cases`); pure, no side effects."""
    from .case_run import run_cases
    return run_cases(list(cases), spec)


def batch_key(digest: str, batch_size: int, index: int) -> str:
    """The task key of batch ``index``: the same for the same study, so a resubmission is the same task."""
    return f'{KEY_PREFIX}-{digest[:16]}-b{batch_size}-{index:05d}'


def check_scheduler_address(address: str) -> str:
    """``address`` if distributed can parse it (``tcp://HOST:PORT``, ``HOST:PORT``, ``tls://...``).

    Raises:
        StudyError: it is not a scheduler address.
    """
    from distributed.comm import get_address_host_port
    try:
        get_address_host_port(address)
    except ValueError as exc:
        raise StudyError(f'--scheduler {address}: not a scheduler address, expected tcp://HOST:PORT '
                         f'({_one_line(exc)})') from None
    return address


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` (``m:ss`` under an hour); '?' if unknown."""
    if not math.isfinite(seconds) or seconds < 0:
        return '?'
    total = int(round(seconds))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    return f'{hours}:{minutes:02d}:{secs:02d}' if hours else f'{minutes}:{secs:02d}'


class Progress:
    """The progress lines: one per finished batch, with cases done/total, elapsed and ETA.

    The ETA extrapolates the rate of the cases this run has finished (cases already written
    by an earlier run count as done but not into the rate).
    """

    def __init__(self, total_cases: int, done_cases: int, stream: TextIO | None, *,
                 clock: Any = time.monotonic) -> None:
        self.total_cases = total_cases
        self.done_cases = done_cases
        self.stream = stream
        self.clock = clock
        self.started_s = clock()
        self.run_cases = 0

    def line(self, index: int, n_cases: int) -> str:
        """Count batch ``index`` of ``n_cases`` cases as done and return its line."""
        self.done_cases += n_cases
        self.run_cases += n_cases
        elapsed = self.clock() - self.started_s
        left = self.total_cases - self.done_cases
        eta = elapsed / self.run_cases * left if self.run_cases else math.nan
        pct = 100.0 * self.done_cases / self.total_cases if self.total_cases else 100.0
        return (f'sweep: batch {index} done: {self.done_cases}/{self.total_cases} cases ({pct:.0f} %), '
                f'elapsed {format_duration(elapsed)}, ETA {format_duration(eta)}')

    def batch_done(self, index: int, n_cases: int) -> None:
        text = self.line(index, n_cases)
        if self.stream is not None:
            print(text, file=self.stream, flush=True)


@contextlib.contextmanager
def _ignored(*signals: int) -> Iterator[None]:
    """``signals`` ignored while the block runs (main thread only; elsewhere nothing changes).

    Around the start of the local cluster (SIGINT): processes started meanwhile inherit the
    ignored SIGINT (an ignored signal survives ``exec``), so that a Ctrl-C in the terminal,
    which reaches the whole foreground process group, stops only the client, which then
    closes the cluster in order. Around closing (SIGINT, SIGTERM): a second Ctrl-C cannot cut
    it short.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in signals}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


_CLOSING = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def connected(scheduler: str | None, n_workers: int | None, client: Any = None) -> Iterator[Any]:
    """A :class:`distributed.Client` of the cluster :func:`run_study` would use, closed (with the
    local cluster it started) when the block ends: ``client`` itself if given (left open), else
    one of the running ``scheduler``, else of a new local cluster of ``n_workers`` (default: the
    usable cores) single-threaded worker processes, started with SIGINT ignored. The client and
    the cluster close without logging their teardown (:mod:`deap_study.quiet_close`).

    Raises:
        StudyError: ``scheduler`` is not an address, or cannot be reached; the local cluster
            does not start.
    """
    if client is not None:
        yield client
        return
    import dask
    from distributed import Client, LocalCluster

    from .quiet_close import QuietWhileClosing, closing_quietly, drop_sync_cancel_race
    drop_sync_cancel_race()
    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            own = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except Exception as exc:  # OSError, TimeoutError, ValueError from an address distributed rejects
            raise StudyError(f'cannot reach the Dask scheduler at {scheduler}: {_one_line(exc)}') from None
        try:
            yield own
        finally:
            with _ignored(*_CLOSING), closing_quietly():
                own.close(timeout=CLOSE_TIMEOUT_S)
        return
    with warnings.catch_warnings(), dask.config.set({'distributed.scheduler.allowed-failures': ALLOWED_FAILURES}):
        # "Port 8787 is already in use ... instead": the link printed is the real one
        warnings.simplefilter('ignore')
        with _ignored(signal.SIGINT):
            try:
                cluster = LocalCluster(n_workers=n_workers or usable_cores(), threads_per_worker=1, processes=True,
                                       dashboard_address=DASHBOARD_ADDRESS, silence_logs=logging.ERROR,
                                       plugins=(QuietWhileClosing(),))
            except Exception as exc:  # "Nanny failed to start", a port or a resource the machine refuses
                raise StudyError(f'cannot start a local Dask cluster: {_one_line(exc)}') from None
    try:
        own = Client(cluster, set_as_default=False)
        try:
            yield own
        finally:
            with _ignored(*_CLOSING), closing_quietly():
                own.close(timeout=CLOSE_TIMEOUT_S)
    finally:
        with _ignored(*_CLOSING), closing_quietly():
            cluster.close(timeout=CLOSE_TIMEOUT_S)


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split()) or exc.__class__.__name__
    return f'{exc.__class__.__name__}: {text}' if exc.__class__.__name__ not in text else text


def _dashboard_link(client: Any) -> str:
    try:
        services = client.scheduler_info().get('services', {})
    except Exception:
        return ''
    return client.dashboard_link if 'dashboard' in services else ''


def _cluster_line(client: Any, where: str) -> str:
    """``sweep: <where> ADDRESS: N workers, M threads`` (or that none has joined yet)."""
    try:
        workers = client.scheduler_info().get('workers', {})
        address = client.scheduler.address
    except Exception:
        workers, address = {}, '?'
    where = f'{where} {address}'
    if not workers:
        return f'sweep: {where}: no workers yet; the tasks wait for one (dask worker {address})'
    threads = sum(int(w.get('nthreads', 0)) for w in workers.values())
    return f'sweep: {where}: {len(workers)} workers, {threads} threads'


class _Cancelled(Exception):
    """A batch's future that ended cancelled, not erred."""


def _task_failure(exc: BaseException | None, index: int, cases: range) -> str:
    from distributed.scheduler import KilledWorker
    where = f'batch {index} (cases {cases.start}-{cases.stop - 1})'
    if isinstance(exc, KilledWorker):
        return (f'{where} was on {exc.allowed_failures + 1} workers that all died '
                f'(distributed.scheduler.allowed-failures = {exc.allowed_failures})')
    if isinstance(exc, ModuleNotFoundError):
        return (f'{where} failed on a worker: {_one_line(exc)} (the workers need the project\'s environment: '
                f'scripts/in-env dask worker ...)')
    if exc is None or exc.__class__.__name__ == 'CancelledError':
        return f'{where} was cancelled by the scheduler'
    return f'{where} failed: {_one_line(exc)}'


def run_study(spec: Any, out_dir: str | Path, *, scheduler: str | None = None, n_workers: int | None = None,
              batch_size: int | None = None, progress: bool = True, client: Any = None,
              stream: TextIO | None = None) -> StudyResult:
    """Run (or resume) the study of ``spec`` into ``out_dir`` on Dask and write its final tables.

    Args:
        spec: the study (:class:`deap_study.spec.StudySpec`).
        out_dir: the results folder (:mod:`deap_study.store`); a folder of the same study resumes.
        scheduler: ``tcp://HOST:PORT`` of a running scheduler; None starts a local cluster.
        n_workers: worker processes of the local cluster (default: the usable cores).
        batch_size: cases per task (default: the folder's own when resuming, else
            :func:`default_batch_size`).
        progress: print the cluster, the dashboard link and one line per batch on ``stream``
            (default stderr).
        client: a :class:`distributed.Client` to use instead (not closed here).

    Raises:
        StoreError: the folder cannot be used (another spec or batch size, not writable).
        StudyError: the scheduler is unreachable, or a batch failed (the other batches are
            written first; a rerun resumes).
        StudyInterrupted: Ctrl-C; the cluster is closed, the parts written stay.
        ValueError: ``n_workers`` or ``batch_size`` < 1, or ``n_workers`` with a ``scheduler``/``client``.
    """
    from .cases import expand

    started_s = time.monotonic()
    out = stream if stream is not None else sys.stderr
    say = (lambda text: print(text, file=out, flush=True)) if progress else (lambda text: None)
    if n_workers is not None and (n_workers < 1 or scheduler is not None or client is not None):
        raise ValueError('n_workers sizes the local cluster: >= 1, and not with a scheduler or client')
    if batch_size is not None and batch_size < 1:
        raise ValueError(f'batch_size must be >= 1, got {batch_size}')
    if scheduler is not None:
        check_scheduler_address(scheduler)
    out_dir = Path(out_dir)
    cases = expand(spec)
    folder = StudyFolder.open(out_dir, spec, n_cases=len(cases), batch_size=batch_size,
                              default_batch_size=default_batch_size(profile_duration_s(spec), len(cases)))
    info = folder.info
    missing = folder.missing()
    for warning in folder.warnings:
        say(f'sweep: warning: {warning}')
    done = folder.n_batches - len(missing)
    sim_wall_s = 0.0
    link = ''
    if not missing:
        say(f'sweep: all {folder.n_batches} batches of {out_dir} are written; writing the tables')
    else:
        failures: list[str] = []
        written = done
        try:
            with connected(scheduler, n_workers, client) as dask_client:
                link = _dashboard_link(dask_client)
                say(_cluster_line(dask_client, 'scheduler' if scheduler else
                                  'cluster' if client is not None else 'local cluster'))
                say(f'sweep: dashboard {link}' if link else 'sweep: dashboard: none (the scheduler runs without one)')
                say(f'sweep: {info.cases} cases in {folder.n_batches} batches of {info.batch_size} -> {out_dir}'
                    + (f' (resuming: {done} batches written, {len(missing)} to run)' if done else ''))
                sim_wall_s, written, failures = _run_batches(dask_client, folder, cases, spec, missing, done,
                                                             stream=out if progress else None)
        except KeyboardInterrupt:
            raise StudyInterrupted(out_dir, len(folder.done()), folder.n_batches) from None
        if failures:
            more = f' (and {len(failures) - 1} more)' if len(failures) > 1 else ''
            raise StudyError(f'{failures[0]}{more}; {written} of {folder.n_batches} batches are written to '
                             f'{folder.parts_dir}, a rerun resumes')
    paths: FinalPaths = folder.finish()
    return StudyResult(out_dir=out_dir, results_parquet=paths.results_parquet, results_csv=paths.results_csv,
                       summary_csv=paths.summary_csv, cases=info.cases, batch_size=info.batch_size,
                       batches=folder.n_batches, batches_run=len(missing), wall_s=time.monotonic() - started_s,
                       sim_wall_s=sim_wall_s, dashboard_link=link)


def _run_batches(client: Any, folder: StudyFolder, cases: Sequence[Any], spec: Any, missing: Sequence[int],
                 done: int, *, stream: TextIO | None) -> tuple[float, int, list[str]]:
    """Submit the ``missing`` batches, write each part as its rows return; (sim wall s, parts, failures)."""
    from distributed import as_completed

    info = folder.info
    index_of: dict[str, int] = {}
    futures = []
    for index in missing:
        batch = folder.ranges[index]
        key = batch_key(info.spec_digest, info.batch_size, index)
        index_of[key] = index
        futures.append(client.submit(run_batch, [cases[i] for i in batch], spec, key=key, retries=0))
    to_run = set(missing)
    done_cases = sum(len(batch) for i, batch in enumerate(folder.ranges) if i not in to_run)
    tracker = Progress(info.cases, done_cases, stream)
    sim_wall_s = 0.0
    written = done
    failures: list[str] = []
    try:
        # results are gathered here, not by as_completed(with_results=True): its gathers run on the
        # client's loop, and one still running when Ctrl-C closes the client fails there with a
        # logged traceback; a gather in this thread is cancelled with the KeyboardInterrupt
        for future in as_completed(futures, loop=client.loop):
            index = index_of[future.key]
            try:
                if future.status != 'finished':
                    raise future.exception() if future.status == 'error' else _Cancelled()
                result = future.result()
            except (Exception, asyncio.CancelledError) as exc:  # the task's error, or its result lost
                failures.append(_task_failure(None if isinstance(exc, _Cancelled) else exc,
                                              index, folder.ranges[index]))
                future.release()
                continue
            try:
                folder.write_part(index, result)
            except OSError as exc:
                raise StoreError(f'{folder.part_path(index)}: cannot write: {exc.strerror or exc}') from None
            written += 1
            sim_wall_s += sum(float(row.get('sim_wall_s', 0.0)) for row in result)
            future.release()
            tracker.batch_done(index, len(folder.ranges[index]))
    finally:
        with _ignored(*_CLOSING):
            for future in futures:
                future.release()
    return sim_wall_s, written, failures


__all__ = ['ALLOWED_FAILURES', 'CONNECT_TIMEOUT_S', 'MIN_BATCHES', 'MIN_TASK_SIMULATED_S', 'Progress', 'StudyError',
           'StudyInterrupted', 'StudyResult', 'TASK_SIMULATED_S', 'batch_key', 'check_scheduler_address', 'connected',
           'default_batch_size', 'format_duration', 'profile_duration_s', 'run_batch', 'run_study', 'usable_cores']
