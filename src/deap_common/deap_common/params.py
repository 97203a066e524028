"""Tunable settings described once: name, default, unit, description and range.

Every settings dataclass of deap-bench (the plant's ``Parameters``, the
drivers' ``HvSafetySettings`` and ``LoadCellSettings``, the controller's
settings, ...) declares its fields with :func:`setting`; a node's own
tunables are plain :class:`ParamSpec` tuples. From that single declaration

* :func:`param_specs` gives a tuple of :class:`ParamSpec` that a node turns
  into ROS parameters with ``ParameterDescriptor`` (description, range,
  read-only flag);
* the dataclass's ``__post_init__`` calls :func:`validate_settings`, so a bad
  value (wrong type, NaN, infinite, out of range) raises a ``ValueError`` that
  names the parameter -- a node's ``on_set_parameters`` callback can build
  the new settings with :func:`dataclasses.replace` and return the error
  text as the reason ``ros2 param set`` prints;
* :func:`settings_from_mapping` / :func:`settings_to_mapping` convert to and
  from flat ``{name: value}`` dictionaries (with an optional ``prefix`` such
  as ``"serial."``), e.g. the parameters a node has read.

There is no rclpy here; ``deap_common.rosutil`` turns specs into declared ROS
parameters.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

ParamValue = bool | int | float | str

_METADATA_KEY = 'deap_param'

T = TypeVar('T')


@dataclass(frozen=True)
class ParamSpec:
    """One tunable: what a node needs to declare it as a ROS parameter.

    ``min``/``max`` are inclusive and only apply to numbers; ``None`` means
    unbounded on that side. ``choices`` restricts a string. ``read_only``
    tunables (e.g. a serial port name) can only be set at start-up.
    """

    name: str
    default: ParamValue
    description: str
    unit: str = ''
    min: float | None = None
    max: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None

    @property
    def value_type(self) -> type:
        """Python type of the value: ``bool``, ``int``, ``float`` or ``str``."""
        return type(self.default)

    @property
    def full_description(self) -> str:
        """The description with the unit appended, e.g. ``'... [V/s]'``."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description

    def check(self, value: Any) -> ParamValue:
        """Return ``value`` converted to this spec's type, or raise ``ValueError``.

        An ``int`` is accepted for a ``float`` spec (and converted); a
        ``bool`` is never accepted for a number, nor a ``float`` for an
        ``int``. Numbers must be finite and inside ``[min, max]``.
        """
        kind = self.value_type
        if kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f'{self.name} must be a bool, got {value!r}')
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ValueError(f'{self.name} must be a string, got {value!r}')
            if self.choices is not None and value not in self.choices:
                raise ValueError(f'{self.name} must be one of {", ".join(self.choices)}, '
                                 f'got {value!r}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{self.name} must be a number, got {value!r}')
        if kind is int:
            if not isinstance(value, int):
                raise ValueError(f'{self.name} must be an integer, got {value!r}')
            number: int | float = value
        else:
            number = float(value)
            if not math.isfinite(number):
                raise ValueError(f'{self.name} must be finite, got {value!r}')
        if self.min is not None and number < self.min:
            raise ValueError(f'{self.name} = {value!r} is below its minimum {self.min!r}'
                             f'{" " + self.unit if self.unit else ""}')
        if self.max is not None and number > self.max:
            raise ValueError(f'{self.name} = {value!r} is above its maximum {self.max!r}'
                             f'{" " + self.unit if self.unit else ""}')
        return number


def setting(default: ParamValue, description: str, unit: str = '', *,
            min: float | None = None, max: float | None = None,
            read_only: bool = False, choices: tuple[str, ...] | None = None) -> Any:
    """Declare a dataclass field that is a tunable (see the module docstring)."""
    return dataclasses.field(default=default, metadata={
        _METADATA_KEY: (description, unit, min, max, read_only, choices)})


def param_specs(settings_cls: type) -> tuple[ParamSpec, ...]:
    """The :class:`ParamSpec` of every tunable field of a settings dataclass, in order."""
    specs = []
    for f in dataclasses.fields(settings_cls):
        meta = f.metadata.get(_METADATA_KEY)
        if meta is None:
            continue
        description, unit, lo, hi, read_only, choices = meta
        specs.append(ParamSpec(f.name, f.default, description, unit, lo, hi, read_only, choices))
    return tuple(specs)


def validate_settings(settings: Any) -> None:
    """Check every tunable field of ``settings`` against its spec.

    Called from the settings dataclasses' ``__post_init__``; ints given for
    float fields are converted in place. Raises ``ValueError`` naming the
    first bad field.
    """
    for spec in param_specs(type(settings)):
        value = spec.check(getattr(settings, spec.name))
        object.__setattr__(settings, spec.name, value)


def settings_from_mapping(settings_cls: type[T], values: Mapping[str, Any],
                          prefix: str = '') -> T:
    """Build ``settings_cls`` from ``{prefix + name: value}``; missing names keep defaults.

    Keys that do not start with ``prefix`` are ignored; a key with the
    prefix that is not a tunable of ``settings_cls`` raises ``ValueError``.
    """
    names = {spec.name for spec in param_specs(settings_cls)}
    kwargs = {}
    for key, value in values.items():
        if not key.startswith(prefix):
            continue
        name = key[len(prefix):]
        if name not in names:
            raise ValueError(f'unknown parameter {key!r} for {settings_cls.__name__}')
        kwargs[name] = value
    return settings_cls(**kwargs)


def with_prefix(specs: tuple[ParamSpec, ...], prefix: str) -> tuple[ParamSpec, ...]:
    """The same specs named ``prefix + name`` (e.g. ``serial.port``)."""
    return tuple(dataclasses.replace(spec, name=prefix + spec.name) for spec in specs)


def settings_to_mapping(settings: Any, prefix: str = '') -> dict[str, ParamValue]:
    """``{prefix + name: value}`` of every tunable field of ``settings``."""
    return {prefix + spec.name: getattr(settings, spec.name)
            for spec in param_specs(type(settings))}
