"""The varied names of a study and the nominal they depart from (no I/O).

A varied name is ``plant.<field>`` (a field of :class:`deap_model.Parameters`),
``loop.<field>`` (a field of :class:`deap_control.loop_elements.LoopElements`) or
``controller.<parameter>`` (a ``force_controller`` parameter); :mod:`deap_study.spec`
says what each means in a study. This module holds:

* the nominal plant (:data:`NOMINAL_PLANT`) and loop (:data:`NOMINAL_LOOP`);
* the names: :func:`split_name`, :func:`nominal_value`, :func:`law_of_param`,
  :func:`applies_to`, :func:`check_value` and :data:`INTEGER_NAMES`;
* the ``force_controller`` parameters (:func:`controller_specs`, :func:`controller_defaults`)
  and the thickness table of the laws' film model (:func:`film_thickness`).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from deap_control import settings
from deap_control.laws.film_model import ThicknessTable, thickness_table
from deap_control.loop_elements import LoopElements
from deap_model import DEFAULT_PARAMETERS, Parameters
from deap_model.parameters import parameter_specs

KINDS = ('plant', 'loop', 'controller')
"""The prefixes of a varied name."""

NOMINAL_PLANT: Parameters = DEFAULT_PARAMETERS
"""The nominal plant and the laws' film model of a spec without ``film`` (the default parameters)."""

NOMINAL_LOOP: LoopElements = LoopElements.with_driver_defaults()
"""The loop every ``loop.*`` value departs from: the default loop with the HV driver's
default clamp (v_kv_max_v 7450 V through Eq. 12: V_sig 6.76 V) and slew (20 V/s)."""

LOWPASS_LOOP_NAME = 'loop.lowpass_cutoff_hz'
LOWPASS_CONTROLLER_PARAM = 'measurement_lowpass_hz'

#: Controller parameters that change nothing offline (the node's set-point checks and
#: sensor watchdog): refused as varied names.
NO_EFFECT_OFFLINE = frozenset({'setpoint_min_n', 'setpoint_max_n', 'breakdown_margin', 'sensor_timeout_s'})

_INTEGRAL_TOLERANCE = 1e-9


@functools.lru_cache(maxsize=1)
def controller_specs() -> dict[str, Any]:
    """Every ``force_controller`` parameter but ``controller_type``, by name (``ParamSpec``)."""
    return {s.name: s for s in settings.controller_params(settings.LAWS) if s.name != 'controller_type'}


PLANT_SPECS = {s.name: s for s in parameter_specs()}
"""The fields of :class:`deap_model.Parameters`, by name (``ParamSpec``)."""

_LOOP_FIELDS = {f.name: f for f in dataclasses.fields(LoopElements)}
INTEGER_NAMES = frozenset(
    [f'plant.{s.name}' for s in PLANT_SPECS.values() if s.type == 'int']
    + [f'loop.{f.name}' for f in _LOOP_FIELDS.values() if f.type in ('int', int)])
"""The varied names whose values are integers."""


def split_name(name: str) -> tuple[str, str]:
    """``'plant.film_thickness_m'`` -> ``('plant', 'film_thickness_m')``; ValueError if not a known name."""
    kind, _, rest = name.partition('.')
    if kind not in KINDS or not rest:
        raise ValueError(f'a varied name starts with one of {", ".join(k + "." for k in KINDS)}')
    known = _known_fields(kind)
    if rest not in known:
        close = difflib.get_close_matches(rest, list(known), n=3)
        hint = f'did you mean {", ".join(kind + "." + c for c in close)}?' if close else \
            f'known: {", ".join(kind + "." + k for k in known)}'
        raise ValueError(f'no {kind} parameter {rest!r} ({hint})')
    return kind, rest


def _known_fields(kind: str) -> Mapping[str, Any]:
    if kind == 'plant':
        return PLANT_SPECS
    if kind == 'loop':
        return _LOOP_FIELDS
    return controller_specs()


def nominal_value(name: str, film: Parameters = NOMINAL_PLANT) -> float | int:
    """The nominal value of a varied name: its field of ``film`` (plant), of :data:`NOMINAL_LOOP`
    (loop), or the parameter's default (controller)."""
    kind, key = split_name(name)
    if kind == 'plant':
        return getattr(film, key)
    if kind == 'loop':
        return getattr(NOMINAL_LOOP, key)
    return controller_specs()[key].default


def law_of_param(param: str) -> str | None:
    """The law a controller parameter belongs to (``'pid'`` for ``pid.kp``), None for the node's own."""
    prefix, dot, _ = param.partition('.')
    return prefix if dot and prefix in settings.LAWS.names else None


def applies_to(name: str, controller_type: str) -> bool:
    """Whether law ``controller_type`` uses varied ``name`` (every law uses plant, loop and node names)."""
    kind, key = split_name(name)
    if kind != 'controller':
        return True
    owner = law_of_param(key)
    return owner is None or owner == controller_type


def check_value(name: str, value: float | int, film: Parameters = NOMINAL_PLANT) -> float | int:
    """``value`` of ``name`` as applied (an int for an integer name), checked against the physical range
    of its field with every other field nominal (``film`` for the plant); ValueError saying what is allowed."""
    kind, key = split_name(name)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ValueError(f'{value!r} is not a finite number')
    if name in INTEGER_NAMES:
        if abs(value - round(value)) > _INTEGRAL_TOLERANCE:
            raise ValueError(f'{value!r} is not an integer ({name} takes integers)')
        value = int(round(value))
    else:
        value = float(value)
    if kind == 'plant':
        film.replace(**{key: value})
    elif kind == 'loop':
        dataclasses.replace(NOMINAL_LOOP, **{key: value})
    else:
        value = controller_specs()[key].check(value)
    return value


# ---------------------------------------------------------------------- the law's film model
@functools.lru_cache(maxsize=8)
def film_thickness(film: Parameters = NOMINAL_PLANT) -> ThicknessTable:
    """The thickness table of the laws' film model ``film`` (built once per process and film)."""
    return thickness_table(film)


def controller_defaults() -> dict[str, Any]:
    """Every ``force_controller`` parameter with its default, ``controller_type`` included (a new dict)."""
    return dict(_controller_defaults())


@functools.lru_cache(maxsize=1)
def _controller_defaults() -> dict[str, Any]:
    return {s.name: s.default for s in settings.controller_params(settings.LAWS)}


__all__ = [
    'INTEGER_NAMES', 'KINDS', 'LOWPASS_CONTROLLER_PARAM', 'LOWPASS_LOOP_NAME', 'NOMINAL_LOOP', 'NOMINAL_PLANT',
    'NO_EFFECT_OFFLINE', 'PLANT_SPECS', 'applies_to', 'check_value', 'controller_defaults', 'controller_specs',
    'film_thickness', 'law_of_param', 'nominal_value', 'split_name',
]
