"""The worst cases of a study, from ``results.parquet``: ranked, listed, and how to replay each.

:func:`worst_cases` ranks a study's cases worst first (by default by severity: a fault would
latch, then not stable, then the overshoot, then the settling time) with their parameters and
the command that replays each (``ros2 run deap_bench replay_case RESULTS CASE_ID``);
:func:`write_worst_cases` writes the worst of each law as ``worst_cases.md`` and
``worst_cases.csv``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .results import PARAMETER_PREFIXES, Results, ResultsError, axis_label, load_results

#: The metric columns the worst-case lists show, in order.
WORST_METRICS = ('fault', 'stable', 'stability', 'overshoot_pct_max', 'settling_time_s_max',
                 'steady_state_error_n_max', 'oscillation_amplitude_n_max', 'hv_peak_v')
#: The default ranking of :func:`worst_cases`.
SEVERITY = 'severity'


def _severity_key(res: Results, i: int) -> tuple[float, ...]:
    """Sorts worst first: a fault, then not stable, then overshoot, then settling time (larger first)."""
    c = res.columns
    faulted = bool(c['fault'][i]) or ('breakdown' in c and bool(c['breakdown'][i]))
    overshoot = float(c['overshoot_pct_max'][i])
    settling = float(c['settling_time_s_max'][i])
    return (0.0 if faulted else 1.0 if not bool(c['stable'][i]) else 2.0,
            -overshoot if not math.isnan(overshoot) else math.inf,
            -settling if not math.isnan(settling) else -math.inf)


def worst_cases(table: Results | pa.Table | str | Path, n: int = 10, by: str = SEVERITY,
                law: str | None = None) -> list[dict[str, Any]]:
    """The ``n`` worst cases, worst first, each with its parameters and its replay command.

    Args:
        table: the results (folder, ``results.parquet`` or table).
        n: how many.
        by: ``'severity'`` (a fault would latch, then not stable, then the overshoot, then the
            settling time), or a numeric column, larger worse (NaN last).
        law: only this law's cases (default: all).

    Returns:
        One dict per case: ``rank``, ``case_id``, ``law``, ``grid_index``, ``draw``, ``seed``, the
        metrics of :data:`WORST_METRICS`, ``parameters`` (name -> value applied, without the NaN of a
        law that ignores a parameter) and ``replay``.

    Raises:
        ResultsError: ``by`` is not a numeric column, or ``law`` is not in the table.
    """
    res = load_results(table)
    c = res.columns
    rows = np.arange(len(res)) if law is None else res.rows_of(law)
    if law is not None and rows.size == 0:
        raise ResultsError(f'no law {law!r} in the results (laws: {", ".join(res.laws)})')
    if by == SEVERITY:
        order = sorted(rows.tolist(), key=lambda i: (_severity_key(res, i), int(c['case_id'][i])))
    else:
        if by not in c or c[by].dtype == object:
            numeric = [k for k, v in c.items() if v.dtype != object and not k.startswith(PARAMETER_PREFIXES)]
            raise ResultsError(f'cannot rank by {by!r}: use severity or one of {", ".join(numeric)}')
        values = c[by].astype(float)
        order = sorted(rows.tolist(), key=lambda i: (math.isnan(values[i]), -values[i] if not math.isnan(values[i])
                                                     else 0.0, int(c['case_id'][i])))
    out = []
    for rank, i in enumerate(order[:max(0, n)], start=1):
        row: dict[str, Any] = {'rank': rank, 'case_id': int(c['case_id'][i]), 'law': str(c['law'][i]),
                               'grid_index': int(c['grid_index'][i]), 'draw': int(c['draw'][i])}
        if 'seed' in c:
            row['seed'] = int(c['seed'][i])
        for name in WORST_METRICS:
            if name in c:
                value = c[name][i]
                row[name] = value.item() if hasattr(value, 'item') else value
        row['parameters'] = {name: c[name][i].item() for name in res.parameters
                             if not math.isnan(float(c[name][i]))}   # ints stay ints
        row['replay'] = res.replay_command(row['case_id'])
        out.append(row)
    return out


def _metric_text(value: Any) -> str:
    """A metric as a table cell (its unit is in the column's header)."""
    if isinstance(value, (bool, np.bool_)):
        return 'yes' if value else 'no'
    if isinstance(value, str):
        return value or '-'
    value = float(value)
    if math.isinf(value):
        return 'never'
    return '-' if math.isnan(value) else f'{value:.4g}'


def write_worst_cases(res: Results, out_dir: Path, n: int = 10, by: str = SEVERITY) -> list[Path]:
    """``worst_cases.md`` and ``worst_cases.csv``: the ``n`` worst cases of each law."""
    per_law = {law: worst_cases(res, n, by, law) for law in res.laws}
    metrics = [m for m in WORST_METRICS if m in res.columns]
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / 'worst_cases.csv'
    header = ['law', 'rank', 'case_id', 'grid_index', 'draw', 'seed', *metrics, *res.parameters, 'replay']
    with open(csv_path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for rows in per_law.values():
            for row in rows:
                writer.writerow([row.get(k, '') if k not in res.parameters else row['parameters'].get(k, '')
                                 for k in header])
    lines = ['# Worst cases', '',
             f'The {n} worst cases of each law, ranked by {by}'
             + (' (a fault would latch, then not stable, then the largest overshoot, then the longest '
                'settling time)' if by == SEVERITY else ' (largest first)')
             + '. Each line\'s command reruns the case offline and checks its metrics; with `--bench` it '
               'writes the parameter files and prints the commands that run it on the simulated bench.', '']
    for law, rows in per_law.items():
        lines += [f'## {law}', '',
                  '| rank | case | draw | ' + ' | '.join(axis_label(m) for m in metrics) + ' | parameters | replay |',
                  '| ' + ' | '.join(['---'] * (len(metrics) + 5)) + ' |']
        for row in rows:
            cells = [str(row['rank']), str(row['case_id']), str(row['draw'])]
            cells += [_metric_text(row[m]) for m in metrics]
            cells.append(', '.join(f'{k} = {v:.6g}' for k, v in row['parameters'].items()) or '-')
            cells.append(f'`{row["replay"]}`')
            lines.append('| ' + ' | '.join(cells) + ' |')
        lines.append('')
    md_path = out_dir / 'worst_cases.md'
    md_path.write_text('\n'.join(lines), encoding='utf-8')
    return [md_path, csv_path]


__all__ = ['SEVERITY', 'WORST_METRICS', 'worst_cases', 'write_worst_cases']
