"""The Monte-Carlo section of a study: its distributions, their draws and their reading (no I/O).

Distributions: ``normal: [mean, sd]``, ``uniform: [low, high]``, ``lognormal: [median, sigma]``
(sigma of the log), ``integers: [low, high]`` (inclusive), ``choice: [v, ...]``;
``relative: true`` makes the drawn number a factor of the nominal. An integer-valued name
(:data:`deap_study.names.INTEGER_NAMES`) takes ``integers`` or ``choice`` draws only, not
relative. :func:`read_monte_carlo` refuses a negative sd, low >= high, a non-positive median
and draws < 1, and checks every ``integers`` bound and ``choice`` value against the physical
range of its field.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .names import INTEGER_NAMES, check_value, nominal_value
from .validation import Reader

DISTRIBUTIONS = ('normal', 'uniform', 'lognormal', 'integers', 'choice')
"""The Monte-Carlo distributions, by key."""

_MC_KEYS = ('draws', 'vary')


@dataclass(frozen=True)
class Distribution:
    """The Monte-Carlo distribution of one varied name.

    Attributes:
        name: the varied name.
        kind: one of :data:`DISTRIBUTIONS`.
        args: its arguments as written.
        relative: the drawn number is a factor of the nominal.
    """

    name: str
    kind: str
    args: tuple[float, ...]
    relative: bool = False

    def draw(self, rng: np.random.Generator, nominal: float | int) -> float | int:
        """One value from ``rng`` (one variate consumed; a factor times ``nominal`` when relative)."""
        a = self.args
        if self.kind == 'normal':
            x: float | int = float(rng.normal(a[0], a[1]))
        elif self.kind == 'uniform':
            x = float(rng.uniform(a[0], a[1]))
        elif self.kind == 'lognormal':
            x = float(rng.lognormal(math.log(a[0]), a[1]))
        elif self.kind == 'integers':
            x = int(rng.integers(int(a[0]), int(a[1]), endpoint=True))
        else:   # choice
            x = a[int(rng.integers(len(a)))]
        if self.relative:
            x = float(nominal) * x
        return int(x) if self.name in INTEGER_NAMES else float(x)

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {self.kind: list(self.args)}
        if self.relative:
            out['relative'] = True
        return out


@dataclass(frozen=True)
class MonteCarlo:
    """The Monte-Carlo section: ``draws`` draws of every name of ``vary`` (in their order)."""

    draws: int
    vary: tuple[Distribution, ...] = ()

    def to_mapping(self) -> dict[str, Any]:
        return {'draws': self.draws, 'vary': {d.name: d.to_mapping() for d in self.vary}}


def read_monte_carlo(r: Reader, value: Any, controller_types: Sequence[str]) -> MonteCarlo:
    """The spec's ``monte_carlo`` mapping ``value`` (SpecError of ``r``)."""
    value = r.mapping(value, 'monte_carlo', _MC_KEYS)
    if 'draws' not in value:
        raise r.error('monte_carlo.draws', 'missing (required)')
    draws = r.integer(value['draws'], 'monte_carlo.draws', 1)
    vary = r.mapping(value.get('vary') or {}, 'monte_carlo.vary')
    return MonteCarlo(draws=draws, vary=tuple(read_distribution(r, name, d, f'monte_carlo.vary.{name}',
                                                                controller_types)
                                              for name, d in vary.items()))


def read_distribution(r: Reader, name: str, value: Any, key: str, controller_types: Sequence[str]) -> Distribution:
    """The distribution of varied ``name`` written as ``value`` at ``key`` (SpecError of ``r``)."""
    r.name(name, key)
    r.check_used(name, key, controller_types)
    value = r.mapping(value, key, (*DISTRIBUTIONS, 'relative'))
    kind = r.one_of(value, key, DISTRIBUTIONS)
    relative = r.flag(value.get('relative', False), f'{key}.relative')
    k = f'{key}.{kind}'
    integer = name in INTEGER_NAMES
    if integer and (kind not in ('integers', 'choice') or relative):
        raise r.error(key, f'{name} takes integers: use {{integers: [low, high]}} or {{choice: [...]}}, '
                           'not relative')
    args = _distribution_args(r, value[kind], k, kind)
    dist = Distribution(name=name, kind=kind, args=tuple(args), relative=relative)
    if kind in ('choice', 'integers'):
        points = args if kind == 'choice' else [args[0], args[1]]
        for p in points:
            try:
                check_value(name, p * nominal_value(name, r.film) if relative else p, r.film)
            except ValueError as exc:
                raise r.error(k, f'{p!r}: {exc}') from None
    return dist


def _distribution_args(r: Reader, value: Any, k: str, kind: str) -> list[Any]:
    """The arguments of a ``kind`` distribution written as ``value`` at ``k``, checked."""
    if kind == 'choice':
        args = r.numbers(value, k)
        if not args:
            raise r.error(k, 'must list at least one value')
    elif kind == 'integers':
        args = r.numbers(value, k, 2)
        if not all(float(a).is_integer() for a in args) or args[0] > args[1]:
            raise r.error(k, f'[low, high] must be integers with low <= high, got {args}')
        args = [int(a) for a in args]
    else:
        args = r.numbers(value, k, 2)
        a, b = args
        if kind == 'normal' and b < 0:
            raise r.error(k, f'[mean, sd]: sd must be >= 0, got {b!r}')
        if kind == 'uniform' and not a < b:
            raise r.error(k, f'[low, high]: low must be below high, got {a!r}, {b!r}')
        if kind == 'lognormal' and not (a > 0 and b >= 0):
            raise r.error(k, f'[median, sigma]: median must be > 0 and sigma >= 0, got {a!r}, {b!r}')
    return args


__all__ = ['DISTRIBUTIONS', 'Distribution', 'MonteCarlo', 'read_distribution', 'read_monte_carlo']
