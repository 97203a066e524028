"""The runner's own logic (:mod:`deap_study.runner`): the default batch size, the progress lines, and
:func:`~deap_study.runner.run_study`'s bookkeeping on an in-process Dask cluster (threads, no
processes) with a stand-in for the simulation, so that only the runner is under test.
"""

from __future__ import annotations

import io
import math
import re

import pyarrow.parquet as pq
import pytest

from deap_study import runner
from deap_study.runner import Progress, StudyError, default_batch_size, format_duration, run_study
from deap_study.spec import StudySpec

SPEC = {
    'study': 'tiny', 'seed': 7,
    'laws': [{'controller_type': 'pid'}, {'controller_type': 'nonlinear'}],
    'profile': {'levels_n': [4.3, 4.0], 'dwell_s': 0.6, 'lead_in_s': 0.6},
    'grid': {'loop.delay_samples': [1, 3]},
    'monte_carlo': {'draws': 5, 'vary': {'plant.amplifier_offset_c11_v': {'normal': [210.0, 20.0]}}},
}


def fake_rows(cases, spec):
    """Rows made from the cases' own values (what a simulation would depend on)."""
    rows = []
    for case in cases:
        if case.case_id == FAIL_CASE[0]:
            raise RuntimeError(f'case {case.case_id} cannot run')
        offset = case.plant['amplifier_offset_c11_v']
        rows.append({'case_id': case.case_id, 'law': case.law, 'controller_type': case.controller_type,
                     'draw': case.draw, 'seed': case.seed, 'offset_v': offset, 'stable': offset < 215.0,
                     'fault': '' if offset < 230.0 else 'OSCILLATION', 'sim_wall_s': 0.001})
    return rows


#: A case id the stand-in refuses (-1: none).
FAIL_CASE = [-1]


@pytest.fixture(scope='module')
def client():
    from distributed import Client
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=':0',
                set_as_default=False) as c:
        yield c


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(runner, 'run_batch', fake_rows)
    FAIL_CASE[0] = -1
    yield
    FAIL_CASE[0] = -1


def batch_lines(text: str) -> list[int]:
    return [int(m) for m in re.findall(r'^sweep: batch (\d+) done', text, re.MULTILINE)]


def test_the_default_batch_is_about_60_simulated_seconds_and_splits_small_studies():
    assert default_batch_size(17.0, 1000) == 4          # the paper staircase: ~60 s per task
    assert default_batch_size(1.2, 10_000) == 50
    assert default_batch_size(1.2, 32) == 10            # >= 12 s per task even for 8 batches
    assert default_batch_size(17.0, 16) == 2            # 8 batches
    assert default_batch_size(500.0, 5) == 1
    with pytest.raises(ValueError):
        default_batch_size(0.0, 5)


def test_a_progress_line_counts_cases_and_extrapolates_this_runs_rate():
    now = [100.0]
    progress = Progress(total_cases=40, done_cases=10, stream=None, clock=lambda: now[0])
    now[0] = 110.0
    assert progress.line(3, 10) == 'sweep: batch 3 done: 20/40 cases (50 %), elapsed 0:10, ETA 0:20'
    now[0] = 3700.0
    assert progress.line(4, 20).endswith('40/40 cases (100 %), elapsed 1:00:00, ETA 0:00')
    assert format_duration(math.nan) == '?'


def test_only_the_missing_batches_run_and_the_tables_are_the_same(tmp_path, client, fake):
    spec = StudySpec.from_mapping(SPEC)
    out = io.StringIO()
    full = run_study(spec, tmp_path / 'full', batch_size=3, client=client, stream=out)
    assert (full.cases, full.batches, full.batches_run) == (20, 7, 7)
    assert sorted(batch_lines(out.getvalue())) == list(range(7))

    part = tmp_path / 'part'
    run_study(spec, part, batch_size=3, client=client, stream=io.StringIO())
    for index in (1, 4, 6):
        (part / 'parts' / f'batch-{index:05d}.parquet').unlink()
    kept = {p.name: p.stat().st_ino for p in (part / 'parts').iterdir()}
    out = io.StringIO()
    resumed = run_study(spec, part, client=client, stream=out)
    assert (resumed.batches_run, resumed.batches_skipped, resumed.batch_size) == (3, 4, 3)
    assert sorted(batch_lines(out.getvalue())) == [1, 4, 6]
    assert 'resuming: 4 batches written, 3 to run' in out.getvalue()
    assert {p.name: p.stat().st_ino for p in (part / 'parts').iterdir() if p.name in kept} == kept
    assert pq.read_table(resumed.results_parquet).equals(pq.read_table(full.results_parquet))
    assert resumed.summary_csv.read_bytes() == full.summary_csv.read_bytes()

    again = run_study(spec, part, client=client, stream=io.StringIO())
    assert again.batches_run == 0


def test_a_failing_batch_is_reported_after_the_others_are_written(tmp_path, client, fake):
    spec = StudySpec.from_mapping(SPEC)
    FAIL_CASE[0] = 7
    with pytest.raises(StudyError) as exc:
        run_study(spec, tmp_path, batch_size=3, client=client, progress=False)
    message = str(exc.value)
    assert 'batch 2 (cases 6-8) failed: RuntimeError: case 7 cannot run' in message
    assert '6 of 7 batches are written' in message and '\n' not in message
    assert sorted(p.name for p in (tmp_path / 'parts').iterdir())[2:3] == ['batch-00003.parquet']
    FAIL_CASE[0] = -1
    result = run_study(spec, tmp_path, client=client, progress=False)
    assert result.batches_run == 1 and pq.read_table(result.results_parquet).num_rows == 20


def test_workers_go_with_the_local_cluster_only(tmp_path, client):
    spec = StudySpec.from_mapping(SPEC)
    with pytest.raises(ValueError, match='n_workers'):
        run_study(spec, tmp_path, n_workers=2, client=client)
