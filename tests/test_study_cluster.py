"""Studies on Dask (``deap_study.runner``, ``ros2 run deap_bench sweep``): the same table on 1 and
2 local workers, on a cluster of separate scheduler and worker processes that loses a worker
mid-study, and from the CLI interrupted with Ctrl-C and resumed.

Every study here is the same tiny one (2 laws x 2 loop delays x 8 Monte-Carlo draws = 32
cases of 1.2 s simulated time). Its reference table is the study on a local cluster of one
worker, in batches of 8; every other study (2 workers, a worker lost, Ctrl-C and resume,
batches of 2 run in whatever order the workers finish them) must give the same table,
``sim_wall_s`` (the cases' wall time) left out. The commands' error lines (bad spec,
unreachable scheduler, unusable folder) are checked through the CLI's entry point in this
process; the processes this module starts are process groups of their own, always ended
when a test ends.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from deap_bench.processes import NodeProcess, ProcessGroup
from deap_study import runner, sweep_cli
from deap_study.quiet_close import WhileRunning
from deap_study.spec import load_spec

SPEC_YAML = """\
study: tiny-cluster
seed: 7
laws:
  - controller_type: pid
  - controller_type: nonlinear
profile: {levels_n: [4.3, 4.0], dwell_s: 0.6, lead_in_s: 0.6}
grid:
  loop.delay_samples: [1, 3]
monte_carlo:
  draws: 8
  vary:
    plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}
    plant.load_cell_noise_rms_v: {lognormal: [9.0e-7, 0.5]}
"""
CASES = 32
#: Cases per task here: 16 batches of ~0.1 s, so that a kill or a Ctrl-C lands mid-study.
BATCH = 2
#: Longest wait for any one event (a file, a worker, an exit) [s].
WAIT_S = 60.0
DASK = str(Path(sys.executable).with_name('dask'))


# ---------------------------------------------------------------- helpers
def wait_for(what: str, ready: Callable[[], Any], timeout: float = WAIT_S, alive: Callable[[], bool] | None = None):
    """Poll ``ready()`` every 10 ms until it returns something truthy; fail after ``timeout`` s
    (or as soon as ``alive()`` turns false)."""
    deadline = time.monotonic() + timeout
    while True:
        value = ready()
        if value:
            return value
        if alive is not None and not alive():
            raise AssertionError(f'gave up waiting for {what}: the process ended')
        if time.monotonic() > deadline:
            raise AssertionError(f'no {what} within {timeout:g} s')
        time.sleep(0.01)


def comparable(table: pa.Table) -> tuple[list[str], list[list[Any]]]:
    """Column names and values without ``sim_wall_s``, NaN as the string 'nan' (NaN != NaN)."""
    names = [n for n in table.column_names if n != 'sim_wall_s']
    columns = [[('nan' if isinstance(v, float) and math.isnan(v) else v) for v in table.column(n).to_pylist()]
               for n in names]
    return names, columns


def parts_of(out: Path) -> dict[str, tuple[int, int]]:
    """``{part name: (inode, mtime ns)}`` of the parts written in ``out``."""
    parts = out / 'parts'
    if not parts.is_dir():
        return {}
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob('batch-*.parquet')}


def batch_lines(text: str) -> list[int]:
    return sorted(int(m) for m in re.findall(r'^sweep: batch (\d+) done', text, re.MULTILINE))


def scheduler_address(path: Path) -> str | None:
    """The address in a scheduler file, None until it is written whole."""
    try:
        return json.loads(path.read_text()).get('address')
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def run_cli(*argv: str) -> tuple[int, str, str]:
    """The sweep command's entry point in this process, its output captured."""
    out, err = io.StringIO(), io.StringIO()
    code = sweep_cli.main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def spec_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('spec') / 'tiny.yaml'
    path.write_text(SPEC_YAML)
    return path


@pytest.fixture(scope='module')
def local_cluster():
    """A local cluster of one worker process (test 1 adds a second), shared by the module."""
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=':0') as cluster, \
            Client(cluster, set_as_default=False) as client:
        yield cluster, client


@pytest.fixture(scope='module')
def reference_dir(spec_path, tmp_path_factory, local_cluster) -> Path:
    """The study's folder from a local cluster of one worker, in 4 batches of 8."""
    cluster, client = local_cluster
    assert len(client.scheduler_info()['workers']) == 1
    out = tmp_path_factory.mktemp('reference') / 'one'
    one = runner.run_study(load_spec(spec_path), out, client=client, batch_size=BATCH * 4, progress=False)
    assert (one.cases, one.batches, one.batches_run) == (CASES, 4, 4)
    return out


