"""What the nonlinear law needs from the film model (``deap_model``).

The nonlinear controller (Eqs. 16–19) schedules on the state (F, z): the
thickness z comes from the model, not from a sensor. This module turns the
model into the two settings the law takes: the pre-tension F_mech (the force
at zero high voltage) and a :class:`~.nonlinear.ThicknessTable` z(F_es),
computed once at start-up, so the 1 kHz step never runs a root search.
:class:`FilmInverse` adds Eq. 13 both ways for the laws that apply the
model's voltage directly (feedforward, creep compensation).
"""

from __future__ import annotations

import math

import numpy as np

from deap_model import (DEFAULT_PARAMETERS, Parameters, breakdown_voltage_v, electrostatic_force_n,
                            prestretched_film, pretension_force_n, thickness_m)

from .nonlinear import ThicknessTable


def mechanical_force_n(params: Parameters = DEFAULT_PARAMETERS) -> float:
    """F_mech: the model's load-cell force at 0 V (pre-tension) [N]."""
    return pretension_force_n(params)


def thickness_table(params: Parameters = DEFAULT_PARAMETERS, points: int = 64) -> ThicknessTable:
    """z(F_es) from the model's static equilibria, 0 V to the breakdown voltage.

    The table is built over voltages spaced evenly in V² (evenly in F_es for
    a constant z), from 0 V to the model's breakdown voltage; beyond it the
    end values are held.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise ValueError(f'points must be an integer >= 2, got {points!r}')
    voltages = breakdown_voltage_v(params) * np.sqrt(np.linspace(0.0, 1.0, points))
    zs = [thickness_m(float(v), params) for v in voltages]
    forces = [electrostatic_force_n(float(v), z, params) for v, z in zip(voltages, zs)]
    return ThicknessTable(forces, zs)


class FilmInverse:
    """The film model both ways at 1 kHz: F_es of a voltage and the voltage of an F_es.

    Eq. 13 summed over the layers, F_es = c V²/z with c = layers · x₀ ε_r ε₀,
    and z(F_es) from a :class:`~.nonlinear.ThicknessTable` (Eqs. 1 + 9); the
    amplifier model of Eq. 12, V_kv = C₁₀ V_sig + C₁₁, maps the high voltage
    to the amplifier input. Plain floats, no root search per call.

    Args:
        params: the film (``film_params_file`` or the defaults).
        thickness: z(F_es) [m] of that film, e.g. :func:`thickness_table`.
    """

    __slots__ = ('_c', '_thickness', 'mechanical_force_n')

    def __init__(self, params: Parameters, thickness) -> None:
        self._c = prestretched_film(params).electrostatic_coefficient
        self._thickness = thickness
        self.mechanical_force_n = pretension_force_n(params)

    @property
    def electrostatic_coefficient(self) -> float:
        """c of F_es = c V²/z [F]."""
        return self._c

    def thickness_m(self, electrostatic_force_n: float) -> float:
        """z(F_es) [m]."""
        return self._thickness(electrostatic_force_n)

    def high_voltage_for_force_v(self, electrostatic_force_n: float) -> float:
        """The V_kv whose Eq. 13 force at the Eqs. 1 + 9 thickness is F_es (≥ 0) [V]."""
        f = electrostatic_force_n if electrostatic_force_n > 0.0 else 0.0
        return math.sqrt(f * self._thickness(f) / self._c)

    def force_of_high_voltage_n(self, high_voltage_v: float, thickness_m: float) -> float:
        """F_es = c V²/z at a known thickness [N]."""
        return self._c * high_voltage_v * high_voltage_v / thickness_m
