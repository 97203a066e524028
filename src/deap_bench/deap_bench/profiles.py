"""Experiment profiles: what the experiment node plays, defined in YAML (no rclpy).

A profile is a function of time from the start of the experiment, in one of two
kinds:

* **set point** profiles (``/force_setpoint``, std_msgs/Float64, N) for the closed
  loop of the paper's Sec. 5.3 (Figs. 8-11):

  - ``staircase``: ``levels_n[0]`` held for ``lead_in_s`` (the film starts at
    0 V), then each further level for ``dwell_s``;
  - ``step``: ``from_n`` for ``step_at_s``, then ``to_n`` for ``hold_s``;
  - ``ramp``: ``from_n`` for ``hold_before_s``, linearly to ``to_n`` over
    ``duration_s``, then ``to_n`` for ``hold_after_s``;

* **voltage** profiles (``/hv_amplifier/command``, V_sig at the amplifier input,
  0-10 V) for the open loop of Sec. 5.2 (Fig. 7):

  - ``voltage_ramp``: V_sig linearly from ``v_sig_from_v`` to ``v_sig_to_v``
    over ``duration_s``, then held for ``hold_after_s``; with
    ``stop_on_breakdown`` (default) the experiment ends at the film's
    dielectric breakdown. The amplifier turns V_sig into
    ``V_kv = C10 V_sig + C11`` (Eq. 12; 1071 V/V and 210 V by default), so the
    paper's breakdown near 7.5 kV is at V_sig ~ 6.8 V.

A profile file is a flat YAML mapping: ``type`` (one of the above), the type's
fields (units in their names), and optionally ``name`` (default: the file's stem, else the type)
and ``description``. Unknown keys, missing fields and bad values raise
:class:`ProfileError` (a ``ValueError``) naming the file and the key.
:meth:`Profile.to_yaml` writes a profile back in the same form, so what the
experiment node publishes on ``/experiment/profile`` loads again with
:func:`profile_from_yaml`.

The built-in profiles are the files of ``config/experiments/`` (installed to
``share/deap_bench/config/experiments``): :func:`builtin_profile_names`,
:func:`load_builtin_profile`.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from deap_common.checks import require_finite, require_non_negative, require_positive

#: Set-point profiles drive the closed loop on this topic [N].
SETPOINT = 'setpoint'
#: Voltage profiles drive the amplifier input directly (open loop) [V].
VOLTAGE = 'voltage'

TOPICS = {SETPOINT: '/force_setpoint', VOLTAGE: '/hv_amplifier/command'}
UNITS = {SETPOINT: 'N', VOLTAGE: 'V'}

#: Range of the amplifier input V_sig [V] (docs/architecture.md, "Topics").
V_SIG_MAX_V = 10.0
#: A set point above this is almost surely a unit slip (mN for N): the bench's
#: load cell is rated for 22 N.
SETPOINT_MAX_N = 50.0


class ProfileError(ValueError):
    """A profile definition that cannot be played; the message names the source and key."""


@dataclass(frozen=True)
class Segment:
    """``start`` at ``t_start_s`` moving linearly to ``end`` over ``duration_s`` (a hold if equal)."""

    t_start_s: float
    duration_s: float
    start: float
    end: float

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s

    def value_at(self, t_s: float) -> float:
        if self.start == self.end or self.duration_s <= 0.0:
            return self.end
        fraction = min(max((t_s - self.t_start_s) / self.duration_s, 0.0), 1.0)
        return self.start + (self.end - self.start) * fraction


@dataclass(frozen=True)
class Profile:
    """A validated profile: its definition and the segments it plays.

    ``fields`` holds the type's fields exactly as in the YAML file (validated,
    defaults filled in); ``segments`` cover ``[0, duration_s]`` without gaps.
    """

    name: str
    type: str
    fields: Mapping[str, Any]
    segments: tuple[Segment, ...]
    description: str = ''

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ValueError(f'type must be one of {", ".join(_TYPES)}, got {self.type!r}')
        if not self.segments:
            raise ValueError('segments must not be empty')
        object.__setattr__(self, '_starts', [s.t_start_s for s in self.segments])

    @property
    def kind(self) -> str:
        """:data:`SETPOINT` or :data:`VOLTAGE`."""
        return _TYPES[self.type].kind

    @property
    def topic(self) -> str:
        """The topic the experiment node publishes this profile on."""
        return TOPICS[self.kind]

    @property
    def unit(self) -> str:
        return UNITS[self.kind]

    @property
    def duration_s(self) -> float:
        """Length of the whole profile [s]."""
        return self.segments[-1].t_end_s

    @property
    def stop_on_breakdown(self) -> bool:
        """End the experiment at the film's breakdown (voltage profiles)."""
        return bool(self.fields.get('stop_on_breakdown', False))

    @property
    def change_times_s(self) -> tuple[float, ...]:
        """Times where the value jumps (the steps of a staircase or a step) [s]."""
        times = []
        for before, after in zip(self.segments, self.segments[1:]):
            if after.start != before.end:
                times.append(after.t_start_s)
        return tuple(times)

    @property
    def levels(self) -> tuple[float, ...]:
        """The held values, in order (a staircase's levels; a ramp's two ends)."""
        values = [s.end for s in self.segments if s.start == s.end]
        return tuple(values)

    def value_at(self, t_s: float) -> float:
        """The value to publish at ``t_s`` seconds into the profile (N or V).

        Before 0 it is the first value, after :attr:`duration_s` the last.
        """
        if not math.isfinite(t_s):
            raise ValueError(f't_s must be finite, got {t_s!r}')
        k = bisect.bisect_right(self._starts, t_s) - 1
        return self.segments[max(k, 0)].value_at(t_s)

    def scaled(self, time_scale: float) -> Profile:
        """The same profile with every duration multiplied by ``time_scale`` (> 0)."""
        if not (isinstance(time_scale, (int, float)) and math.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f'time_scale must be a finite number > 0, got {time_scale!r}')
        if time_scale == 1:
            return self
        spec = _TYPES[self.type]
        fields = {k: (v * time_scale if k in spec.durations else v) for k, v in self.fields.items()}
        return profile_from_mapping({'name': self.name, 'description': self.description,
                                     'type': self.type, **fields}, source=f'{self.name} (scaled)')

    def to_mapping(self) -> dict[str, Any]:
        """The profile as a mapping :func:`profile_from_mapping` accepts."""
        out: dict[str, Any] = {'name': self.name, 'type': self.type}
        if self.description:
            out['description'] = self.description
        for key, value in self.fields.items():
            out[key] = list(value) if isinstance(value, tuple) else value
        return out

    def to_yaml(self) -> str:
        """The profile as YAML text (what ``/experiment/profile`` carries)."""
        return yaml.safe_dump(self.to_mapping(), sort_keys=False, default_flow_style=None)

    def summary(self) -> str:
        """One line for logs: name, type, duration, values."""
        values = ', '.join(f'{v:g}' for v in self.levels) if self.type == 'staircase' else \
            f'{self.segments[0].start:g} -> {self.segments[-1].end:g}'
        return (f'{self.name} ({self.type}, {self.duration_s:g} s, {values} {self.unit} '
                f'on {self.topic})')