@pytest.fixture(scope='module')
def reference(reference_dir) -> tuple[list[str], list[list[Any]]]:
    """The reference table (:func:`comparable`)."""
    return results(reference_dir)


def results(out: Path) -> tuple[list[str], list[list[Any]]]:
    return comparable(pq.read_table(out / 'results.parquet'))


# ---------------------------------------------------------------- LocalCluster, 1 and 2 workers
def test_one_and_two_local_workers_give_the_same_table(tmp_path, spec_path, reference, reference_dir, local_cluster):
    names, columns = reference
    assert names[:8] == ['case_id', 'law', 'controller_type', 'grid_index', 'draw', 'seed', 'loop.delay_samples',
                         'plant.amplifier_offset_c11_v']
    assert columns[0] == list(range(CASES)) and len(set(columns[7])) == 8   # 8 draws, shared by the laws
    cluster, client = local_cluster
    cluster.scale(2)
    client.wait_for_workers(2, timeout=WAIT_S)
    two = runner.run_study(load_spec(spec_path), tmp_path / 'two', client=client, batch_size=BATCH, progress=False)
    assert (two.batches, two.batches_run) == (CASES // BATCH, CASES // BATCH)
    assert results(tmp_path / 'two') == reference
    assert (tmp_path / 'two' / 'summary.csv').read_bytes() == (reference_dir / 'summary.csv').read_bytes()
    assert two.sim_wall_s > 0.0


# ---------------------------------------------------------------- scheduler and workers of their own
def test_a_cluster_that_loses_a_worker_mid_study_still_gives_the_reference_table(tmp_path, spec_path, reference):
    from distributed import Client

    scheduler_file = tmp_path / 'scheduler.json'
    with ProcessGroup(tmp_path / 'logs', stop_timeout_s=3.0) as group:
        scheduler = group.start([DASK, 'scheduler', '--scheduler-file', str(scheduler_file), '--port', '0',
                                 '--no-dashboard'], name='scheduler')
        # the workers wait for the scheduler file themselves
        workers = [group.start([DASK, 'worker', '--scheduler-file', str(scheduler_file), '--nthreads', '1',
                                '--no-nanny', '--name', f'w{i}', '--local-directory', str(tmp_path / f'w{i}')],
                               name=f'worker{i}')
                   for i in range(2)]
        address = wait_for('scheduler file', lambda: scheduler_address(scheduler_file), alive=scheduler.alive)
        out = tmp_path / 'out'
        killed: list[tuple[int, list]] = []
        with Client(address, set_as_default=False) as watcher:
            watcher.wait_for_workers(2, timeout=WAIT_S)
            victim = next(a for a, w in watcher.scheduler_info()['workers'].items() if w['name'] == 'w0')

            def kill_a_worker_holding_a_task_after_the_first_part() -> None:
                wait_for('first part', lambda: parts_of(out))
                held = wait_for('a task on the worker', lambda: watcher.processing([victim]).get(victim))
                os.killpg(workers[0].pid, signal.SIGKILL)
                killed.append((len(parts_of(out)), list(held)))

            killer = threading.Thread(target=kill_a_worker_holding_a_task_after_the_first_part, daemon=True)
            killer.start()
            result = runner.run_study(load_spec(spec_path), out, scheduler=address, batch_size=BATCH,
                                      progress=False)
            killer.join(WAIT_S)
        # the worker died holding a batch with batches still to come; its batch ran again on the other
        assert killed and killed[0][0] < result.batches and killed[0][1], killed
        assert workers[0].wait(WAIT_S) == -signal.SIGKILL and workers[1].alive()
        assert result.batches_run == result.batches == CASES // BATCH
        assert results(out) == reference


# ---------------------------------------------------------------- a quiet teardown
def test_the_local_cluster_of_a_study_starts_its_workers_quiet_while_closing():
    def filtered() -> bool:
        import logging
        return any(isinstance(f, WhileRunning) for h in logging.getLogger('distributed').handlers for f in h.filters)

    with runner.connected(None, 1) as client:
        assert list(client.run(filtered).values()) == [True]


# ---------------------------------------------------------------- the CLI, Ctrl-C and resume
def test_the_cli_interrupted_by_ctrl_c_resumes_only_the_missing_batches(tmp_path, spec_path, reference):
    out = tmp_path / 'out'
    argv = [shutil.which('ros2run') or 'ros2run', 'deap_bench', 'sweep', str(spec_path), '-o', str(out),
            '--workers', '1', '--batch-size', str(BATCH)]
    # started with SIGINT ignored, as `sweep &` in a script or a CI runner starts it: its Ctrl-C must
    # not depend on how it was started
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        first = NodeProcess(argv, os.environ, tmp_path / 'first.log', name='sweep')
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        wait_for('first part', lambda: parts_of(out), alive=first.alive)
        os.killpg(first.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
        assert first.wait(WAIT_S) == 130, first.output()
        wait_for('the local cluster to end with the CLI', lambda: group_gone(first.pid), timeout=10.0)
    finally:
        first.stop(3.0)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(first.pid, signal.SIGKILL)
    log = first.output()
    assert 'Traceback' not in log, log
    written = parts_of(out)
    assert 0 < len(written) < CASES // BATCH, f'the study was not interrupted mid-way: {sorted(written)}'
    assert f'sweep: interrupted: {len(written)} of {CASES // BATCH} batches are written' in log
    assert f'ros2 run deap_bench sweep {spec_path} -o {out} --workers 1 --batch-size {BATCH}' in log
    assert not (out / 'results.parquet').exists()

    # the same command again, through its entry point in this process (a process's start-up is 2-3 s here)
    code, stdout, stderr = run_cli(*argv[3:])
    assert code == 0, stderr
    missing = sorted(set(range(CASES // BATCH)) - {int(name[6:11]) for name in written})
    # the rerun says what it skips, reports exactly the missing batches, and leaves the parts of the
    # first run as they were (same inode and mtime: not rewritten)
    assert f'resuming: {len(written)} batches written, {len(missing)} to run' in stderr
    assert batch_lines(stderr) == missing
    after = parts_of(out)
    assert {name: after[name] for name in written} == written and len(after) == CASES // BATCH
    assert results(out) == reference
    assert 'pid: 16 cases' in stdout and 'nonlinear: 16 cases' in stdout


# ---------------------------------------------------------------- error lines (no cluster needed)
def one_error_line(run: tuple[int, str, str], *needles: str) -> None:
    code, _, err = run
    assert code == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error: '), err
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_a_bad_spec_is_one_line_naming_the_file_and_key(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SPEC_YAML.replace('plant.amplifier_offset_c11_v', 'plant.no_such_field'))
    one_error_line(run_cli(str(bad), '-o', str(tmp_path / 'r')), str(bad), 'no_such_field')
    one_error_line(run_cli(str(tmp_path / 'absent.yaml'), '-o', str(tmp_path / 'r')), 'absent.yaml')


def test_an_unreachable_scheduler_is_one_line(tmp_path, spec_path, monkeypatch):
    monkeypatch.setattr(runner, 'CONNECT_TIMEOUT_S', 0.5)
    one_error_line(run_cli(str(spec_path), '-o', str(tmp_path / 'r'), '--scheduler', 'tcp://127.0.0.1:9'),
                   'cannot reach the Dask scheduler at tcp://127.0.0.1:9')
    one_error_line(run_cli(str(spec_path), '-o', str(tmp_path / 'bad'), '--scheduler', 'udp://127.0.0.1:9'),
                   '--scheduler udp://127.0.0.1:9: not a scheduler address, expected tcp://HOST:PORT')
    assert not (tmp_path / 'bad').exists()


def test_an_unusable_folder_is_one_line(tmp_path, spec_path):
    (tmp_path / 'file').write_text('')
    one_error_line(run_cli(str(spec_path), '-o', str(tmp_path / 'file' / 'r')), 'cannot create')
    other = tmp_path / 'other.yaml'
    other.write_text(SPEC_YAML.replace('seed: 7', 'seed: 8'))
    out = tmp_path / 'r'
    out.mkdir()
    (out / 'study.json').write_text(json.dumps({'study': 'tiny-cluster', 'spec_digest': load_spec(other).digest(),
                                                'batch_size': 2, 'cases': CASES, 'batches': 16, 'format': 1}))
    one_error_line(run_cli(str(spec_path), '-o', str(out)), str(out), 'another spec', 'new folder')
