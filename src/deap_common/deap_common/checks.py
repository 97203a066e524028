"""Argument checks shared by every package: each returns the value as a float
or raises ``ValueError`` naming the bad argument.

Used by the plant model (:mod:`deap_model`), the force-control laws
(:mod:`deap_control.laws`, once per load-cell sample, so plain Python and
:mod:`math`, no numpy) and the experiment profiles (:mod:`deap_bench.profiles`).

A number is a real number that is not a ``bool`` (``True`` is not a force):
``int``, ``float`` and numpy's scalars pass; strings, ``None`` and containers
do not. Messages read ``"<name> must be ..., got <value>"``.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = ['require_at_least', 'require_finite', 'require_in_range', 'require_non_negative',
           'require_positive']


def _unit(unit: str) -> str:
    return f' {unit}' if unit else ''


def require_finite(name: str, value: object) -> float:
    """Return ``value`` as a float; raise ``ValueError`` naming ``name`` unless it is a finite number.

    Booleans, strings and other non-numbers are refused, as are NaN and ±inf.
    """
    if type(value) is float:  # the common case first: the control laws call this at 1 kHz
        number = value
    elif isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f'{name} must be a number, got {value!r}')
    else:
        number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {number!r}')
    return number


def require_positive(name: str, value: object, unit: str = '') -> float:
    """Return a finite ``value`` > 0 as a float, else raise ``ValueError`` naming ``name``.

    ``unit`` (e.g. ``'s'``), if given, follows the bound in the message.
    """
    number = require_finite(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0{_unit(unit)}, got {number!r}')
    return number


def require_non_negative(name: str, value: object, unit: str = '') -> float:
    """Return a finite ``value`` >= 0 as a float, else raise ``ValueError`` naming ``name``.

    ``unit`` (e.g. ``'s'``), if given, follows the bound in the message.
    """
    number = require_finite(name, value)
    if number < 0.0:
        raise ValueError(f'{name} must be >= 0{_unit(unit)}, got {number!r}')
    return number


def require_at_least(name: str, value: object, minimum: float) -> float:
    """Return a finite ``value`` >= ``minimum`` as a float, else raise ``ValueError`` naming ``name``."""
    number = require_finite(name, value)
    if number < minimum:
        raise ValueError(f'{name} must be >= {minimum}, got {number!r}')
    return number


def require_in_range(name: str, value: object, low: float, high: float) -> float:
    """Return a finite ``value`` with ``low <= value <= high`` as a float, else raise ``ValueError``."""
    number = require_finite(name, value)
    if not low <= number <= high:
        raise ValueError(f'{name} must be in [{low}, {high}], got {number!r}')
    return number
