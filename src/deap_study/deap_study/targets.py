"""Performance targets of a tuning (``overshoot<=1%,settling<=0.5s``) and how a case is scored on them.

A target is ``NAME<=VALUE[UNIT]``; several are joined by commas. The names and the result
columns (of a study row) they bound:

==============  ===============================  ==================
name            column                           units
==============  ===============================  ==================
overshoot       ``overshoot_pct_max``            ``%`` (default)
settling        ``settling_time_s_max``          ``s`` (default), ``ms``
steady_error    ``steady_state_error_n_max``     ``N`` (default), ``mN``
oscillation     ``oscillation_amplitude_n_max``  ``N`` (default), ``mN``
hv_peak         ``hv_peak_v``                    ``V`` (default), ``kV``
==============  ===============================  ==================

Each column is the worst over the profile's steps. The *cost* of one case is the largest
``value / limit`` over the targets, so a case meets every target exactly when its cost is
at most 1; a case whose value is NaN or infinite (a step that never settled), that would have
latched a fault, whose film broke down, or that rings (``growing`` / ``sustained``) costs
infinity.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: name -> (column, unit of the column, {unit as typed (lower case): factor to the column's unit}).
METRICS: dict[str, tuple[str, str, dict[str, float]]] = {
    'overshoot': ('overshoot_pct_max', '%', {'': 1.0, '%': 1.0}),
    'settling': ('settling_time_s_max', 's', {'': 1.0, 's': 1.0, 'ms': 1e-3}),
    'steady_error': ('steady_state_error_n_max', 'N', {'': 1.0, 'n': 1.0, 'mn': 1e-3}),
    'oscillation': ('oscillation_amplitude_n_max', 'N', {'': 1.0, 'n': 1.0, 'mn': 1e-3}),
    'hv_peak': ('hv_peak_v', 'V', {'': 1.0, 'v': 1.0, 'kv': 1e3}),
}

#: Stability verdicts (column ``stability``) that make a case fail whatever its metrics.
RINGING = frozenset({'growing', 'sustained'})

_TARGET = re.compile(r'^\s*([a-z_]+)\s*<=\s*([-+0-9.eE]+)\s*([a-zA-Z%]*)\s*$')


class TargetError(ValueError):
    """A target text that cannot be read; the message says which part and why."""


@dataclass(frozen=True)
class Target:
    """One bound ``column <= limit`` on a study's result column.

    Attributes:
        name: the target's name (a key of :data:`METRICS`).
        column: the result column it bounds.
        limit: the bound, in the column's unit (> 0).
        unit: the column's unit (``%``, ``s``, ``N``, ``V``).
    """

    name: str
    column: str
    limit: float
    unit: str

    def __str__(self) -> str:
        return f'{self.name} <= {self.limit:g} {self.unit}'


def parse_targets(text: str) -> tuple[Target, ...]:
    """The targets of ``text`` (``overshoot<=1%,settling<=0.5s``), in the order written.

    Raises:
        TargetError: empty text, a part not of the form ``NAME<=VALUE[UNIT]``, an unknown
            name or unit, a limit that is not a finite number > 0, or a name given twice.
    """
    parts = [p for p in text.split(',') if p.strip()]
    if not parts:
        raise TargetError(f'no target in {text!r} (e.g. overshoot<=1%,settling<=0.5s)')
    targets: list[Target] = []
    for part in parts:
        m = _TARGET.match(part)
        if m is None:
            raise TargetError(f'target {part.strip()!r} is not NAME<=VALUE[UNIT] (e.g. overshoot<=1%)')
        name, number, unit = m.group(1), m.group(2), m.group(3)
        if name not in METRICS:
            raise TargetError(f'target {part.strip()!r}: unknown name {name!r} (one of {", ".join(METRICS)})')
        column, column_unit, factors = METRICS[name]
        factor = factors.get(unit.lower())
        if factor is None:
            units = ', '.join(u for u in factors if u)
            raise TargetError(f'target {part.strip()!r}: unit {unit!r} not one of {units}')
        try:
            limit = float(number) * factor
        except ValueError:
            raise TargetError(f'target {part.strip()!r}: {number!r} is not a number') from None
        if not (math.isfinite(limit) and limit > 0.0):
            raise TargetError(f'target {part.strip()!r}: the limit must be a finite number > 0')
        if any(t.name == name for t in targets):
            raise TargetError(f'target {name!r} given twice')
        targets.append(Target(name, column, limit, column_unit))
    return tuple(targets)


def case_cost(row: Mapping[str, Any], targets: Sequence[Target]) -> float:
    """The largest ``value / limit`` of ``row`` over ``targets`` (module docstring); inf when
    the case faulted, broke down, rings, or a bounded value is NaN or infinite."""
    if row.get('fault') or bool(row.get('breakdown', False)) or row.get('stability') in RINGING:
        return math.inf
    worst = 0.0
    for t in targets:
        value = float(row.get(t.column, math.nan))
        if not math.isfinite(value):
            return math.inf
        worst = max(worst, value / t.limit)
    return worst


def quantile(values: Iterable[float], q: float) -> float:
    """The ``q`` quantile of ``values`` as one of them (the smallest v with at least a fraction
    ``q`` of the values <= v), so that infinities need no interpolation; NaN when empty."""
    ordered = sorted(values)
    if not ordered:
        return math.nan
    k = max(0, math.ceil(q * len(ordered)) - 1)
    return ordered[min(k, len(ordered) - 1)]


__all__ = ['METRICS', 'RINGING', 'Target', 'TargetError', 'case_cost', 'parse_targets', 'quantile']