# ---------------------------------------------------------------------- types
_Check = Callable[[str, Any], Any]


@dataclass(frozen=True)
class _Field:
    check: _Check
    default: Any = None  # None: required; ...: derived from other fields

    @property
    def required(self) -> bool:
        return self.default is None


@dataclass(frozen=True)
class _Type:
    kind: str
    fields: Mapping[str, _Field]
    durations: frozenset[str]
    build: Callable[[Mapping[str, Any]], list[Segment]]


def _positive(key: str, value: Any) -> float:
    return require_positive(key, value, unit='s')


def _non_negative(key: str, value: Any) -> float:
    return require_non_negative(key, value, unit='s')


def _force(key: str, value: Any) -> float:
    value = require_finite(key, value)
    if not 0.0 <= value <= SETPOINT_MAX_N:
        raise ValueError(f'{key} = {value!r} N is outside 0-{SETPOINT_MAX_N:g} N '
                         '(set points are in newtons: 4.3 means 4300 mN)')
    return value


def _v_sig(key: str, value: Any) -> float:
    value = require_finite(key, value)
    if not 0.0 <= value <= V_SIG_MAX_V:
        raise ValueError(f'{key} = {value!r} V is outside the amplifier input range '
                         f'0-{V_SIG_MAX_V:g} V (V_sig, not kV: V_kv = C10 V_sig + C11, Eq. 12)')
    return value


