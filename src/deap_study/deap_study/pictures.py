"""The pictures of a study and their page, from ``results.parquet`` (matplotlib, Agg, no pyplot).

:func:`write_pictures` writes, into one folder:

* per law, a **stability map** (the fraction of the cases at each grid point that are ``stable``:
  no fault would latch, every step settled, no growing or sustained ring) and an **overshoot
  map** (the median over the cases at each grid point of ``overshoot_pct_max``; its colours end at
  :data:`OVERSHOOT_SCALE_LIMITS` times :data:`OVERSHOOT_LIMIT_PCT`, cells above the limit outlined), over the first
  two grid parameters that vary for that law. A cell where a fault would latch in at least one
  case is hatched and says how many; a third grid parameter with at most
  :data:`MAX_FACETS` values gives one panel per value; any further grid parameter and the
  Monte-Carlo draws are pooled in each cell. With one grid parameter the map is a curve; with
  none it is skipped, and ``pictures.md`` says why;
* the **distribution of settling times** (``settling_time_s_max``, the worst step of each case)
  per law under Monte-Carlo error: one ECDF per law, overlaid, each curve ending at the fraction
  of cases that settled; the legend counts the unsettled ones. A study without Monte-Carlo
  draws has none, and ``pictures.md`` says so;
* the **worst cases** per law as ``worst_cases.md`` and ``worst_cases.csv``, each with the
  command that replays it (:mod:`deap_study.worst_cases`, :func:`worst_cases` re-exported here);
* ``pictures.md``, a page that shows every picture and says what was drawn otherwise, or left out, and why.

The table is read by :mod:`deap_study.results` (:class:`ResultsError`, re-exported here, when
it cannot be): which varied parameters are grid axes and which Monte-Carlo ones comes from the
folder's ``spec.yaml`` when there is one, else from the table. Axis labels are the parameter
names with the unit their suffix gives (``plant.film_thickness_m [m]``).

``python -m deap_study.pictures RESULTS [-o OUT]`` writes them (default ``RESULTS/pictures``).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from .results import Results, ResultsError, axis_label, distinct_values, load_results, value_text
from .worst_cases import worst_cases, write_worst_cases

#: A third grid parameter with at most this many values gives one panel per value.
MAX_FACETS = 6
#: The overshoot the robustness criterion allows [%]: cells above it are outlined.
OVERSHOOT_LIMIT_PCT = 5.0


def _file_part(law: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]', '_', law)


# ---------------------------------------------------------------------- cells
@dataclass(frozen=True)
class Cell:
    """What the cases at one grid point (pooled over draws and unmapped grid axes) say.

    Attributes:
        cases: how many cases fall in the cell.
        stable_fraction: the fraction of them that are ``stable`` (NaN: none).
        overshoot_pct_median: median of their ``overshoot_pct_max`` (NaN: none finite) [%].
        faulted: how many would latch a fault (or broke down).
        faults: the fault codes with their counts.
        out_of_reach: how many have a film that cannot hold every level (``levels_out_of_reach``).
    """

    cases: int
    stable_fraction: float
    overshoot_pct_median: float
    faulted: int
    faults: dict[str, int]
    out_of_reach: int = 0


def cell_of(res: Results, rows: np.ndarray) -> Cell:
    """The :class:`Cell` of the rows ``rows``."""
    if rows.size == 0:
        return Cell(0, math.nan, math.nan, 0, {})
    c = res.columns
    overshoot = c['overshoot_pct_max'][rows].astype(float)
    finite = overshoot[np.isfinite(overshoot)]
    codes = [code if code else 'BREAKDOWN' for code, broke in zip(c['fault'][rows], _breakdown(res, rows))
             if code or broke]
    out_of_reach = (int(np.sum(c['levels_out_of_reach'][rows].astype(float) > 0))
                    if 'levels_out_of_reach' in c else 0)
    return Cell(cases=int(rows.size), stable_fraction=float(np.mean(c['stable'][rows].astype(bool))),
                overshoot_pct_median=float(np.median(finite)) if finite.size else math.nan,
                faulted=len(codes), faults=dict(Counter(codes)), out_of_reach=out_of_reach)


def _breakdown(res: Results, rows: np.ndarray) -> np.ndarray:
    if 'breakdown' in res.columns:
        return res.columns['breakdown'][rows].astype(bool)
    return np.zeros(rows.size, dtype=bool)


def law_axes(res: Results, law: str) -> list[str]:
    """The grid parameters that take two values or more among the cases of ``law``, in order."""
    rows = res.rows_of(law)
    return [name for name in res.grid if len(distinct_values(res.columns[name][rows])) >= 2]


# ---------------------------------------------------------------------- figures
def _new_figure(cols: int, *, width_in: float, height_in: float) -> tuple[Figure, list[Any]]:
    fig = Figure(figsize=(width_in, height_in), layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, cols, squeeze=False, sharey=True)
    return fig, list(axes[0])


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format='png', dpi=120)
    return path


@dataclass(frozen=True)
class _MapKind:
    name: str           # file stem and title word
    value: Callable[[Cell], float]
    text: Callable[[Cell], str]
    cmap: str
    colorbar: str


_STABILITY = _MapKind(
    'stability', lambda cell: cell.stable_fraction,
    lambda cell: f'{100 * cell.stable_fraction:.0f} %', 'RdYlGn', 'fraction of the cases stable [-]')


def pct_text(value: float) -> str:
    """A percentage for a cell: two significant digits below 10 %, whole percents above (``172 %``)."""
    if math.isnan(value):
        return 'n/a'
    return f'{value:.0f} %' if abs(value) >= 10.0 else f'{value:.2g} %'


_OVERSHOOT = _MapKind(
    'overshoot', lambda cell: cell.overshoot_pct_median, lambda cell: pct_text(cell.overshoot_pct_median),
    'viridis', 'median overshoot_pct_max [%]')
#: The overshoot map's colour scale ends at this many times :data:`OVERSHOOT_LIMIT_PCT` (larger medians
#: take its top colour and their number), so that the range around the limit stays readable.
OVERSHOOT_SCALE_LIMITS = 4.0


def _pooled_text(res: Results, law: str, mapped: Sequence[str], what: str = 'cell') -> str:
    pooled = [n for n in law_axes(res, law) if n not in mapped]
    parts = [f'{res.draws} draw{"s" if res.draws != 1 else ""}']
    parts += [f'{n} ({len(distinct_values(res.columns[n][res.rows_of(law)]))} values)' for n in pooled]
    return f'each {what} pools ' + ', '.join(parts)


def _draw_map(res: Results, law: str, axes_names: list[str], kind: _MapKind) -> Figure:
    """The map ``kind`` of ``law`` over ``axes_names[:2]``, one panel per value of ``axes_names[2]``."""
    c = res.columns
    rows = res.rows_of(law)
    x_name, y_name = axes_names[0], axes_names[1]
    xs = distinct_values(c[x_name][rows])
    ys = distinct_values(c[y_name][rows])
    facet_name = axes_names[2] if len(axes_names) > 2 else None
    facets: list[float | None] = [None]
    if facet_name is not None:
        facets = list(distinct_values(c[facet_name][rows]))
    mapped = [x_name, y_name] + ([facet_name] if facet_name else [])
    cells: list[dict[tuple[int, int], Cell]] = []
    for facet in facets:
        in_facet = rows if facet is None else rows[c[facet_name][rows] == facet]
        grid: dict[tuple[int, int], Cell] = {}
        for i, x in enumerate(xs):
            for j, y in enumerate(ys):
                grid[(i, j)] = cell_of(res, in_facet[(c[x_name][in_facet] == x) & (c[y_name][in_facet] == y)])
        cells.append(grid)
    values = [kind.value(cell) for grid in cells for cell in grid.values() if cell.cases]
    finite = [v for v in values if math.isfinite(v)]
    top = OVERSHOOT_SCALE_LIMITS * OVERSHOOT_LIMIT_PCT
    vmin, vmax = (0.0, 1.0) if kind is _STABILITY else (0.0, min(max([1.0, *finite]), top))
    extend = 'max' if kind is _OVERSHOOT and any(v > vmax for v in finite) else 'neither'
    width = min(4.2 + 3.6 * len(facets), 20.0)
    fig, axes = _new_figure(len(facets), width_in=width, height_in=4.4)
    font = 9 if len(xs) * len(ys) <= 36 else 7 if len(xs) * len(ys) <= 100 else 0
    image = None
    for ax, facet, grid in zip(axes, facets, cells):
        data = np.full((len(ys), len(xs)), np.nan)
        for (i, j), cell in grid.items():
            data[j, i] = kind.value(cell) if cell.cases else np.nan
        image = ax.imshow(np.ma.masked_invalid(data), origin='lower', cmap=kind.cmap, vmin=vmin, vmax=vmax,
                          aspect='auto')
        ax.set_facecolor('0.85')   # cells without data
        for (i, j), cell in grid.items():
            _mark_cell(ax, i, j, cell, kind, vmin, vmax, font)
        ax.set_xticks(range(len(xs)), [value_text(v) for v in xs])
        ax.set_yticks(range(len(ys)), [value_text(v) for v in ys])
        ax.set_xlabel(axis_label(x_name))
        if facet is not None:
            ax.set_title(f'{facet_name} = {value_text(facet)}', fontsize='medium')
    axes[0].set_ylabel(axis_label(y_name))
    if image is not None:
        fig.colorbar(image, ax=axes, label=kind.colorbar, shrink=0.9, extend=extend)
    legend = [Patch(facecolor='none', edgecolor='black', hatch='///', label='a fault would latch in a case')]
    if any(cell.out_of_reach for grid in cells for cell in grid.values()):
        legend.append(Patch(facecolor='none', edgecolor='0.35', ls=':', lw=2,
                            label='the film cannot hold every level (out of reach)'))
    if kind is _OVERSHOOT:
        legend.append(Patch(facecolor='none', edgecolor='red', lw=2,
                            label=f'median overshoot above {OVERSHOOT_LIMIT_PCT:g} %'))
    fig.legend(handles=legend, loc='outside lower center', ncols=len(legend), fontsize='small', frameon=False)
    fig.suptitle(f'{law}: {kind.name} ({_pooled_text(res, law, mapped)})', fontsize='medium')
    return fig


def _mark_cell(ax: Any, i: int, j: int, cell: Cell, kind: _MapKind, vmin: float, vmax: float, font: int) -> None:
    if not cell.cases:
        if font:
            ax.text(i, j, 'no data', ha='center', va='center', fontsize=font, color='0.3')
        return
    if cell.faulted:
        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1.0, 1.0, fill=False, hatch='///', edgecolor='black',
                               lw=0.0))
    if kind is _OVERSHOOT and cell.overshoot_pct_median > OVERSHOOT_LIMIT_PCT:
        ax.add_patch(Rectangle((i - 0.46, j - 0.46), 0.92, 0.92, fill=False, edgecolor='red', lw=2.0))
    if cell.out_of_reach:
        ax.add_patch(Rectangle((i - 0.40, j - 0.40), 0.80, 0.80, fill=False, edgecolor='0.35', ls=':', lw=2.0))
    if font:
        value = kind.value(cell)
        level = (value - vmin) / (vmax - vmin) if math.isfinite(value) and vmax > vmin else 0.5
        dark = level < 0.35 if kind is _OVERSHOOT else not 0.2 <= level <= 0.85   # white text on dark colours
        text = kind.text(cell) + (f'\n{cell.faulted}/{cell.cases} faulted' if cell.faulted else '')
        text += f'\n{cell.out_of_reach}/{cell.cases} out of reach' if cell.out_of_reach else ''
        ax.text(i, j, text, ha='center', va='center', fontsize=font, color='white' if dark else 'black',
                bbox={'boxstyle': 'round,pad=0.15', 'facecolor': 'white', 'alpha': 0.6, 'lw': 0}
                if cell.faulted else None)


def _draw_curve(res: Results, law: str, name: str) -> Figure:
    """Stability and median overshoot of ``law`` against its one grid parameter ``name``."""
    c = res.columns
    rows = res.rows_of(law)
    xs = distinct_values(c[name][rows])
    cells = [cell_of(res, rows[c[name][rows] == x]) for x in xs]
    fig = Figure(figsize=(7.0, 5.6), layout='constrained')
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(xs, [cell.stable_fraction for cell in cells], 'o-', color='C2')
    top.set_ylim(-0.05, 1.05)
    top.set_ylabel('fraction of the cases stable [-]')
    bottom.plot(xs, [cell.overshoot_pct_median for cell in cells], 'o-', color='C0')
    bottom.axhline(OVERSHOOT_LIMIT_PCT, color='red', lw=0.8, ls='--', label=f'{OVERSHOOT_LIMIT_PCT:g} %')
    bottom.set_ylabel('median overshoot_pct_max [%]')
    bottom.set_ylim(bottom=0.0)
    bottom.set_xlabel(axis_label(name))
    faulted = [(x, cell) for x, cell in zip(xs, cells) if cell.faulted]
    for ax, value in ((top, lambda cell: cell.stable_fraction), (bottom, lambda cell: cell.overshoot_pct_median)):
        if faulted:
            ax.plot([x for x, _ in faulted], [value(cell) for _, cell in faulted], 'x', color='black', ms=10,
                    mew=2, label='a fault would latch in a case')
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(loc='best', fontsize='small')
    pooled = _pooled_text(res, law, [name], 'point')
    fig.suptitle(f'{law}: stability and overshoot ({pooled})', fontsize='medium')
    return fig


def _settled_times(res: Results, law: str) -> tuple[np.ndarray, int]:
    """The finite ``settling_time_s_max`` of ``law``'s cases, sorted, and how many cases it has."""
    times = res.columns['settling_time_s_max'][res.rows_of(law)].astype(float)
    return np.sort(times[np.isfinite(times)]), int(times.size)


