"""The errors of a spec and the checks every part of its validation shares (no I/O).

:class:`SpecError` is what a spec that cannot run raises: it names the source, the key and
what is allowed. :class:`Reader` holds the checks of scalars, lists, mappings and varied
names that :mod:`deap_study.spec`, :mod:`deap_study.grid` and :mod:`deap_study.distributions`
read their parts with, each failure a :class:`SpecError` of the reader's ``source``.

YAML 1.1 reads ``1e-6`` (no dot) as a string: a string that parses as a finite number is
taken as that number.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any

from deap_model import Parameters

from .names import NO_EFFECT_OFFLINE, NOMINAL_PLANT, applies_to, law_of_param, split_name


class SpecError(ValueError):
    """A spec that cannot run: the message names the source, the key and what is allowed."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        super().__init__(f'{source}: {key}: {message}' if key else f'{source}: {message}')

    def __reduce__(self):
        """Pickled with its three parts (it may cross from a worker process to the client)."""
        return type(self), (self.source, self.key, self.message)


class Reader:
    """The shared checks of a spec's validation, every error a :class:`SpecError` of ``source``.

    Attributes:
        source: where the spec was read from (for the messages).
        film: the nominal plant the spec's values depart from (the spec's ``film`` once read).
    """

    def __init__(self, source: str) -> None:
        self.source = source
        self.film: Parameters = NOMINAL_PLANT

    def error(self, key: str, message: str) -> SpecError:
        return SpecError(self.source, key, message)

    def mapping(self, value: Any, key: str, allowed: Sequence[str] | None = None) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.error(key, f'must be a mapping, got {_kind(value)}')
        for k in value:
            if not isinstance(k, str):
                raise self.error(key, f'keys must be strings, got {k!r}')
            if allowed is not None and k not in allowed:
                raise self.error(f'{key}.{k}' if key else k,
                                 f'unknown key (allowed: {", ".join(allowed)})')
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise self.error(key, f'must be a number, got {value!r}') from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f'must be a number, got {_kind(value)} {value!r}')
        if not math.isfinite(value):
            raise self.error(key, f'must be finite, got {value!r}')
        return value

    def integer(self, value: Any, key: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(key, f'must be an integer >= {minimum}, got {value!r}')
        return value

    def numbers(self, value: Any, key: str, count: int | None = None) -> list[float]:
        if not isinstance(value, (list, tuple)):
            raise self.error(key, f'must be a list of numbers, got {_kind(value)}')
        if count is not None and len(value) != count:
            raise self.error(key, f'must be a list of {count} numbers, got {len(value)}')
        return [self.number(v, f'{key}[{i}]') for i, v in enumerate(value)]

    def one_of(self, value: Mapping[str, Any], key: str, forms: Sequence[str]) -> str:
        """The one key of ``value`` among ``forms`` (a distribution, an axis form); SpecError otherwise."""
        given = [f for f in forms if f in value]
        if len(given) != 1:
            raise self.error(key, f'needs exactly one of {", ".join(forms)}, got {given or "none"}')
        return given[0]

    def known(self, name: str, known: Sequence[str], key: str, what: str, otherwise: str) -> None:
        """SpecError naming the closest of ``known`` (or ``otherwise``) unless ``name`` is one of them."""
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=3)
            hint = f'did you mean {", ".join(close)}?' if close else otherwise
            raise self.error(key, f'no {what} {name!r} ({hint})')

    def flag(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f'must be true or false, got {value!r}')
        return value

    def name(self, name: str, key: str) -> tuple[str, str]:
        try:
            kind, rest = split_name(name)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        if kind == 'controller' and rest in NO_EFFECT_OFFLINE:
            raise self.error(key, f'{rest} changes nothing in the offline loop (the node\'s set-point '
                                  'checks and watchdog); vary a gain, the amplifier model or the low-pass')
        return kind, rest

    def check_used(self, name: str, key: str, controller_types: Sequence[str]) -> None:
        """SpecError unless one of the study's laws (``controller_types``) uses varied ``name``."""
        if not any(applies_to(name, law) for law in controller_types):
            owner = law_of_param(split_name(name)[1])
            raise self.error(key, f'a parameter of law {owner!r}, which the study does not run '
                                  f'(laws: {", ".join(controller_types)})')


def _kind(value: Any) -> str:
    return 'nothing' if value is None else type(value).__name__


__all__ = ['Reader', 'SpecError']