def _bool(key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f'{key} must be true or false, got {value!r}')
    return value


def _levels(key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f'{key} must be a non-empty list of set points [N], got {value!r}')
    return tuple(_force(f'{key}[{i}]', v) for i, v in enumerate(value))


def _build_staircase(f: Mapping[str, Any]) -> list[Segment]:
    levels = f['levels_n']
    segments = [Segment(0.0, f['lead_in_s'], levels[0], levels[0])]
    for level in levels[1:]:
        segments.append(Segment(segments[-1].t_end_s, f['dwell_s'], level, level))
    return segments


def _build_step(f: Mapping[str, Any]) -> list[Segment]:
    return [Segment(0.0, f['step_at_s'], f['from_n'], f['from_n']),
            Segment(f['step_at_s'], f['hold_s'], f['to_n'], f['to_n'])]


def _build_ramp(f: Mapping[str, Any], start_key: str, end_key: str) -> list[Segment]:
    start, end = f[start_key], f[end_key]
    segments = []
    t = 0.0
    if f.get('hold_before_s', 0.0) > 0.0:
        segments.append(Segment(0.0, f['hold_before_s'], start, start))
        t = f['hold_before_s']
    segments.append(Segment(t, f['duration_s'], start, end))
    if f['hold_after_s'] > 0.0:
        segments.append(Segment(segments[-1].t_end_s, f['hold_after_s'], end, end))
    return segments


_TYPES: dict[str, _Type] = {
    'staircase': _Type(SETPOINT, {
        'levels_n': _Field(_levels),
        'dwell_s': _Field(_positive),
        'lead_in_s': _Field(_positive, default=...),  # default: dwell_s
    }, frozenset({'dwell_s', 'lead_in_s'}), _build_staircase),
    'step': _Type(SETPOINT, {
        'from_n': _Field(_force),
        'to_n': _Field(_force),
        'step_at_s': _Field(_positive),
        'hold_s': _Field(_positive),
    }, frozenset({'step_at_s', 'hold_s'}), _build_step),
    'ramp': _Type(SETPOINT, {
        'from_n': _Field(_force),
        'to_n': _Field(_force),
        'duration_s': _Field(_positive),
        'hold_before_s': _Field(_non_negative, default=0.0),
        'hold_after_s': _Field(_non_negative, default=0.0),
    }, frozenset({'duration_s', 'hold_before_s', 'hold_after_s'}),
        lambda f: _build_ramp(f, 'from_n', 'to_n')),
    'voltage_ramp': _Type(VOLTAGE, {
        'v_sig_from_v': _Field(_v_sig, default=0.0),
        'v_sig_to_v': _Field(_v_sig),
        'duration_s': _Field(_positive),
        'hold_after_s': _Field(_non_negative, default=0.0),
        'stop_on_breakdown': _Field(_bool, default=True),
    }, frozenset({'duration_s', 'hold_after_s'}),
        lambda f: _build_ramp(f, 'v_sig_from_v', 'v_sig_to_v')),
}

#: The profile types and the fields each takes.
PROFILE_TYPES: Mapping[str, tuple[str, ...]] = {name: tuple(t.fields) for name, t in _TYPES.items()}
_COMMON_KEYS = ('name', 'type', 'description')


