"""Messages by type name, as YAML and from YAML: what ``ros2 topic echo``/``pub`` and
``ros2 service call`` print and accept (rosidl_runtime_py's conventions)."""

from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict
from typing import Any

import numpy as np
import yaml


def message_type(name: str, kind: str = 'msg') -> Any:
    """The class of ``pkg/msg/Type`` (or ``pkg/Type``; ``kind`` ``srv`` for services).

    Raises:
        ValueError: not a type name, or no such type.
    """
    parts = name.split('/')
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != kind:
        raise ValueError(name)
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(name) from None


#: ``ros2 topic echo``'s default ``--truncate-length``: longer strings and arrays end in ``...``.
TRUNCATE_LENGTH = 128


def to_ordered(msg: Any, truncate: int | None = None) -> OrderedDict:
    """The message as nested ordered dicts of its fields, in declaration order; strings and
    arrays longer than ``truncate`` cut there, with ``...``."""
    return OrderedDict((name, _plain(getattr(msg, name), truncate)) for name in msg.get_fields_and_field_types())


def _plain(value: Any, truncate: int | None) -> Any:
    if isinstance(value, bytes):
        value = ''.join(chr(c) for c in value)
    if isinstance(value, str):
        return value[:truncate] + '...' if truncate is not None and len(value) > truncate else value
    if isinstance(value, (bool, float, int)):
        return value
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        kind = tuple if isinstance(value, tuple) else list
        items = [_plain(v, truncate) for v in (value[:truncate] if truncate is not None else value)]
        return kind(items + ['...'] if truncate is not None and len(value) > truncate else items)
    if isinstance(value, np.number):
        return value.item()
    return to_ordered(value, truncate)


class _Dumper(yaml.SafeDumper):
    """YAML of ordered dicts as plain mappings, keys in order."""


_Dumper.add_representer(OrderedDict, lambda d, data: d.represent_mapping('tag:yaml.org,2002:map',
                                                                         data.items(), flow_style=None))


def to_yaml(msg: Any, truncate: int | None = TRUNCATE_LENGTH) -> str:
    """What ``ros2 topic echo`` prints for one message (before its ``---``)."""
    return yaml.dump(to_ordered(msg, truncate), Dumper=_Dumper, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=False, sort_keys=False)


def set_fields(msg: Any, values: Any) -> None:
    """Set ``msg``'s fields from a dict (nested dicts for nested messages).

    Raises:
        TypeError: ``values`` is not a dict where a message is, or a value of the wrong type.
        AttributeError: a field the message does not have.
    """
    if not isinstance(values, dict):
        raise TypeError(f"Value '{values}' is expected to be a dictionary but is a {type(values).__name__}")
    for name, value in values.items():
        if name not in msg.get_fields_and_field_types():
            raise AttributeError(f"'{type(msg).__name__}' object has no attribute '{name}'")
        current = getattr(msg, name)
        if hasattr(current, 'get_fields_and_field_types'):
            sub = type(current)()
            set_fields(sub, value)
            value = sub
        elif isinstance(current, array.array):
            value = array.array(current.typecode, value)
        elif isinstance(current, np.ndarray):
            value = np.array(value, dtype=current.dtype)
        elif isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        setattr(msg, name, value)
