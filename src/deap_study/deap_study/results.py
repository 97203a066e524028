"""A study's results table as read for its pictures and worst cases, and the labels of its names.

:func:`load_results` reads ``results.parquet`` (a results folder, the file, or a pyarrow table)
into :class:`Results`: the columns as numpy arrays, and which varied parameters are grid axes
and which Monte-Carlo ones. Those come from the folder's ``spec.yaml`` when there is one, else
from the table: a parameter that takes more than one value among the draws of one grid point
is a Monte-Carlo one. :func:`axis_label` gives a name with the unit its suffix gives
(``plant.film_thickness_m [m]``), :func:`value_text` a grid value as a tick label.
"""

from __future__ import annotations

import math
import re
import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

#: The prefixes of the columns that hold a varied input (the spec's names).
PARAMETER_PREFIXES = ('plant.', 'loop.', 'controller.')
#: Unit of a name by its suffix, longest suffix first (SI units in names, the house rule).
UNIT_SUFFIXES = (
    ('_v_per_m', 'V/m'), ('_v_per_n', 'V/N'), ('_v_per_s', 'V/s'), ('_v_per_v', 'V/V'),
    ('_samples', 'samples'), ('_pct', '%'), ('_pa', 'Pa'), ('_hz', 'Hz'), ('_m', 'm'), ('_s', 's'),
    ('_v', 'V'), ('_n', 'N'), ('_a', 'A'))
#: The columns every results table must have for the pictures.
REQUIRED_COLUMNS = ('case_id', 'law', 'grid_index', 'draw', 'stable', 'fault', 'overshoot_pct_max',
                    'settling_time_s_max')


class ResultsError(ValueError):
    """A results table or folder the pictures and worst cases cannot be drawn from; the message says why."""


@dataclass(frozen=True)
class Results:
    """A study's results table as columns, with what is known of its spec.

    Attributes:
        columns: every column of ``results.parquet`` as a numpy array (strings as objects).
        grid: the grid parameters, in the spec's order.
        monte_carlo: the Monte-Carlo parameters, in the spec's order.
        results_dir: the results folder, when the table was read from one (for the replay commands).
    """

    columns: dict[str, np.ndarray]
    grid: tuple[str, ...]
    monte_carlo: tuple[str, ...]
    results_dir: Path | None = None

    def __len__(self) -> int:
        return len(self.columns['case_id'])

    @property
    def laws(self) -> list[str]:
        """The law labels, in the order of their first case."""
        return list(dict.fromkeys(self.columns['law'].tolist()))

    @property
    def parameters(self) -> tuple[str, ...]:
        """Every varied parameter: the grid's, then the Monte-Carlo ones."""
        return self.grid + self.monte_carlo

    @property
    def draws(self) -> int:
        """The number of Monte-Carlo draws per grid point (1: none)."""
        return len(np.unique(self.columns['draw']))

    def rows_of(self, law: str) -> np.ndarray:
        """The indices of the rows of ``law``."""
        return np.flatnonzero(self.columns['law'] == law)

    def replay_command(self, case_id: int) -> str:
        """The command that replays case ``case_id`` of this folder."""
        folder = shlex.quote(str(self.results_dir)) if self.results_dir is not None else 'RESULTS'
        return f'ros2 run deap_bench replay_case {folder} {int(case_id)}'


# ---------------------------------------------------------------------- reading
def load_results(source: Results | pa.Table | str | Path) -> Results:
    """The results of ``source``: a results folder, its ``results.parquet``, or a pyarrow table.

    Raises:
        ResultsError: no such file, not a results table, or a required column missing.
    """
    if isinstance(source, Results):
        return source
    results_dir = None
    spec_mapping: dict[str, Any] | None = None
    if isinstance(source, pa.Table):
        table = source
    else:
        path = Path(source)
        if path.is_dir():
            path = path / 'results.parquet'
        if not path.is_file():
            raise ResultsError(f'{path}: no such results file (run the study first: ros2 run deap_bench sweep)')
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as exc:
            raise ResultsError(f'{path}: not a Parquet table ({exc})') from None
        results_dir = path.parent
        spec_mapping = _read_spec_mapping(results_dir / 'spec.yaml')
    missing = [name for name in REQUIRED_COLUMNS if name not in table.column_names]
    if missing:
        raise ResultsError(f'the results table lacks the column(s) {", ".join(missing)}')
    columns = {name: _as_array(table.column(name)) for name in table.column_names}
    grid, monte_carlo = _parameter_roles(columns, table.column_names, spec_mapping)
    return Results(columns, grid, monte_carlo, results_dir)


def _as_array(column: pa.ChunkedArray) -> np.ndarray:
    if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
        return np.array(['' if v is None else v for v in column.to_pylist()], dtype=object)
    if pa.types.is_boolean(column.type):
        return np.array([bool(v) for v in column.to_pylist()], dtype=bool)
    if pa.types.is_integer(column.type) and column.null_count == 0:
        return column.to_numpy()
    return np.array([math.nan if v is None else v for v in column.to_pylist()], dtype=float)


def _read_spec_mapping(path: Path) -> dict[str, Any] | None:
    """The spec as written (a mapping, in its order), or None when there is none or it does not read."""
    import yaml
    if not path.is_file():
        return None
    try:
        mapping = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError:
        return None
    return mapping if isinstance(mapping, dict) else None


def _parameter_roles(columns: dict[str, np.ndarray], names: Sequence[str],
                     spec: dict[str, Any] | None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(grid, Monte-Carlo) parameter names: the spec's, else as the table shows them."""
    varied = [n for n in names if n.startswith(PARAMETER_PREFIXES)]
    if spec is not None:
        grid = [n for n in (spec.get('grid') or {}) if n in columns]
        vary = ((spec.get('monte_carlo') or {}).get('vary') or {})
        monte_carlo = [n for n in vary if n in columns]
        if grid or monte_carlo:
            return tuple(grid), tuple(monte_carlo)
    grid, monte_carlo = [], []
    groups: dict[tuple[Any, Any], list[int]] = {}
    for i, key in enumerate(zip(columns['law'].tolist(), columns['grid_index'].tolist())):
        groups.setdefault(key, []).append(i)
    for name in varied:
        values = columns[name]
        spread = any(len(distinct_values(values[rows])) > 1 for rows in groups.values())
        (monte_carlo if spread else grid).append(name)
    return tuple(grid), tuple(monte_carlo)


def distinct_values(values: np.ndarray) -> list[float]:
    """The sorted distinct finite values of a numeric column."""
    values = values.astype(float)
    return sorted(set(values[np.isfinite(values)].tolist()))



# ---------------------------------------------------------------------- labels
def unit_of(name: str) -> str:
    """The unit a parameter or metric name's suffix gives (``''`` for none).

    A metric's statistic after its unit is skipped: ``overshoot_pct_max`` is in %.
    """
    name = re.sub(r'_(max|mean|min|median)$', '', name)
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ''


def axis_label(name: str) -> str:
    """``name [unit]``, or the name alone when its suffix gives no unit."""
    unit = unit_of(name)
    return f'{name} [{unit}]' if unit else name


def value_text(value: float) -> str:
    """A grid value as a tick label: integers as they are, others to 3 significant digits."""
    if float(value).is_integer() and abs(value) < 1e6:
        return str(int(value))
    return f'{value:.3g}'


__all__ = [
    'PARAMETER_PREFIXES', 'REQUIRED_COLUMNS', 'UNIT_SUFFIXES', 'Results', 'ResultsError', 'axis_label',
    'distinct_values', 'load_results', 'unit_of', 'value_text',
]
