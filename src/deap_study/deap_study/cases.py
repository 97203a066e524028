"""The cases of a study: every law at every grid point and Monte-Carlo draw, in a fixed order.

:func:`expand` lists them law by law (in the spec's order), then grid point by grid point
(the cartesian product of the axes in the order written, the first axis slowest), then
draw by draw; ``case_id`` counts them from 0. A case carries every value it applies, so
that it runs alike on any worker, in any order:

* ``grid_index`` is the point's index in the spec's full grid. A law that ignores an axis
  (a gain of another law) runs only the points at that axis's first value: its cases skip
  the other indices, and a given ``grid_index`` is the same plant, loop and shared
  controller point for every law.
* Monte-Carlo draw ``k`` takes its values from
  ``numpy.random.default_rng(numpy.random.SeedSequence([spec.seed, k]))``, one variate per
  varied name in the order written: the same values for every law and grid point (common
  random numbers), whichever laws use them. The load-cell noise seed of draw ``k``
  (:func:`noise_seed`) comes from the same ``(spec.seed, k)`` on a stream of its own.
  Without a Monte-Carlo section there is one draw, 0, with the nominal values.

The values of a case are checked together when it is listed: the plant's
:class:`deap_model.Parameters` (its cross-field rules too), the loop's
:class:`~deap_control.loop_elements.LoopElements`, and the law built from its values; a
combination that cannot run is a :class:`~deap_study.validation.SpecError` naming the grid point
and draw.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from deap_control import settings
from deap_control.laws.base import ControlLaw
from deap_control.loop_elements import LoopElements, driver_limits
from deap_model import Parameters

from .names import (
    LOWPASS_CONTROLLER_PARAM,
    NOMINAL_LOOP,
    applies_to,
    controller_specs,
    film_thickness,
    split_name,
)
from .spec import StudySpec
from .validation import SpecError

NOISE_STREAM = 1
"""The spawn key of the load-cell noise's seed sequence (the Monte-Carlo values use the root)."""


@dataclass(frozen=True)
class Case:
    """One run of a study: a law at a grid point and a draw, with every value it applies.

    Attributes:
        case_id: its place in :func:`expand`'s order, from 0.
        law: the law's label.
        controller_type: the law (``pid``, ``nonlinear``, ...).
        grid_index: the grid point's index in the spec's full grid (module docstring).
        draw: the Monte-Carlo draw, from 0.
        seed: the load-cell noise seed (:func:`noise_seed` of the spec's seed and ``draw``).
        plant: the varied ``Parameters`` fields and their values (names without ``plant.``).
        loop: the varied ``LoopElements`` fields (names without ``loop.``).
        controller: the varied ``force_controller`` parameters this law uses (names
            without ``controller.``, e.g. ``pid.kp``).
    """

    case_id: int
    law: str
    controller_type: str
    grid_index: int
    draw: int
    seed: int
    plant: dict[str, float]
    loop: dict[str, float]
    controller: dict[str, float]

    def values(self) -> dict[str, float | int]:
        """The applied values by full varied name (``plant.film_thickness_m``, ...)."""
        return {**{f'plant.{k}': v for k, v in self.plant.items()},
                **{f'loop.{k}': v for k, v in self.loop.items()},
                **{f'controller.{k}': v for k, v in self.controller.items()}}


def noise_seed(spec_seed: int, draw: int) -> int:
    """The load-cell noise seed of draw ``draw``: from ``(spec_seed, draw)`` on the noise stream."""
    sequence = np.random.SeedSequence([spec_seed, draw], spawn_key=(NOISE_STREAM,))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def draw_values(spec: StudySpec, draw: int) -> dict[str, float | int]:
    """The Monte-Carlo values of draw ``draw``, by varied name (empty without a Monte-Carlo section)."""
    if not spec.vary:
        return {}
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, draw]))
    return {d.name: d.draw(rng, spec.nominal_value(d.name)) for d in spec.vary}


# ---------------------------------------------------------------------- what a case applies
def case_plant(case: Case, spec: StudySpec) -> Parameters:
    """The simulated plant of ``case``: the study's nominal one with the case's ``plant`` values."""
    return spec.nominal_plant.replace(**case.plant) if case.plant else spec.nominal_plant


def case_values(case: Case, spec: StudySpec) -> dict[str, Any]:
    """The ``force_controller`` values of ``case``: the law's (defaults and overrides), then its own."""
    return {**spec.law(case.law).values(), **case.controller}