def profile_from_mapping(data: Any, *, source: str = '<mapping>', default_name: str = '') -> Profile:
    """Validate a profile definition (module docstring) and build the :class:`Profile`.

    Raises:
        ProfileError: not a mapping, unknown or missing ``type``, unknown keys,
            missing fields, bad values; the message names ``source`` and the key.
    """
    def fail(message: str) -> ProfileError:
        return ProfileError(f'profile {source}: {message}')

    if not isinstance(data, Mapping):
        raise fail(f'must be a mapping of keys to values, got {type(data).__name__}')
    kind = data.get('type')
    if kind is None:
        raise fail(f'missing key "type" (one of: {", ".join(_TYPES)})')
    if kind not in _TYPES:
        raise fail(f'unknown type {kind!r} (one of: {", ".join(_TYPES)})')
    spec = _TYPES[kind]
    unknown = [str(k) for k in data if k not in _COMMON_KEYS and k not in spec.fields]
    if unknown:
        raise fail(f'unknown key(s) {", ".join(sorted(unknown))} for type {kind} '
                   f'(its keys: {", ".join(spec.fields)}; and {", ".join(_COMMON_KEYS)})')
    name = data.get('name', default_name or kind)
    if not isinstance(name, str) or not name.strip():
        raise fail(f'name must be a non-empty string, got {name!r}')
    description = data.get('description', '')
    if not isinstance(description, str):
        raise fail(f'description must be a string, got {description!r}')
    fields: dict[str, Any] = {}
    for key, field in spec.fields.items():
        if key in data:
            try:
                fields[key] = field.check(key, data[key])
            except ValueError as exc:
                raise fail(str(exc)) from None
        elif field.required:
            raise fail(f'missing key "{key}" for type {kind} (its keys: {", ".join(spec.fields)})')
        elif field.default is not ...:
            fields[key] = field.default
    if kind == 'staircase' and 'lead_in_s' not in fields:
        fields['lead_in_s'] = fields['dwell_s']
    return Profile(name=name.strip(), type=kind, fields=fields,
                   segments=tuple(spec.build(fields)), description=description.strip())


def profile_from_yaml(text: str, *, source: str = '<text>', default_name: str = '') -> Profile:
    """Parse and validate YAML text (see :func:`profile_from_mapping`)."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ProfileError(f'profile {source}: not valid YAML: {exc}') from None
    return profile_from_mapping(data, source=source, default_name=default_name)


def load_profile(path: str | Path) -> Profile:
    """Load a profile file; its name defaults to the file's stem.

    Raises:
        ProfileError: the file does not exist, cannot be read or is not a valid profile.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ProfileError(f'profile {path}: cannot read it: {exc.strerror or exc}') from None
    return profile_from_yaml(text, source=str(path), default_name=path.stem)


# ------------------------------------------------------------------- built-ins
def builtin_profiles_dir() -> Path:
    """Folder of the built-in profiles: the installed share folder, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            share = Path(get_package_share_directory('deap_bench')) / 'config' / 'experiments'
            if share.is_dir():
                return share
        except PackageNotFoundError:
            pass
    except ImportError:  # pure use without ROS
        pass
    return Path(__file__).resolve().parents[1] / 'config' / 'experiments'


def builtin_profile_names(directory: str | Path | None = None) -> list[str]:
    """Names of the built-in profiles (the ``*.yaml`` stems), sorted."""
    folder = Path(directory) if directory is not None else builtin_profiles_dir()
    return sorted(p.stem for p in folder.glob('*.yaml')) if folder.is_dir() else []


def load_builtin_profile(name: str, directory: str | Path | None = None) -> Profile:
    """Load the built-in profile ``name`` (``config/experiments/<name>.yaml``).

    Raises:
        ProfileError: no such profile (the message lists the ones there are).
    """
    folder = Path(directory) if directory is not None else builtin_profiles_dir()
    if not name or os.sep in name or name.startswith('.'):
        raise ProfileError(f'profile name must be a plain name, got {name!r}')
    path = folder / f'{name}.yaml'
    if not path.is_file():
        names = builtin_profile_names(folder)
        raise ProfileError(f'no built-in profile {name!r} in {folder} '
                           f'(there are: {", ".join(names) or "none"})')
    return load_profile(path)


__all__ = ['PROFILE_TYPES', 'Profile', 'ProfileError', 'SETPOINT', 'Segment', 'TOPICS', 'VOLTAGE',
           'builtin_profile_names', 'builtin_profiles_dir', 'load_builtin_profile', 'load_profile',
           'profile_from_mapping', 'profile_from_yaml']
