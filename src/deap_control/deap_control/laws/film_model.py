"""What the laws take from the film model (``deap_model``), computed once at start-up.

The nonlinear controller (Eqs. 16–19) schedules on the state (F, z): the
thickness z comes from the model, not from a sensor. This module turns the
model into what the laws take: the pre-tension F_mech (the force at zero high
voltage), a :class:`ThicknessTable` z(F_es) from the static equilibria of
Eqs. 1 + 9, so the 1 kHz step never runs a root search, and
:class:`FilmInverse`, Eq. 13 both ways, for the laws that apply the model's
voltage directly (feedforward, creep compensation).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence

import numpy as np

from deap_common.checks import require_finite, require_positive
from deap_model import (
    DEFAULT_PARAMETERS,
    Parameters,
    breakdown_voltage_v,
    electrostatic_force_n,
    prestretched_film,
    pretension_force_n,
    thickness_m,
)

ThicknessModel = Callable[[float], float]
"""z [m] of one film layer as a function of the electrostatic force F_es [N]."""


class ThicknessTable:
    """z(F_es) by linear interpolation in a table computed from the film model (Eqs. 1 + 9).

    Build it once (e.g. from the model's equilibria over a voltage sweep,
    :func:`thickness_table`); a call costs a bisection on Python lists, cheap
    enough for 1 kHz. Outside the table the end values are held.

    Args:
        electrostatic_force_n: F_es of each row [N], strictly increasing.
        thickness_m: z of each row [m], positive.
    """

    def __init__(self, electrostatic_force_n: Sequence[float], thickness_m: Sequence[float]) -> None:
        forces = [require_finite('electrostatic_force_n', f) for f in electrostatic_force_n]
        zs = [require_positive('thickness_m', z) for z in thickness_m]
        if len(forces) != len(zs) or len(forces) < 2:
            raise ValueError('electrostatic_force_n and thickness_m must have the same length >= 2, '
                             f'got {len(forces)} and {len(zs)}')
        if any(b <= a for a, b in zip(forces, forces[1:])):
            raise ValueError('electrostatic_force_n must be strictly increasing')
        self._forces = forces
        self._zs = zs

    def __call__(self, electrostatic_force_n: float) -> float:
        forces, zs = self._forces, self._zs
        if electrostatic_force_n <= forces[0]:
            return zs[0]
        if electrostatic_force_n >= forces[-1]:
            return zs[-1]
        i = bisect.bisect_right(forces, electrostatic_force_n)
        f0, f1 = forces[i - 1], forces[i]
        w = (electrostatic_force_n - f0) / (f1 - f0)
        return zs[i - 1] + w * (zs[i] - zs[i - 1])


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
    and z(F_es) from a :class:`ThicknessTable` (Eqs. 1 + 9). Plain floats, no
    root search per call.

    Args:
        params: the film (``film_params_file`` or the defaults).
        thickness: z(F_es) [m] of that film, e.g. :func:`thickness_table`.
    """

    __slots__ = ('_c', '_thickness', 'mechanical_force_n')

    def __init__(self, params: Parameters, thickness: ThicknessModel) -> None:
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

    def applied_force_n(self, high_voltage_v: float, thickness_m: float) -> float:
        """F_es = c V²/z the amplifier applies at ``high_voltage_v``; 0 for V ≤ 0 [N]."""
        return self._c * high_voltage_v * high_voltage_v / thickness_m if high_voltage_v > 0.0 else 0.0
