"""Finding control laws by name: the entry-point group ``deap_control.laws`` (no rclpy).

The Python counterpart of ros2_control's pluginlib. A package adds a law by
declaring, in its ``setup.py``,

    entry_points={'deap_control.laws': ['my_law = my_pkg.my_law:MyLaw']}

where ``MyLaw`` subclasses :class:`~.base.ControlLaw` with
``controller_type = 'my_law'``. Once the package is installed (``colcon
build``, ``pip install``, or only its ``*.dist-info`` on ``PYTHONPATH``),
``force_controller`` offers ``controller_type:=my_law`` and declares the
law's parameters under ``my_law.``.

:meth:`LawRegistry.discover` loads every entry of the group once. An entry
that cannot be imported, or that is not a proper law, stays in the registry
with the reason, so that choosing it is refused with that reason rather
than as an unknown name.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from deap_common.params import ParamSpec

from .base import ControlLaw, LawContext

ENTRY_POINT_GROUP = 'deap_control.laws'
"""The entry-point group the controller node searches for laws."""

BUILTIN_ORDER = ('pid', 'nonlinear')
"""The project's first two laws, listed first; the rest follow by name."""


@dataclass(frozen=True)
class LawEntry:
    """One entry of the group: the law class, or why there is none.

    Attributes:
        name: the entry-point name, the law's ``controller_type`` and the
            prefix of its parameters.
        target: what the entry point names (``module:Class``).
        law: the law class, None when it could not be loaded.
        error: why it could not be loaded, None when it was.
        specs: its tunables under ``name.`` (empty when not loaded).
    """

    name: str
    target: str
    law: type[ControlLaw] | None
    error: str | None
    specs: tuple[ParamSpec, ...] = ()


def load_entry(name: str, target: str, loader) -> LawEntry:
    """Load one law with ``loader()`` (an entry point's ``load``) and check it is usable."""
    try:
        obj = loader()
    except Exception as exc:  # an import error, a syntax error, anything the module raises
        return LawEntry(name, target, None, f'law {name!r} ({target}) could not be loaded: '
                        f'{type(exc).__name__}: {exc}')
    reason = _why_not_a_law(name, obj)
    if reason is None:
        try:
            specs = tuple(dataclasses.replace(spec, name=f'{name}.{spec.name}')
                          for spec in obj.param_specs())
            reason = _why_bad_specs(specs)
        except Exception as exc:
            reason = f'{type(exc).__name__}: {exc}'
    if reason is not None:
        return LawEntry(name, target, None, f'law {name!r} ({target}) is not usable: {reason}')
    return LawEntry(name, target, obj, None, specs)


def _why_not_a_law(name: str, obj: Any) -> str | None:
    if not (isinstance(obj, type) and issubclass(obj, ControlLaw)):
        return f'{obj!r} is not a subclass of deap_control.laws.ControlLaw'
    if getattr(obj, '__abstractmethods__', None):
        return f'{obj.__name__} does not implement {", ".join(sorted(obj.__abstractmethods__))}'
    if getattr(obj, 'controller_type', None) != name:
        return (f'{obj.__name__}.controller_type is {getattr(obj, "controller_type", None)!r}, '
                f'not the entry-point name {name!r}')
    return None


def _why_bad_specs(specs: tuple[ParamSpec, ...]) -> str | None:
    for spec in specs:
        if not isinstance(spec, ParamSpec):
            return f'param_specs() returned {spec!r}, not a ParamSpec'
        try:
            spec.check(spec.default)
        except ValueError as exc:
            return f'the default of {spec.name} is not valid: {exc}'
    names = [spec.name for spec in specs]
    if len(set(names)) != len(names):
        return 'param_specs() names a parameter twice'
    return None


class LawRegistry:
    """The laws found, by name (module docstring)."""

    def __init__(self, entries: Iterable[LawEntry]) -> None:
        self._entries: dict[str, LawEntry] = {}
        for entry in entries:
            self._entries.setdefault(entry.name, entry)   # the first on the path wins
        order = [n for n in BUILTIN_ORDER if n in self._entries]
        order += sorted(n for n in self._entries if n not in BUILTIN_ORDER)
        self._entries = {n: self._entries[n] for n in order}

    @classmethod
    def discover(cls, group: str = ENTRY_POINT_GROUP) -> LawRegistry:
        """Every law of the entry-point ``group`` installed on ``sys.path``, loaded once."""
        return cls(load_entry(ep.name, ep.value, ep.load)
                   for ep in importlib.metadata.entry_points(group=group))

    @classmethod
    def of(cls, laws: Mapping[str, type[ControlLaw]]) -> LawRegistry:
        """A registry of the given classes (tests, offline tools)."""
        return cls(load_entry(name, f'{law.__module__}:{law.__qualname__}', lambda law=law: law)
                   for name, law in laws.items())

    # ------------------------------------------------------------ queries
    @property
    def names(self) -> tuple[str, ...]:
        """Every entry's name, the built-in laws first, loaded or not."""
        return tuple(self._entries)

    @property
    def entries(self) -> tuple[LawEntry, ...]:
        return tuple(self._entries.values())

    @property
    def errors(self) -> dict[str, str]:
        """``{name: reason}`` of the entries that could not be loaded."""
        return {e.name: e.error for e in self._entries.values() if e.error is not None}

    def specs(self) -> tuple[ParamSpec, ...]:
        """The tunables of every loaded law, each under its law's prefix."""
        return tuple(spec for e in self._entries.values() for spec in e.specs)

    def why_not(self, name: str) -> str | None:
        """Why law ``name`` cannot run, or None."""
        entry = self._entries.get(name)
        if entry is None:
            known = ', '.join(self._entries) or 'none'
            return f'no control law {name!r} in the entry-point group {ENTRY_POINT_GROUP} (known: {known})'
        return entry.error

    def law(self, name: str) -> type[ControlLaw]:
        """The class of law ``name``; ``ValueError`` with the reason if it cannot run."""
        reason = self.why_not(name)
        if reason is not None:
            raise ValueError(reason)
        law = self._entries[name].law
        assert law is not None
        return law

    def params_of(self, name: str, values: Mapping[str, Any]) -> dict[str, Any]:
        """Law ``name``'s own values (unprefixed) from the node's ``{prefixed name: value}``.

        Missing values take the law's defaults.
        """
        law = self.law(name)
        prefix = name + '.'
        return {spec.name: values.get(prefix + spec.name, spec.default) for spec in law.param_specs()}

    def build(self, name: str, values: Mapping[str, Any], context: LawContext) -> ControlLaw:
        """Law ``name`` from the node's values; ``ValueError`` naming the law if it cannot be built."""
        law = self.law(name)
        try:
            built = law.from_params(self.params_of(name, values), context)
        except ValueError as exc:
            raise ValueError(f'{name}: {exc}') from None
        except Exception as exc:  # a third-party law must not take the node down
            raise ValueError(f'{name}: building the law failed: {type(exc).__name__}: {exc}') from None
        if not isinstance(built, ControlLaw):
            raise ValueError(f'{name}: from_params returned {type(built).__name__}, not a ControlLaw')
        return built
