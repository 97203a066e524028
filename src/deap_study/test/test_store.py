"""The results folder (:mod:`deap_study.store`): batches, resume bookkeeping, the final tables, the summary."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pyarrow.parquet as pq
import pytest

from deap_study import store
from deap_study.store import StoreError, StudyFolder, batch_ranges, nearest_rank, summarize


class FakeSpec:
    """What the store reads of a spec: its digest and mapping."""

    def __init__(self, digest: str = 'a' * 64, study: str = 'tiny') -> None:
        self._digest = digest
        self.study = study

    def digest(self) -> str:
        return self._digest

    def to_mapping(self) -> dict:
        return {'study': self.study, 'seed': 1}


def row(case_id: int, *, law: str = 'pid', stable: bool = True, fault: str = '', overshoot: float = 1.0,
        settling: float = 0.5, delay: float | int = 1) -> dict:
    return {'case_id': case_id, 'law': law, 'controller_type': law, 'loop.delay_samples': delay,
            'stability': 'stable' if stable else 'sustained', 'overshoot_pct_max': overshoot,
            'settling_time_s_max': settling, 'fault': fault, 'breakdown': fault == 'BREAKDOWN',
            'stable': stable, 'sim_wall_s': 0.01 * (case_id + 1)}


def open_folder(path, n_cases: int = 10, batch_size: int | None = 4, spec: FakeSpec | None = None) -> StudyFolder:
    return StudyFolder.open(path, spec or FakeSpec(), n_cases=n_cases, batch_size=batch_size, default_batch_size=3)


def write_all(folder: StudyFolder, order: list[int] | None = None) -> None:
    for index in order if order is not None else range(folder.n_batches):
        folder.write_part(index, [row(i) for i in reversed(folder.ranges[index])])


def test_batches_are_consecutive_case_ids_with_the_remainder_last():
    assert batch_ranges(10, 4) == [range(0, 4), range(4, 8), range(8, 10)]
    assert batch_ranges(8, 4) == [range(0, 4), range(4, 8)]
    assert batch_ranges(3, 10) == [range(0, 3)]
    assert batch_ranges(0, 5) == []
    with pytest.raises(ValueError):
        batch_ranges(10, 0)


def test_a_new_folder_records_the_study_and_the_default_batch_size(tmp_path):
    folder = open_folder(tmp_path / 'r', n_cases=10, batch_size=None)
    info = json.loads((tmp_path / 'r' / store.STUDY_FILE).read_text())
    assert (info['spec_digest'], info['batch_size'], info['cases'], info['batches']) == ('a' * 64, 3, 10, 4)
    assert info['versions']['pyarrow'] and info['study'] == 'tiny'
    assert (tmp_path / 'r' / store.SPEC_FILE).read_text().startswith('study: tiny')
    assert folder.missing() == [0, 1, 2, 3]


def test_reopening_takes_the_folders_batch_size_and_lists_only_missing_batches(tmp_path):
    folder = open_folder(tmp_path, batch_size=4)
    folder.write_part(1, [row(i) for i in range(4, 8)])
    again = open_folder(tmp_path, batch_size=None)
    assert again.info.batch_size == 4
    assert again.missing() == [0, 2] and again.done() == [1]


def test_another_spec_in_the_folder_is_refused_in_one_line_naming_it(tmp_path):
    open_folder(tmp_path)
    with pytest.raises(StoreError) as exc:
        open_folder(tmp_path, spec=FakeSpec(digest='b' * 64))
    message = str(exc.value)
    assert str(tmp_path) in message and 'another spec' in message and 'new folder' in message
    assert '\n' not in message


def test_another_batch_size_in_the_folder_is_refused_and_the_right_one_named(tmp_path):
    open_folder(tmp_path, batch_size=4)
    with pytest.raises(StoreError, match='batch size 4, not 5.*--batch-size 4'):
        open_folder(tmp_path, batch_size=5)


def test_a_folder_with_other_files_is_not_taken_for_a_study(tmp_path):
    (tmp_path / 'notes.txt').write_text('mine')
    with pytest.raises(StoreError, match='notes.txt but no study.json'):
        open_folder(tmp_path)
    assert not (tmp_path / store.STUDY_FILE).exists()


def test_a_folder_that_cannot_be_created_is_one_error(tmp_path):
    (tmp_path / 'file').write_text('')
    with pytest.raises(StoreError, match='cannot create'):
        open_folder(tmp_path / 'file' / 'r')
    with pytest.raises(StoreError, match='not a folder'):
        open_folder(tmp_path / 'file')


def test_parts_are_renamed_into_place_and_leftover_temporary_files_are_removed(tmp_path):
    folder = open_folder(tmp_path)
    folder.write_part(0, [row(i) for i in range(4)])
    assert sorted(p.name for p in folder.parts_dir.iterdir()) == ['batch-00000.parquet']
    (folder.parts_dir / '.tmp-batch-00001.parquet.x').write_bytes(b'half a file')
    open_folder(tmp_path)
    assert sorted(p.name for p in folder.parts_dir.iterdir()) == ['batch-00000.parquet']


def test_an_unreadable_or_short_part_runs_again_with_a_warning(tmp_path):
    folder = open_folder(tmp_path)
    write_all(folder)
    folder.part_path(0).write_bytes(b'PAR1 not really')
    pq.write_table(store.rows_table([row(4)]), folder.part_path(1))
    assert folder.missing() == [0, 1]
    assert len(folder.warnings) == 2 and 'unreadable' in folder.warnings[0] and '1 rows, not 4' in folder.warnings[1]


def test_a_part_must_hold_exactly_its_batchs_cases(tmp_path):
    folder = open_folder(tmp_path)
    with pytest.raises(ValueError, match='batch 0'):
        folder.write_part(0, [row(i) for i in range(1, 5)])
    assert folder.missing() == [0, 1, 2]


def test_the_final_tables_do_not_depend_on_the_order_the_parts_were_written(tmp_path):
    a, b = open_folder(tmp_path / 'a'), open_folder(tmp_path / 'b')
    write_all(a, [0, 1, 2])
    write_all(b, [2, 0, 1])
    paths_a, paths_b = a.finish(), b.finish()
    table_a = pq.read_table(paths_a.results_parquet)
    assert table_a.column('case_id').to_pylist() == list(range(10))
    assert table_a.equals(pq.read_table(paths_b.results_parquet))
    assert paths_a.results_csv.read_bytes() == paths_b.results_csv.read_bytes()
    assert paths_a.summary_csv.read_bytes() == paths_b.summary_csv.read_bytes()
    assert paths_a.rows == 10


def test_finishing_with_a_batch_missing_is_refused(tmp_path):
    folder = open_folder(tmp_path)
    write_all(folder, [0, 2])
    with pytest.raises(StoreError, match='1 of 3 batches are not written yet .first: batch-00001.parquet'):
        folder.finish()


def test_a_column_int_in_one_part_and_float_in_another_becomes_float(tmp_path):
    folder = open_folder(tmp_path, n_cases=4, batch_size=2)
    folder.write_part(0, [row(0, delay=1), row(1, delay=2)])
    folder.write_part(1, [row(2, delay=math.nan), row(3, delay=4)])
    table = folder.read_parts()
    assert table.column('loop.delay_samples').to_pylist()[:2] == [1.0, 2.0]


def test_nearest_rank_keeps_inf_and_ignores_nan():
    values = np.array([3.0, 1.0, math.nan, 2.0, math.inf])
    assert nearest_rank(values, 50.0) == 2.0
    assert nearest_rank(values, 95.0) == math.inf
    assert nearest_rank(values, 100.0) == math.inf
    assert nearest_rank(np.array([5.0]), 50.0) == 5.0
    assert math.isnan(nearest_rank(np.array([math.nan]), 50.0))


def test_the_summary_counts_stability_and_faults_per_law():
    rows = [row(0, law='pid', overshoot=1.0), row(1, law='pid', stable=False, fault='OSCILLATION', overshoot=9.0),
            row(2, law='pid', overshoot=2.0, settling=math.inf), row(3, law='pid', overshoot=3.0),
            row(4, law='nonlinear', fault='BREAKDOWN', stable=False), row(5, law='nonlinear')]
    random.Random(1).shuffle(rows)
    table = store.rows_table(sorted(rows, key=lambda r: r['case_id']))
    pid, nonlinear = summarize(table)
    assert (pid['law'], pid['cases'], pid['stable'], pid['stable_fraction']) == ('pid', 4, 3, 0.75)
    assert (pid['faults'], pid['faults_OSCILLATION'], pid['faults_BREAKDOWN']) == (1, 1, 0)
    assert (pid['stability_stable'], pid['stability_sustained']) == (3, 1)
    assert (pid['overshoot_pct_max_p50'], pid['overshoot_pct_max_p95'], pid['overshoot_pct_max_max']) == (2.0, 9.0, 9.0)
    assert pid['settling_time_s_max_max'] == math.inf
    assert (nonlinear['cases'], nonlinear['breakdown'], nonlinear['faults_BREAKDOWN']) == (2, 1, 1)
    assert list(pid) == list(nonlinear)
    assert not any('sim_wall' in key for key in pid)


def test_the_summary_csv_writes_floats_exactly_and_inf_as_inf():
    text = store.summary_csv_text([{'law': 'pid', 'x': 0.1 + 0.2, 'y': math.inf, 'ok': True}])
    assert text == 'law,x,y,ok\npid,0.30000000000000004,inf,true\n'
