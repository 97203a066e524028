"""The grid of a study: its axes (:class:`GridAxis`) and the reading of their forms (no I/O).

An axis is a list of values, ``{values: [...]}``, ``{scale: [...]}`` (factors of the
nominal), ``{linspace: [a, b, n]}`` or ``{geomspace: [a, b, n]}`` (values; with
``relative: true``, factors of the nominal). :func:`read_grid` checks each value against the
physical range of its field with every other field nominal
(:func:`deap_study.names.check_value`) and refuses an empty axis or one that repeats a value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .names import check_value, nominal_value
from .validation import Reader

AXIS_FORMS = ('values', 'scale', 'linspace', 'geomspace')
"""The forms of a grid axis, by key (a bare list is ``values``)."""


@dataclass(frozen=True)
class GridAxis:
    """One axis of the grid: its name, the form written and the values applied.

    Attributes:
        name: the varied name (``plant.film_thickness_m``).
        form: ``values``, ``scale``, ``linspace`` or ``geomspace`` (:data:`AXIS_FORMS`).
        args: the numbers written (the values, the factors, or ``[a, b, n]``).
        relative: ``linspace``/``geomspace`` give factors of the nominal (``scale`` always does).
        values: the values applied, in order (ints for an integer name).
    """

    name: str
    form: str
    args: tuple[float, ...]
    relative: bool
    values: tuple[float | int, ...]

    def to_mapping(self) -> Any:
        if self.form == 'values':
            return list(self.args)
        out: dict[str, Any] = {self.form: list(self.args)}
        if self.relative and self.form != 'scale':
            out['relative'] = True
        return out


def read_grid(r: Reader, value: Any, controller_types: Sequence[str]) -> tuple[GridAxis, ...]:
    """The axes of the spec's ``grid`` mapping ``value``, in the order written (SpecError of ``r``)."""
    value = r.mapping(value, 'grid')
    return tuple(read_axis(r, name, spec, f'grid.{name}', controller_types) for name, spec in value.items())


def read_axis(r: Reader, name: str, value: Any, key: str, controller_types: Sequence[str]) -> GridAxis:
    """The axis of varied ``name`` written as ``value`` at ``key`` (SpecError of ``r``)."""
    r.name(name, key)
    r.check_used(name, key, controller_types)
    relative = False
    if isinstance(value, (list, tuple)):
        form, args = 'values', r.numbers(value, key)
    else:
        value = r.mapping(value, key, (*AXIS_FORMS, 'relative'))
        form = r.one_of(value, key, AXIS_FORMS)
        relative = r.flag(value.get('relative', False), f'{key}.relative')
        if relative and form in ('values', 'scale'):
            raise r.error(f'{key}.relative', f'only with linspace or geomspace ({form} '
                                             f'{"is always relative" if form == "scale" else "gives values"})')
        args = _space_args(r, value[form], f'{key}.{form}', form)
    if form in ('values', 'scale'):
        points = list(args)
    else:
        points = list(np.linspace(args[0], args[1], int(args[2])) if form == 'linspace'
                      else np.geomspace(args[0], args[1], int(args[2])))
    if form == 'scale' or relative:
        points = [p * nominal_value(name, r.film) for p in points]
    if not points:
        raise r.error(key, 'is empty (an axis needs at least one value)')
    applied = []
    for i, p in enumerate(points):
        try:
            applied.append(check_value(name, float(p), r.film))
        except ValueError as exc:
            what = f'{form}[{i}] = {args[i]!r}' if form in ('values', 'scale') else f'point {i} ({float(p)!r})'
            raise r.error(key, f'{what}: {exc}') from None
    if len(set(applied)) != len(applied):
        raise r.error(key, f'repeats a value ({", ".join(map(repr, applied))}): each point is a case')
    return GridAxis(name=name, form=form, args=tuple(args), relative=relative, values=tuple(applied))


def _space_args(r: Reader, value: Any, key: str, form: str) -> list[float]:
    if form in ('values', 'scale'):
        return r.numbers(value, key)
    a, b, n = r.numbers(value, key, 3)
    if not (float(n).is_integer() and n >= 1):
        raise r.error(key, f'[a, b, n]: n must be an integer >= 1, got {n!r}')
    if form == 'geomspace' and not (a > 0 and b > 0):
        raise r.error(key, f'[a, b, n]: a and b must be > 0 for a geomspace, got {a!r}, {b!r}')
    return [a, b, int(n)]


__all__ = ['AXIS_FORMS', 'GridAxis', 'read_axis', 'read_grid']
