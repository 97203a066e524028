"""The study spec: which laws, which set-point profile, which errors to sweep (no I/O but the file read).

A spec is a YAML file (or a mapping) of this form::

    study: film-tolerance          # name [a-z0-9_-]
    seed: 2026                     # int >= 0: Monte-Carlo draws and load-cell noise
    film: {relative_permittivity: 4.9}   # optional: the film the laws model (film_params_file)
                                   # and the plant's nominal; default deap_model.DEFAULT_PARAMETERS
    laws:                          # one or more (a bare name, `- pid`, is a law with its defaults)
      - controller_type: pid       # a law of deap_control.settings.LAWS
      - controller_type: nonlinear
        label: nonlinear-stiff     # default: controller_type; unique
        params: {nonlinear.kp: 2.0}  # force_controller parameters (names as `ros2 param`)
    profile: {levels_n: [4.3, 4.0, 3.7], dwell_s: 2.5, lead_in_s: 2.0}   # default: PAPER_STAIRCASE
    grid:                          # cartesian product, in the order written
      plant.film_thickness_m: {scale: [0.8, 1.0, 1.2]}    # factors of the nominal
      loop.delay_samples: [1, 2, 4]                         # values
      controller.pid.kp: {geomspace: [0.5, 4.0, 4]}         # also linspace: [a, b, n]
    monte_carlo:
      draws: 100
      vary:
        plant.amplifier_offset_c11_v: {normal: [210.0, 20.0]}
        plant.prestretch_x: {uniform: [0.95, 1.05], relative: true}   # factor of the nominal
        plant.load_cell_noise_rms_v: {lognormal: [9.0e-7, 0.5]}        # median, sigma of log
        loop.delay_samples: {integers: [1, 4]}                         # inclusive

Varied names:

* ``plant.<field>``: a field of :class:`deap_model.Parameters`, the *simulated* film,
  amplifier and load cell. The law's own film model stays the nominal one (the spec's
  ``film``, by default :data:`deap_study.names.NOMINAL_PLANT`, as the controller's
  ``film_params_file``), and
  its amplifier model (Eq. 12) the controller's ``amplifier_gain_c10`` /
  ``amplifier_offset_c11_v``: a plant value off the nominal is model error, which is what a
  study measures.
* ``loop.<field>``: a field of :class:`deap_control.loop_elements.LoopElements`
  (``delay_samples``, ``lowpass_cutoff_hz``, ``driver_slew_v_per_s``, ...), nominal
  :data:`deap_study.names.NOMINAL_LOOP`: the default loop with the HV driver's default clamp and slew, as
  on the bench. The loop's low-pass is the controller's ``measurement_lowpass_hz`` (the
  node's filter) unless ``loop.lowpass_cutoff_hz`` is varied; the two may not both vary.
* ``controller.<parameter>``: a ``force_controller`` parameter (``controller.pid.kp``,
  ``controller.amplifier_offset_c11_v``, ...). A law-prefixed one applies to that law
  only: another law ignores the axis (its grid collapses to the axis's first point).

Grid axes (:mod:`deap_study.grid`): a list of values, ``{values: [...]}``, ``{scale: [...]}`` (factors of the
nominal), ``{linspace: [a, b, n]}`` or ``{geomspace: [a, b, n]}`` (values; with
``relative: true``, factors of the nominal). Distributions (:mod:`deap_study.distributions`):
``normal: [mean, sd]``, ``uniform: [low, high]``, ``lognormal: [median, sigma]`` (sigma of the log),
``integers: [low, high]`` (inclusive), ``choice: [v, ...]``; ``relative: true`` makes the
drawn number a factor of the nominal. Integer-valued names (``loop.delay_samples``,
``plant.layers``, ``plant.adc_bits``) take integers: grid values that are integral
within 1e-9, and ``integers`` or ``choice`` draws.

Validation (every failure is a :class:`SpecError`, :mod:`deap_study.validation`, naming the
source, the key and what is allowed): unknown keys, laws and names; duplicate labels; law parameters of another law;
bad numbers, distributions (a negative sd, low >= high, a non-positive median), draws < 1,
an empty axis or one that repeats a value; a name both on the grid and in the
Monte-Carlo section, or a law's own parameter that an axis also varies; set-point levels
outside a law's ``setpoint_min_n``..``setpoint_max_n`` or a step of 0 N. Each grid value
is checked on reading against the physical range of its field with every other field nominal
(``Parameters``, ``LoopElements``, the parameter's declared range) and each law is built
from its parameters; the combinations of a grid point and a Monte-Carlo draw are checked
when the cases are expanded (:func:`deap_study.cases.expand`).

YAML 1.1 reads ``1e-6`` (no dot) as a string: a string that parses as a finite number is
taken as that number.

This module holds :class:`StudySpec`, :class:`LawSpec`, :func:`load_spec` and the reading
of the spec's top level, film, laws and profile; it re-exports :class:`SpecError`,
:class:`~deap_study.grid.GridAxis`, :class:`~deap_study.distributions.Distribution`,
:class:`~deap_study.distributions.MonteCarlo`, :data:`~deap_study.names.NOMINAL_LOOP` and
:func:`~deap_study.names.film_thickness`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from deap_control import settings
from deap_model import Parameters
from deap_sim.closed_loop import PAPER_STAIRCASE, Staircase

from .distributions import Distribution, MonteCarlo, read_monte_carlo
from .grid import GridAxis, read_grid
from .names import (
    LOWPASS_CONTROLLER_PARAM,
    LOWPASS_LOOP_NAME,
    NOMINAL_LOOP,
    NOMINAL_PLANT,
    PLANT_SPECS,
    controller_defaults,
    controller_specs,
    film_thickness,
    law_of_param,
    nominal_value,
)
from .validation import Reader, SpecError

_TOP_KEYS = ('study', 'seed', 'film', 'laws', 'profile', 'grid', 'monte_carlo')
_LAW_KEYS = ('controller_type', 'label', 'params')
_PROFILE_KEYS = ('levels_n', 'dwell_s', 'lead_in_s')
_STUDY_NAME = re.compile(r'^[a-z0-9_-]+$')
_LABEL = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')


@dataclass(frozen=True)
class LawSpec:
    """One law of a study: its ``controller_type``, its label and its parameter overrides."""

    controller_type: str
    label: str
    params: dict[str, float] = field(default_factory=dict)

    def values(self) -> dict[str, Any]:
        """The ``force_controller`` values of this law: the defaults, its overrides, its type."""
        return {**controller_defaults(), **self.params, 'controller_type': self.controller_type}


@dataclass(frozen=True)
class StudySpec:
    """A validated study (module docstring). Build with :meth:`from_mapping` or :func:`load_spec`.

    ``source`` (where it was read from) is for messages only: it takes no part in equality
    or in :meth:`digest`.
    """

    study: str
    seed: int
    laws: tuple[LawSpec, ...]
    profile: Staircase = PAPER_STAIRCASE
    grid: tuple[GridAxis, ...] = ()
    monte_carlo: MonteCarlo | None = None
    film: dict[str, float | int] = field(default_factory=dict)
    source: str = field(default='<spec>', compare=False)

    @functools.cached_property
    def nominal_plant(self) -> Parameters:
        """The laws' film model and the plant every ``plant.*`` value departs from: the default
        parameters with the spec's ``film``."""
        return NOMINAL_PLANT.replace(**self.film) if self.film else NOMINAL_PLANT

    def nominal_value(self, name: str) -> float | int:
        """The nominal value of varied ``name`` in this study (:func:`nominal_value` with its film)."""
        return nominal_value(name, self.nominal_plant)

    # ------------------------------------------------------------ views
    @property
    def draws(self) -> int:
        """Monte-Carlo draws per law and grid point (1 without a Monte-Carlo section)."""
        return self.monte_carlo.draws if self.monte_carlo is not None else 1

    @property
    def vary(self) -> tuple[Distribution, ...]:
        return self.monte_carlo.vary if self.monte_carlo is not None else ()

    @property
    def varied_names(self) -> tuple[str, ...]:
        """Every varied name: the grid's axes, then the Monte-Carlo names, in the order written."""
        return tuple(a.name for a in self.grid) + tuple(d.name for d in self.vary)

    def law(self, label: str) -> LawSpec:
        """The law of ``label``; KeyError if the spec has none."""
        for law in self.laws:
            if law.label == label:
                return law
        raise KeyError(f'no law labelled {label!r} in study {self.study!r}')

    # ------------------------------------------------------------ forms
    def to_mapping(self) -> dict[str, Any]:
        """The spec as plain data (the YAML form; :meth:`from_mapping` of it gives an equal spec)."""
        out: dict[str, Any] = {'study': self.study, 'seed': self.seed}
        if self.film:
            out['film'] = dict(self.film)
        out.update({
            'laws': [{'controller_type': law.controller_type, 'label': law.label,
                      'params': {k: law.params[k] for k in sorted(law.params)}} for law in self.laws],
            'profile': {'levels_n': list(self.profile.levels_n), 'dwell_s': self.profile.dwell_s,
                        'lead_in_s': self.profile.lead_in_s},
        })
        if self.grid:
            out['grid'] = {a.name: a.to_mapping() for a in self.grid}
        if self.monte_carlo is not None:
            out['monte_carlo'] = self.monte_carlo.to_mapping()
        return out

    def to_yaml(self) -> str:
        """:meth:`to_mapping` as YAML, keys in their order (the canonical ``spec.yaml``)."""
        import yaml
        return yaml.safe_dump(self.to_mapping(), sort_keys=False, default_flow_style=None)

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical JSON of :meth:`to_mapping`.

        Keys stay in :meth:`to_mapping`'s order (the order of the grid's axes and of the
        Monte-Carlo names decides the cases), compact separators, no NaN.
        """
        text = json.dumps(self.to_mapping(), separators=(',', ':'), ensure_ascii=True, allow_nan=False)
        return hashlib.sha256(text.encode('utf-8')).hexdigest()

    @classmethod
    def from_mapping(cls, m: Any, source: str = '<spec>') -> StudySpec:
        """Validate ``m`` (module docstring) into a spec; SpecError naming ``source`` and the key."""
        return _Reader(source).spec(m)


def load_spec(path: str | Path) -> StudySpec:
    """Read and validate the YAML spec at ``path``; SpecError (naming the file) if it cannot run."""
    import yaml
    source = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise SpecError(source, '', f'cannot read the spec: {exc.strerror or exc}') from None
    try:
        m = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        at = f' at line {where.line + 1}, column {where.column + 1}' if where is not None else ''
        raise SpecError(source, '', f'not valid YAML{at}: {getattr(exc, "problem", None) or exc}') from None
    return StudySpec.from_mapping(m, source=source)


# ---------------------------------------------------------------------- validation
class _Reader(Reader):
    """Validates a mapping into a :class:`StudySpec`, every error a :class:`SpecError` of ``source``
    (the grid read by :mod:`deap_study.grid`, the Monte-Carlo section by :mod:`deap_study.distributions`)."""

    def __init__(self, source: str) -> None:
        super().__init__(source)
        self.film_values: dict[str, float | int] = {}

    # ------------------------------------------------------------ parts
    def spec(self, m: Any) -> StudySpec:
        m = self.mapping(m, '', _TOP_KEYS)
        for required in ('study', 'laws'):
            if required not in m:
                raise self.error(required, 'missing (required)')
        study = m['study']
        if not isinstance(study, str) or not _STUDY_NAME.match(study):
            raise self.error('study', f'must be a name of [a-z0-9_-], got {study!r}')
        seed = self.integer(m.get('seed', 0), 'seed', 0)
        self.read_film(m.get('film') or {})
        laws = self.laws(m['laws'])
        profile = self.profile(m['profile']) if m.get('profile') is not None else PAPER_STAIRCASE
        self.check_levels(profile, laws)
        grid = read_grid(self, m.get('grid') or {}, _types(laws))
        mc = read_monte_carlo(self, m['monte_carlo'], _types(laws)) if m.get('monte_carlo') is not None else None
        spec = StudySpec(study=study, seed=seed, laws=laws, profile=profile, grid=grid, monte_carlo=mc,
                         film=self.film_values, source=self.source)
        self.check_overlaps(spec)
        return spec

    def read_film(self, value: Any) -> None:
        value = self.mapping(value, 'film')
        out: dict[str, float | int] = {}
        for name, v in value.items():
            key = f'film.{name}'
            self.known(name, list(PLANT_SPECS), key, 'plant parameter', 'a field of deap_model.Parameters')
            number = self.number(v, key)
            out[name] = int(number) if PLANT_SPECS[name].type == 'int' and float(number).is_integer() \
                else number
        try:
            self.film = NOMINAL_PLANT.replace(**out)
        except ValueError as exc:
            raise self.error('film', str(exc)) from None
        self.film_values = out

    def laws(self, value: Any) -> tuple[LawSpec, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            raise self.error('laws', 'must be a non-empty list of laws ({controller_type: ..., label: ..., '
                                     'params: {...}})')
        out: list[LawSpec] = []
        for i, entry in enumerate(value):
            key = f'laws[{i}]'
            if isinstance(entry, str):
                entry = {'controller_type': entry}
            entry = self.mapping(entry, key, _LAW_KEYS)
            law = entry.get('controller_type')
            if law is None:
                raise self.error(f'{key}.controller_type', 'missing (required)')
            reason = settings.LAWS.why_not(law) if isinstance(law, str) else f'{law!r} is not a law name'
            if reason is not None:
                raise self.error(f'{key}.controller_type', reason)
            label = entry.get('label', law)
            if not isinstance(label, str) or not _LABEL.match(label):
                raise self.error(f'{key}.label', f'must be a name of [A-Za-z0-9_.-], got {label!r}')
            if any(other.label == label for other in out):
                raise self.error(f'{key}.label', f'{label!r} is used by another law (labels must be unique)')
            params = self.law_params(entry.get('params') or {}, law, f'{key}.params')
            spec = LawSpec(controller_type=law, label=label, params=params)
            try:
                settings.build_law(spec.values(), self.film, film_thickness(self.film))
            except ValueError as exc:
                raise self.error(f'{key}.params', f'the law does not build: {exc}') from None
            out.append(spec)
        return tuple(out)

    def law_params(self, value: Any, law: str, key: str) -> dict[str, float]:
        value = self.mapping(value, key)
        specs = controller_specs()
        out: dict[str, float] = {}
        for name, v in value.items():
            k = f'{key}.{name}'
            self.known(name, list(specs), k, 'force_controller parameter',
                       'see `ros2 param list /force_controller`')
            owner = law_of_param(name)
            if owner is not None and owner != law:
                raise self.error(k, f'a parameter of law {owner!r}, not of {law!r} (its own are {law}.*)')
            try:
                out[name] = specs[name].check(self.number(v, k))
            except ValueError as exc:
                raise self.error(k, str(exc)) from None
        return out

    def profile(self, value: Any) -> Staircase:
        value = self.mapping(value, 'profile', _PROFILE_KEYS)
        for required in _PROFILE_KEYS:
            if required not in value:
                raise self.error(f'profile.{required}', 'missing (required)')
        levels = self.numbers(value['levels_n'], 'profile.levels_n')
        try:
            dwell_s = float(self.number(value['dwell_s'], 'profile.dwell_s'))
            lead_in_s = float(self.number(value['lead_in_s'], 'profile.lead_in_s'))
            profile = Staircase(tuple(float(f) for f in levels), dwell_s, lead_in_s)
        except ValueError as exc:
            raise self.error('profile', str(exc)) from None
        return profile

    def check_levels(self, profile: Staircase, laws: Sequence[LawSpec]) -> None:
        levels = profile.levels_n
        if len(levels) < 2:
            raise self.error('profile.levels_n', 'needs at least two levels (a step)')
        for i in range(1, len(levels)):
            if levels[i] == levels[i - 1]:
                raise self.error(f'profile.levels_n[{i}]', f'{levels[i]:g} N repeats the level before it '
                                                           '(a step of 0 N)')
        for j, law in enumerate(laws):
            values = law.values()
            lo, hi = values['setpoint_min_n'], values['setpoint_max_n']
            for i, level in enumerate(levels):
                if not lo <= level <= hi:
                    raise self.error(f'profile.levels_n[{i}]', f'{level:g} N is outside the set-point range '
                                     f'{lo:g}-{hi:g} N of laws[{j}] ({law.label}: setpoint_min_n, setpoint_max_n)')

    def check_overlaps(self, spec: StudySpec) -> None:
        grid_names = [a.name for a in spec.grid]
        for d in spec.vary:
            if d.name in grid_names:
                raise self.error(f'monte_carlo.vary.{d.name}', 'is also a grid axis (vary a name in one place)')
        names = spec.varied_names
        if LOWPASS_LOOP_NAME in names and f'controller.{LOWPASS_CONTROLLER_PARAM}' in names:
            raise self.error(LOWPASS_LOOP_NAME, f'and controller.{LOWPASS_CONTROLLER_PARAM} are the same filter '
                                                '(the node\'s low-pass): vary one of them')
        for i, law in enumerate(spec.laws):
            for param in law.params:
                if f'controller.{param}' in names:
                    raise self.error(f'laws[{i}].params.{param}', f'is also varied as controller.{param} '
                                                                  '(set it in one place)')
                if param == LOWPASS_CONTROLLER_PARAM and LOWPASS_LOOP_NAME in names:
                    raise self.error(f'laws[{i}].params.{param}', f'is the filter that {LOWPASS_LOOP_NAME} varies '
                                                                  '(set it in one place)')


def _types(laws: Sequence[LawSpec]) -> tuple[str, ...]:
    return tuple(law.controller_type for law in laws)


__all__ = [
    'NOMINAL_LOOP', 'Distribution', 'GridAxis', 'LawSpec', 'MonteCarlo', 'SpecError', 'StudySpec',
    'film_thickness', 'load_spec',
]