def _draw_settling(res: Results) -> Figure:
    """One ECDF of the settling times per law, overlaid; each ends (dotted) at the fraction settled."""
    fig = Figure(figsize=(7.5, 4.8), layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    settled = {law: _settled_times(res, law) for law in res.laws}
    right_s = max([0.0, *(float(times[-1]) for times, _ in settled.values() if times.size)]) * 1.1 or 1.0
    for k, (law, (times, total)) in enumerate(settled.items()):
        points = len(np.unique(res.columns['grid_index'][res.rows_of(law)]))
        label = (f'{law}: {times.size}/{total} settled, {total - times.size} unsettled'
                 + (f' (median {np.median(times):.3g} s' if times.size else ' (')
                 + f'; {points} grid point{"s" if points != 1 else ""} x {res.draws} draws)')
        if times.size:
            fraction = np.arange(1, times.size + 1) / total
            ax.step(np.concatenate([times[:1], times]), np.concatenate([[0.0], fraction]), where='post',
                    color=f'C{k}', label=label)
            ax.hlines(fraction[-1], times[-1], right_s, colors=f'C{k}', linestyles=':')
        else:
            ax.plot([], [], color=f'C{k}', label=label)
    ax.set_xlim(0.0, right_s)
    ax.set_xlabel('settling_time_s_max: the worst step of the case [s]')
    ax.set_ylabel('fraction of the cases settled within [-]')
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    ax.set_title('settling times under Monte-Carlo error, per law', fontsize='medium')
    return fig


# ---------------------------------------------------------------------- all of it
def write_pictures(results: Results | pa.Table | str | Path, out_dir: str | Path, *, n_worst: int = 10,
                   say: Callable[[str], None] | None = None) -> list[Path]:
    """Write the study's pictures, its worst cases and ``pictures.md`` into ``out_dir``.

    Args:
        results: the results folder, its ``results.parquet``, or a pyarrow table of rows.
        out_dir: where to write (created).
        n_worst: worst cases per law.
        say: called with each line that says what was left out and why (default: nothing).

    Returns:
        The paths written: the pictures, ``worst_cases.md``, ``worst_cases.csv``, ``pictures.md``.

    Raises:
        ResultsError: the results cannot be read or lack a required column.
    """
    res = load_results(results)
    if len(res) == 0:
        raise ResultsError('the results table has no rows')
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    notes: list[str] = []
    page = ['# Study pictures', '',
            f'{len(res)} cases: {len(res.laws)} law{"s" if len(res.laws) != 1 else ""} '
            f'({", ".join(res.laws)}), grid {", ".join(res.grid) or "none"}, '
            f'Monte-Carlo {", ".join(res.monte_carlo) or "none"} ({res.draws} draw{"s" if res.draws != 1 else ""}).',
            '']

    def note(text: str) -> None:
        notes.append(text)
        if say is not None:
            say(text)

    for law in res.laws:
        axes_names = law_axes(res, law)
        stem = _file_part(law)
        if len(axes_names) >= 2:
            names = axes_names[:2]
            if len(axes_names) > 2 and len(distinct_values(res.columns[axes_names[2]][res.rows_of(law)])) <= MAX_FACETS:
                names.append(axes_names[2])   # one panel per value
            for kind in (_STABILITY, _OVERSHOOT):
                path = _save(_draw_map(res, law, names, kind), out / f'{kind.name}_{stem}.png')
                written.append(path)
                page += [f'![{law}: {kind.name} map]({path.name})', '']
        elif len(axes_names) == 1:
            note(f'{law}: one grid parameter varies ({axes_names[0]}): stability and overshoot as curves, no map')
            path = _save(_draw_curve(res, law, axes_names[0]), out / f'stability_overshoot_{stem}.png')
            written.append(path)
            page += [f'![{law}: stability and overshoot]({path.name})', '']
        else:
            note(f'{law}: no grid parameter takes two values for this law: no stability or overshoot map')
    if res.draws > 1:
        path = _save(_draw_settling(res), out / 'settling_times.png')
        written.append(path)
        page += ['![settling times per law](settling_times.png)', '']
    else:
        note('no Monte-Carlo draws (one case per grid point): no distribution of settling times')
    written += write_worst_cases(res, out, n_worst)
    page += ['Worst cases: [worst_cases.md](worst_cases.md) ([CSV](worst_cases.csv)).', '']
    if notes:
        page += ['Notes (what is drawn otherwise, or not at all, and why):', '', *(f'- {t}' for t in notes), '']
    index = out / 'pictures.md'
    index.write_text('\n'.join(page), encoding='utf-8')
    written.append(index)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deap_study.pictures RESULTS [-o OUT]``."""
    parser = argparse.ArgumentParser(prog='python -m deap_study.pictures',
                                     description='Write the maps, the settling-time distribution and the worst '
                                                 'cases of a study from its results folder.')
    parser.add_argument('results', type=Path, help='the results folder (with results.parquet)')
    parser.add_argument('-o', '--out', type=Path, default=None, help='output folder (default RESULTS/pictures)')
    parser.add_argument('-n', '--worst', type=int, default=10, help='worst cases per law (default 10)')
    args = parser.parse_args(argv)
    try:
        paths = write_pictures(args.results, args.out or args.results / 'pictures', n_worst=args.worst,
                               say=lambda text: print(text, flush=True))
    except ResultsError as exc:
        print(f'pictures: error: {exc}', file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    return 0


__all__ = ['MAX_FACETS', 'OVERSHOOT_LIMIT_PCT', 'OVERSHOOT_SCALE_LIMITS', 'Cell', 'ResultsError', 'cell_of',
           'law_axes', 'main', 'pct_text', 'worst_cases', 'write_pictures']


if __name__ == '__main__':
    raise SystemExit(main())
