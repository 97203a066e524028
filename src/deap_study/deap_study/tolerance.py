"""How much model error each law tolerates: ``python -m deap_study.tolerance RESULTS...``.

A tolerance study varies one parameter of the plant or the loop on a grid around its nominal
value (``studies/tolerance/``), the laws keeping their nominal film model. A case *fails*
(:class:`Criterion`) when the HV driver's detectors would latch a fault
(:mod:`deap_study.case_run`), the film breaks down, or a step overshoots by more than
``overshoot_limit_pct`` of its size (5 % by default); with ``require_settled``, also when a
step does not settle (on the paper staircase a film that needs more than the driver's clamp
cannot reach the last levels). For each law, walking out from the nominal value on each
side, the tolerated range ends before the first grid value at which any case of the law
fails; :class:`Tolerance` holds that range, the first failing value on each side and why
it fails.

A film far enough from the nominal cannot hold the staircase at all, whatever the law:
its force at 0 V is below the first level, or the driver's clamp (or breakdown) stops it
above the last one (the levels the steps go to; the lead-in's level only starts the
first step). Such a grid value is *out of reach* (:mod:`deap_study.reach`) and ends the
range too, named as such: that is the bench's limit, not the law's.

The command reads one or more results folders (each with its ``spec.yaml``), takes each
folder's grid parameter, and prints one Markdown table: a row per parameter and law.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deap_model import Parameters
from deap_study.names import INTEGER_NAMES, NOMINAL_LOOP, split_name
from deap_study.reach import out_of_reach
from deap_study.results import Results, ResultsError, load_results, unit_of
from deap_study.spec import SpecError, load_spec

#: A step's overshoot above this share of its size fails the case [%].
OVERSHOOT_LIMIT_PCT = 5.0


@dataclass(frozen=True)
class Tolerance:
    """The range of ``parameter`` around ``nominal`` over which every case of ``law`` passes.

    ``low`` and ``high`` are the outermost grid values tolerated on each side (``None`` when the
    nominal itself fails); ``fails_below`` and ``fails_above`` the first failing grid values
    beyond them (``None``: none fails on the grid), with the reason in ``why_below`` and
    ``why_above``.
    """

    law: str
    parameter: str
    nominal: float
    low: float | None
    high: float | None
    fails_below: float | None = None
    fails_above: float | None = None
    why_below: str = ''
    why_above: str = ''


@dataclass(frozen=True)
class Criterion:
    """When a case fails: a fault or breakdown, an overshoot above ``overshoot_limit_pct``
    [% of the step], and (with ``require_settled``) a step that does not settle."""

    overshoot_limit_pct: float = OVERSHOOT_LIMIT_PCT
    require_settled: bool = False

    def text(self) -> str:
        return (f'no fault, overshoot ≤ {self.overshoot_limit_pct:g} %'
                + (', every step settled' if self.require_settled else ''))


def case_failure(res: Results, i: int, criterion: Criterion = Criterion()) -> str:
    """Why case row ``i`` fails (``''`` when it passes): a breakdown, the fault, the overshoot,
    or the steps that did not settle."""
    c = res.columns
    if 'breakdown' in c and bool(c['breakdown'][i]):
        return 'breakdown'
    if c['fault'][i]:
        return str(c['fault'][i])
    overshoot = float(c['overshoot_pct_max'][i])
    if math.isfinite(overshoot) and overshoot > criterion.overshoot_limit_pct:
        return f'overshoot {overshoot:.1f} %'
    if criterion.require_settled and 'steps' in c and 'settled_steps' in c:
        steps, settled = int(c['steps'][i]), int(c['settled_steps'][i])
        if settled < steps:
            return f'unsettled {steps - settled} of {steps} steps'
    return ''


def point_failure(res: Results, rows: np.ndarray, criterion: Criterion = Criterion()) -> str:
    """Why a grid point fails (``''``: every case passes): the reasons of its failing cases,
    faults first, with their counts when several cases were run there."""
    reasons = [r for r in (case_failure(res, int(i), criterion) for i in rows) if r]
    if not reasons:
        return ''
    faults = sorted({r for r in reasons if not r.startswith(('overshoot', 'unsettled'))})
    overshoots = [r for r in reasons if r.startswith('overshoot')]
    parts = faults + sorted({r for r in reasons if r.startswith('unsettled')})
    if overshoots:
        worst = max(float(r.split()[1]) for r in overshoots)
        parts.append(f'overshoot up to {worst:.1f} %')
    count = f' ({len(reasons)} of {len(rows)} cases)' if len(rows) > 1 else ''
    return ', '.join(parts) + count


def reach_check(levels_n: Sequence[float], nominal_plant: Parameters, parameter: str) -> Callable[[float], str]:
    """A function of a grid value of ``parameter`` that says why the staircase ``levels_n`` is out
    of reach of the film there (``''``: every level is within :func:`deap_study.reach.film_reach_n`)."""
    kind, key = split_name(parameter)

    def reason(value: float) -> str:
        plant, limit = nominal_plant, NOMINAL_LOOP.driver_v_sig_limit_v
        if kind == 'plant':
            plant = nominal_plant.replace(**{key: int(value) if parameter in INTEGER_NAMES else value})
        elif parameter == 'loop.driver_v_sig_limit_v':
            limit = value
        return out_of_reach(levels_n, plant, limit)[1]
    return reason


def tolerances(res: Results, parameter: str, nominal: float, criterion: Criterion = Criterion(),
               reach: Callable[[float], str] | None = None) -> list[Tolerance]:
    """The :class:`Tolerance` of every law of ``res`` along grid ``parameter``; ``reach`` (a grid
    value -> why the staircase is out of the film's reach, ``''`` if not) ends a range where the
    film cannot hold the staircase.

    Raises:
        ResultsError: ``parameter`` is not a column, or the grid does not hold ``nominal``.
    """
    if parameter not in res.columns:
        raise ResultsError(f'the results have no column {parameter!r}')
    out = []
    for law in res.laws:
        rows = res.rows_of(law)
        values = res.columns[parameter][rows].astype(float)
        grid = sorted(set(values[np.isfinite(values)].tolist()))
        if not any(math.isclose(v, nominal, rel_tol=1e-9, abs_tol=1e-12) for v in grid):
            raise ResultsError(f'{parameter}: the grid of {law} does not hold the nominal {nominal:g}')
        why = {v: (reach(v) if reach is not None else '')
               or point_failure(res, rows[np.isclose(values, v, rtol=1e-12, atol=0.0)], criterion) for v in grid}
        centre = min(range(len(grid)), key=lambda k: abs(grid[k] - nominal))
        if why[grid[centre]]:
            out.append(Tolerance(law, parameter, nominal, None, None, grid[centre], grid[centre],
                                 why[grid[centre]], why[grid[centre]]))
            continue
        lo = centre
        while lo > 0 and not why[grid[lo - 1]]:
            lo -= 1
        hi = centre
        while hi < len(grid) - 1 and not why[grid[hi + 1]]:
            hi += 1
        below = grid[lo - 1] if lo > 0 else None
        above = grid[hi + 1] if hi < len(grid) - 1 else None
        out.append(Tolerance(law, parameter, nominal, grid[lo], grid[hi], below, above,
                             why[below] if below is not None else '', why[above] if above is not None else ''))
    return out


def number_text(value: float) -> str:
    """A value to 4 significant digits without an exponent from 1 up (``1285``, ``39400``, ``4.5``),
    with one below 1e-3 (``3.6e-06``)."""
    if value == 0 or not math.isfinite(value):
        return f'{value:g}'
    if abs(value) < 1e-3:
        return f'{value:.3g}'
    decimals = max(0, 3 - math.floor(math.log10(abs(value))))
    return f'{value:.{decimals}f}'.rstrip('0').rstrip('.') if decimals else f'{value:.0f}'


def _value(value: float | None, t: Tolerance, unit: str) -> str:
    """A value with its unit and, for a real-valued parameter, its factor of the nominal."""
    if value is None:
        return '—'
    text = number_text(value) + (f' {unit}' if unit else '')
    if t.nominal and t.parameter not in INTEGER_NAMES:
        text += f' (×{value / t.nominal:.2f})'
    return text


def table_lines(rows: Sequence[Tolerance], criterion: Criterion = Criterion()) -> list[str]:
    """The tolerances as a Markdown table."""
    lines = [f'| parameter | nominal | law | tolerated ({criterion.text()}) | fails below at | fails above at |',
             '| --- | --- | --- | --- | --- | --- |']
    for t in rows:
        unit = unit_of(t.parameter)
        nominal = number_text(t.nominal) + (f' {unit}' if unit else '')
        if t.low is None:
            tolerated = f'nothing: the nominal fails ({t.why_below})'
            below = above = '—'
        else:
            tolerated = f'{_value(t.low, t, unit)} … {_value(t.high, t, unit)}'
            below = (f'{_value(t.fails_below, t, unit)}: {t.why_below}'
                     if t.fails_below is not None else 'none on the grid')
            above = (f'{_value(t.fails_above, t, unit)}: {t.why_above}'
                     if t.fails_above is not None else 'none on the grid')
        lines.append(f'| `{t.parameter}` | {nominal} | {t.law} | {tolerated} | {below} | {above} |')
    return lines


def folder_tolerances(folder: str | Path, criterion: Criterion = Criterion()) -> list[Tolerance]:
    """The tolerances of one results folder along its only grid parameter.

    Raises:
        ResultsError: no results, no ``spec.yaml``, or a grid of other than one parameter.
    """
    res = load_results(folder)
    spec_path = Path(folder) / 'spec.yaml'
    try:
        spec = load_spec(spec_path)
    except (OSError, SpecError) as exc:
        raise ResultsError(f'{spec_path}: {exc}') from None
    if len(res.grid) != 1:
        raise ResultsError(f'{folder}: a tolerance study varies one grid parameter, this one '
                           f'{len(res.grid)} ({", ".join(res.grid) or "none"})')
    parameter = res.grid[0]
    # the steps' levels: the first level is the lead-in, and its step starts wherever it held
    reach = reach_check(spec.profile.levels_n[1:], spec.nominal_plant, parameter)
    return tolerances(res, parameter, float(spec.nominal_value(parameter)), criterion, reach)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m deap_study.tolerance', description=__doc__.splitlines()[0])
    parser.add_argument('results', nargs='+', help='results folders of one-parameter studies')
    parser.add_argument('--overshoot-limit', type=float, default=OVERSHOOT_LIMIT_PCT, metavar='PCT',
                        help='a step overshooting more than this [%% of the step] fails (default %(default)s)')
    parser.add_argument('--require-settled', action='store_true',
                        help='a step that does not settle fails too')
    args = parser.parse_args(argv)
    criterion = Criterion(args.overshoot_limit, args.require_settled)
    rows: list[Tolerance] = []
    try:
        for folder in args.results:
            rows.extend(folder_tolerances(folder, criterion))
    except ResultsError as exc:
        print(f'tolerance: {exc}', file=sys.stderr)
        return 1
    print('\n'.join(table_lines(rows, criterion)))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
