"""The results folder of a study: its layout, the resume bookkeeping, the final tables and the summary.

A study writes into one folder::

    RESULTS/
      spec.yaml              the spec, canonical form (StudySpec.to_mapping())
      study.json             spec digest, batch size, case and batch counts, package versions
      parts/batch-00000.parquet
      parts/batch-00001.parquet ...
                             one file per batch of consecutive case ids (batch k holds the
                             cases k*B .. (k+1)*B-1), written to a temporary name and renamed,
                             so a part that exists is complete
      results.parquet        every row, sorted by case_id (written once every part is there)
      results.csv            the same table as CSV
      summary.csv            one row per law (:func:`summarize`)

Resuming: :meth:`StudyFolder.open` on a folder that holds a study checks that it is the same
spec (digest) and the same batch size, and :meth:`StudyFolder.missing` names the batches
whose part is absent or unreadable; only those run again. The parts of an interrupted
study are the parts an uninterrupted one writes, so the final tables are identical
(every column but ``sim_wall_s``, the wall time of each case).

Everything here is plain file I/O on the client: the workers only compute rows.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import yaml

SPEC_FILE = 'spec.yaml'
STUDY_FILE = 'study.json'
PARTS_DIR = 'parts'
RESULTS_PARQUET = 'results.parquet'
RESULTS_CSV = 'results.csv'
SUMMARY_CSV = 'summary.csv'
#: Format of ``study.json``; a folder of another format is refused.
STUDY_FORMAT = 1
#: Packages whose versions ``study.json`` records (what produced the numbers).
VERSIONED_PACKAGES = ('deap_study', 'numpy', 'scipy', 'dask', 'distributed', 'pyarrow')
#: Fault names that always have a column in the summary (the HV driver's detectors the
#: simulated cases run); any other name that occurs gets one too.
SUMMARY_FAULTS = ('BREAKDOWN', 'OSCILLATION')
#: Metric columns summarised per law by their nearest-rank 50th and 95th percentiles and maximum.
SUMMARY_METRICS = ('overshoot_pct_max', 'settling_time_s_max', 'steady_state_error_n_max',
                   'oscillation_amplitude_n_max', 'ring_growth_per_s_max', 'hv_peak_v')
#: Values of the ``stability`` column, best first; the summary counts each.
STABILITY_CLASSES = ('stable', 'undecided', 'sustained', 'growing')

_PART_PREFIX = 'batch-'
_TMP_PREFIX = '.tmp-'


class StoreError(Exception):
    """A results folder that cannot be used; the message is one line naming the folder."""


class SpecLike(Protocol):
    """What the store needs of a study spec (:class:`deap_study.spec.StudySpec`)."""

    def digest(self) -> str: ...

    def to_mapping(self) -> dict[str, Any]: ...


def batch_ranges(n_cases: int, batch_size: int) -> list[range]:
    """The batches of a study: consecutive case ids ``0 .. n_cases-1`` in ranges of ``batch_size``.

    The last batch holds the remainder. Batch ``k`` is ``range(k*batch_size, min((k+1)*batch_size, n_cases))``.
    """
    if n_cases < 0:
        raise ValueError(f'n_cases must be >= 0, got {n_cases}')
    if batch_size < 1:
        raise ValueError(f'batch_size must be >= 1, got {batch_size}')
    return [range(start, min(start + batch_size, n_cases)) for start in range(0, n_cases, batch_size)]


def package_versions(names: Iterable[str] = VERSIONED_PACKAGES) -> dict[str, str]:
    """``{package: version}`` of the installed ``names`` (``'?'`` where unknown) and of Python."""
    versions = {'python': platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = '?'
    return versions


@dataclass(frozen=True)
class StudyInfo:
    """The content of ``study.json``: what identifies a study folder."""

    study: str
    spec_digest: str
    batch_size: int
    cases: int
    batches: int
    versions: dict[str, str] = field(default_factory=dict)
    format: int = STUDY_FORMAT

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + '\n'

    @classmethod
    def from_json(cls, text: str, source: str) -> StudyInfo:
        """Parse ``study.json``; ``source`` names it in the error."""
        try:
            data = json.loads(text)
            info = cls(study=str(data['study']), spec_digest=str(data['spec_digest']),
                       batch_size=int(data['batch_size']), cases=int(data['cases']),
                       batches=int(data['batches']), versions=dict(data.get('versions', {})),
                       format=int(data.get('format', 0)))
        except (ValueError, KeyError, TypeError) as exc:
            raise StoreError(f'{source}: not a readable study file ({exc.__class__.__name__}: {exc}); '
                             f'use a new folder') from None
        return info


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Write ``path`` through ``write(temporary path)`` in the same folder, then rename it into place.

    The file is flushed to disk before the rename: a reader (or a rerun after a kill) sees
    either no file or the whole file. The temporary file is removed if ``write`` fails.
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=_TMP_PREFIX + path.name + '.', dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        with open(tmp, 'rb') as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding='utf-8'))


def rows_table(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """The rows (dicts with the same keys, in the column order of the first) as an Arrow table."""
    if not rows:
        raise ValueError('no rows')
    columns = list(rows[0])
    for row in rows:
        if list(row) != columns:
            raise ValueError(f'row of case {row.get("case_id")} has columns {list(row)}, expected {columns}')
    return pa.table({name: pa.array([row[name] for row in rows]) for name in columns})


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@dataclass(frozen=True)
class FinalPaths:
    """The files :meth:`StudyFolder.finish` wrote."""

    results_parquet: Path
    results_csv: Path
    summary_csv: Path
    rows: int


class StudyFolder:
    """An opened results folder: its :class:`StudyInfo`, its parts and the final tables.

    Use :meth:`open` (checks or creates ``study.json``); the constructor only binds the paths.
    """

    def __init__(self, path: Path, info: StudyInfo) -> None:
        self.path = Path(path)
        self.info = info
        self.parts_dir = self.path / PARTS_DIR
        self.ranges = batch_ranges(info.cases, info.batch_size)
        #: One line per part :meth:`missing` found present but unusable (it runs again).
        self.warnings: list[str] = []

    @classmethod
    def open(cls, path: str | Path, spec: SpecLike, *, n_cases: int, batch_size: int | None,
             default_batch_size: int) -> StudyFolder:
        """Create a study folder for ``spec``, or reopen the one at ``path`` to resume it.

        ``batch_size`` None takes the folder's own batch size when it holds the study already,
        else ``default_batch_size``.

        Raises:
            StoreError: ``path`` cannot be created or written; it holds another spec (digest)
                or was started with another batch size; it holds files but no study.
        """
        path = Path(path)
        digest = spec.digest()
        mapping = spec.to_mapping()
        study = str(mapping.get('study', ''))
        try:
            path.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise StoreError(f'{path}: exists and is not a folder; name a folder for the results') from None
        except OSError as exc:
            raise StoreError(f'{path}: cannot create the results folder: {exc.strerror or exc}') from None
        study_file = path / STUDY_FILE
        if study_file.exists():
            try:
                text = study_file.read_text(encoding='utf-8')
            except OSError as exc:
                raise StoreError(f'{study_file}: cannot read: {exc.strerror or exc}') from None
            info = StudyInfo.from_json(text, str(study_file))
            if info.format != STUDY_FORMAT:
                raise StoreError(f'{path}: holds a study of format {info.format}, this version writes '
                                 f'{STUDY_FORMAT}; use a new folder')
            if info.spec_digest != digest:
                raise StoreError(f'{path}: holds study {info.study!r} of another spec (digest '
                                 f'{info.spec_digest[:12]}, this spec {digest[:12]}); use a new folder '
                                 f'for this spec')
            if batch_size is not None and batch_size != info.batch_size:
                raise StoreError(f'{path}: was started with batch size {info.batch_size}, not {batch_size}; '
                                 f'resume with --batch-size {info.batch_size} (or without it), or use a '
                                 f'new folder')
            if info.cases != n_cases or info.batches != len(batch_ranges(n_cases, info.batch_size)):
                raise StoreError(f'{path}: holds {info.cases} cases in {info.batches} batches, this spec '
                                 f'expands to {n_cases}; use a new folder')
            folder = cls(path, info)
            folder._prepare_parts()
            return folder
        leftovers = sorted(p.name for p in path.iterdir()
                           if p.name != SPEC_FILE and not (p.name == PARTS_DIR and p.is_dir()
                                                           and not any(p.iterdir())))
        if leftovers:
            raise StoreError(f'{path}: holds {", ".join(leftovers[:3])}{" ..." if len(leftovers) > 3 else ""} '
                             f'but no {STUDY_FILE}; use a new (or empty) folder')
        size = default_batch_size if batch_size is None else batch_size
        info = StudyInfo(study=study, spec_digest=digest, batch_size=size, cases=n_cases,
                         batches=len(batch_ranges(n_cases, size)), versions=package_versions())
        folder = cls(path, info)
        try:
            text = spec.to_yaml() if hasattr(spec, 'to_yaml') else yaml.safe_dump(mapping, sort_keys=False)
            _write_text(path / SPEC_FILE, text)
            folder._prepare_parts()
            # written last: a folder with study.json is a study whose spec.yaml and parts/ exist
            _write_text(study_file, info.to_json())
        except OSError as exc:
            raise StoreError(f'{path}: cannot write the results folder: {exc.strerror or exc}') from None
        return folder

    def _prepare_parts(self) -> None:
        """Make ``parts/`` and remove the temporary files a killed run left in it."""
        try:
            self.parts_dir.mkdir(exist_ok=True)
            for stale in self.parts_dir.glob(_TMP_PREFIX + '*'):
                stale.unlink()
            probe = self.parts_dir / f'{_TMP_PREFIX}probe-{os.getpid()}'
            probe.write_bytes(b'')
            probe.unlink()
        except OSError as exc:
            raise StoreError(f'{self.parts_dir}: cannot write: {exc.strerror or exc}') from None

    @property
    def n_batches(self) -> int:
        return len(self.ranges)

    def part_path(self, index: int) -> Path:
        """``parts/batch-NNNNN.parquet`` of batch ``index``."""
        return self.parts_dir / f'{_PART_PREFIX}{index:05d}.parquet'

    def part_ok(self, index: int) -> bool:
        """Whether batch ``index``'s part exists and holds its rows (its Parquet footer is read)."""
        path = self.part_path(index)
        if not path.exists():
            return False
        try:
            rows = pq.read_metadata(path).num_rows
        except (OSError, pa.ArrowException) as exc:
            self.warnings.append(f'{path}: unreadable ({exc}); its batch runs again')
            return False
        if rows != len(self.ranges[index]):
            self.warnings.append(f'{path}: holds {rows} rows, not {len(self.ranges[index])}; its batch runs again')
            return False
        return True

    def done(self) -> list[int]:
        """The batches whose part is written."""
        return [i for i in range(self.n_batches) if self.part_ok(i)]

    def missing(self) -> list[int]:
        """The batches still to run (no part, or one that is unusable), in order.

        :attr:`warnings` then holds one line per unusable part.
        """
        self.warnings = []
        return [i for i in range(self.n_batches) if not self.part_ok(i)]

    def write_part(self, index: int, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Write batch ``index``'s rows (sorted by case_id) as its part, atomically.

        Raises:
            ValueError: the rows are not exactly the batch's cases.
        """
        expected = list(self.ranges[index])
        ordered = sorted(rows, key=lambda row: int(row['case_id']))
        got = [int(row['case_id']) for row in ordered]
        if got != expected:
            raise ValueError(f'batch {index}: rows of cases {got[:5]}..., expected {expected[0]}..{expected[-1]}')
        table = rows_table(ordered)
        path = atomic_write(self.part_path(index), lambda tmp: pq.write_table(table, tmp))
        _fsync_dir(self.parts_dir)
        return path

    def read_parts(self) -> pa.Table:
        """Every part, concatenated and sorted by case_id.

        Raises:
            StoreError: a part is missing or the parts do not hold every case exactly once.
        """
        missing = self.missing()
        if missing:
            raise StoreError(f'{self.path}: {len(missing)} of {self.n_batches} batches are not written yet '
                             f'(first: {self.part_path(missing[0]).name})')
        if not self.ranges:
            raise StoreError(f'{self.path}: the study has no cases')
        tables = [pq.read_table(self.part_path(i)) for i in range(self.n_batches)]
        try:
            table = pa.concat_tables(tables, promote_options='permissive')
        except pa.ArrowException as exc:
            raise StoreError(f'{self.parts_dir}: the parts do not share their columns ({exc}); '
                             f'use a new folder') from None
        table = table.sort_by('case_id')
        ids = table.column('case_id').to_numpy()
        if not np.array_equal(ids, np.arange(self.info.cases)):
            raise StoreError(f'{self.parts_dir}: the parts do not hold cases 0..{self.info.cases - 1} '
                             f'exactly once; use a new folder')
        return table

    def finish(self) -> FinalPaths:
        """Write ``results.parquet``, ``results.csv`` and ``summary.csv`` from the parts (each atomically)."""
        table = self.read_parts()
        try:
            results = atomic_write(self.path / RESULTS_PARQUET, lambda tmp: pq.write_table(table, tmp))
            results_csv = atomic_write(self.path / RESULTS_CSV, lambda tmp: pa_csv.write_csv(table, tmp))
            summary_csv = _write_text(self.path / SUMMARY_CSV, summary_csv_text(summarize(table)))
        except OSError as exc:
            raise StoreError(f'{self.path}: cannot write the results: {exc.strerror or exc}') from None
        return FinalPaths(results, results_csv, summary_csv, table.num_rows)


def nearest_rank(values: np.ndarray, q: float) -> float:
    """The nearest-rank ``q``-th percentile of ``values`` (NaN dropped; inf kept), NaN if none.

    The smallest value with at least ``q`` % of the values at or below it: a value of the
    sample itself (no interpolation, so an unsettled case's inf stays inf).
    """
    finite_or_inf = values[~np.isnan(values)]
    if finite_or_inf.size == 0:
        return math.nan
    ordered = np.sort(finite_or_inf)
    rank = max(1, math.ceil(q / 100.0 * ordered.size))
    return float(ordered[rank - 1])


def summarize(table: pa.Table) -> list[dict[str, Any]]:
    """One row per law (in the order of their first case): the study's answer at a glance.

    Columns: ``law``, ``controller_type``, ``cases``, ``stable`` (count), ``stable_fraction``,
    ``breakdown`` (count), ``stability_<class>`` (count of each of :data:`STABILITY_CLASSES`),
    ``faults`` (cases with a latched fault), ``faults_<NAME>`` (per fault name: those of
    :data:`SUMMARY_FAULTS` and any other that occurs), then ``<metric>_p50``, ``_p95``, ``_max``
    of each of :data:`SUMMARY_METRICS` present (nearest rank over the cases, NaN ignored,
    inf kept: :func:`nearest_rank`). ``sim_wall_s`` is left out, so the summary of a rerun
    is the same file.
    """
    columns = set(table.column_names)
    laws = table.column('law').to_pylist()
    order = list(dict.fromkeys(laws))
    law_of = np.array(laws, dtype=object)
    faults = table.column('fault').to_pylist() if 'fault' in columns else [''] * table.num_rows
    fault_names = sorted(set(SUMMARY_FAULTS) | {f for f in faults if f})
    fault_of = np.array([f or '' for f in faults], dtype=object)
    types = table.column('controller_type').to_pylist() if 'controller_type' in columns else laws
    out: list[dict[str, Any]] = []
    for law in order:
        mask = law_of == law
        n = int(mask.sum())
        row: dict[str, Any] = {'law': law, 'controller_type': types[laws.index(law)], 'cases': n}
        if 'stable' in columns:
            stable = int(np.sum(np.asarray(table.column('stable').to_pylist(), dtype=bool)[mask]))
            row['stable'] = stable
            row['stable_fraction'] = stable / n
        if 'breakdown' in columns:
            row['breakdown'] = int(np.sum(np.asarray(table.column('breakdown').to_pylist(), dtype=bool)[mask]))
        if 'stability' in columns:
            stability = np.array(table.column('stability').to_pylist(), dtype=object)[mask]
            for name in STABILITY_CLASSES:
                row[f'stability_{name}'] = int(np.sum(stability == name))
        row['faults'] = int(np.sum(fault_of[mask] != ''))
        for name in fault_names:
            row[f'faults_{name}'] = int(np.sum(fault_of[mask] == name))
        for metric in SUMMARY_METRICS:
            if metric not in columns:
                continue
            values = np.array(table.column(metric).to_pylist(), dtype=float)[mask]
            row[f'{metric}_p50'] = nearest_rank(values, 50.0)
            row[f'{metric}_p95'] = nearest_rank(values, 95.0)
            row[f'{metric}_max'] = nearest_rank(values, 100.0)
        out.append(row)
    return out


def _csv_cell(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('nan' if math.isnan(value) else
                                                           ('inf' if value > 0 else '-inf'))
    return str(value)


def summary_csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """The summary rows as CSV (header from the first row; floats in shortest round-trip form)."""
    if not rows:
        return ''
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    header = list(rows[0])
    writer.writerow(header)
    for row in rows:
        writer.writerow([_csv_cell(row.get(name, '')) for name in header])
    return buffer.getvalue()


__all__ = ['FinalPaths', 'PARTS_DIR', 'RESULTS_CSV', 'RESULTS_PARQUET', 'SPEC_FILE', 'STUDY_FILE', 'SUMMARY_CSV',
           'StoreError', 'StudyFolder', 'StudyInfo', 'atomic_write', 'batch_ranges', 'nearest_rank',
           'package_versions', 'rows_table', 'summarize', 'summary_csv_text']