def case_loop(case: Case, values: Mapping[str, Any]) -> LoopElements:
    """The loop of ``case``: :data:`~deap_study.names.NOMINAL_LOOP`, its low-pass the controller's
    ``measurement_lowpass_hz`` (the node's filter), then its ``loop`` values."""
    return dataclasses.replace(NOMINAL_LOOP, **{'lowpass_cutoff_hz': float(values[LOWPASS_CONTROLLER_PARAM]),
                                                **case.loop})


def build_law(values: Mapping[str, Any], elements: LoopElements, film: Parameters) -> ControlLaw:
    """The law of ``values`` with the film model ``film`` (the study's nominal plant), its limits those the
    controller node sets from the HV driver's status (the driver's clamp and slew of ``elements``);
    ValueError if it does not build."""
    law = settings.build_law(values, film, film_thickness(film))
    law.set_limits(driver_limits(law.limits, elements))
    return law


# ---------------------------------------------------------------------- expansion
def expand(spec: StudySpec) -> list[Case]:
    """Every case of ``spec`` in the fixed order (module docstring), ``case_id`` 0..N-1.

    Raises:
        SpecError: a grid point and draw whose values together cannot run.
    """
    draws = [draw_values(spec, k) for k in range(spec.draws)]
    seeds = [noise_seed(spec.seed, k) for k in range(spec.draws)]
    axes = spec.grid
    kinds = {name: split_name(name) for name in spec.varied_names}
    checker = _Checker(spec)
    cases: list[Case] = []
    for law in spec.laws:
        uses = {name: applies_to(name, law.controller_type) for name in spec.varied_names}
        used = [uses[a.name] for a in axes]
        for grid_index, point in enumerate(itertools.product(*(range(len(a.values)) for a in axes))):
            if any(i and not u for i, u in zip(point, used)):
                continue
            on_grid = {a.name: a.values[i] for a, i, u in zip(axes, point, used) if u}
            for k in range(spec.draws):
                drawn = {n: v for n, v in draws[k].items() if uses[n]}
                parts: dict[str, dict[str, Any]] = {'plant': {}, 'loop': {}, 'controller': {}}
                for name, value in {**on_grid, **drawn}.items():
                    kind, key = kinds[name]
                    parts[kind][key] = value
                case = Case(case_id=len(cases), law=law.label, controller_type=law.controller_type,
                            grid_index=grid_index, draw=k, seed=seeds[k], plant=parts['plant'],
                            loop=parts['loop'], controller=parts['controller'])
                checker.check(case)
                cases.append(case)
    return cases


class _Checker:
    """Checks the values of each case together, each distinct combination once."""

    def __init__(self, spec: StudySpec) -> None:
        self.spec = spec
        self.seen: set[tuple[Any, ...]] = set()

    def check(self, case: Case) -> None:
        plant_key = ('plant', tuple(case.plant.items()))
        if plant_key not in self.seen:
            self._run(case, 'plant', lambda: case_plant(case, self.spec))
            self.seen.add(plant_key)
        law_key = ('law', case.law, tuple(case.loop.items()), tuple(case.controller.items()))
        if law_key not in self.seen:
            values = case_values(case, self.spec)
            elements = self._run(case, 'loop', lambda: case_loop(case, values))
            self._run(case, 'controller', lambda: self._law(case, values, elements))
            self.seen.add(law_key)

    def _law(self, case: Case, values: Mapping[str, Any], elements: LoopElements) -> ControlLaw:
        """Each varied controller value within its parameter's range, and the law built from them all."""
        specs = controller_specs()
        for name, value in case.controller.items():
            specs[name].check(value)
        return build_law(values, elements, self.spec.nominal_plant)

    def _run(self, case: Case, kind: str, make):
        try:
            return make()
        except ValueError as exc:
            varied = getattr(case, kind)
            names = ', '.join(f'{kind}.{k}' for k in varied) or kind
            where = f'grid point {case.grid_index}, draw {case.draw} ({case.law})'
            values = ''.join(f'{k}={v!r}, ' for k, v in varied.items())
            raise SpecError(self.spec.source, names, f'{where}: {values.rstrip(", ")}{": " if values else ""}{exc}') \
                from None


__all__ = ['NOISE_STREAM', 'Case', 'build_law', 'case_loop', 'case_plant', 'case_values', 'draw_values', 'expand',
           'noise_seed']
