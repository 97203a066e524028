"""Electrostatics of the film: the Maxwell pressure (Eq. 1) and the force of Eq. 13.

All functions take plain floats in SI units and return floats.
"""

from __future__ import annotations

from scipy.constants import epsilon_0

from deap_common.checks import require_finite, require_positive

VACUUM_PERMITTIVITY_F_PER_M: float = float(epsilon_0)
"""ε₀, the permittivity of free space [F/m] (CODATA, from ``scipy.constants``)."""


def maxwell_pressure_pa(voltage_v: float, thickness_m: float, relative_permittivity: float) -> float:
    """Effective electrostatic pressure on the film, Eq. 1: P = ε_r ε₀ (V / z)².

    Args:
        voltage_v: voltage across the film, V [V] (its sign does not matter).
        thickness_m: film thickness z [m], > 0.
        relative_permittivity: ε_r [-], > 0.

    Returns:
        P [Pa] (compressive, acting through the thickness).
    """
    voltage_v = require_finite('voltage_v', voltage_v)
    thickness_m = require_positive('thickness_m', thickness_m)
    relative_permittivity = require_positive('relative_permittivity', relative_permittivity)
    field = voltage_v / thickness_m
    return relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M * field * field


def electric_field_v_per_m(voltage_v: float, thickness_m: float) -> float:
    """Nominal field across one layer, E = V / z [V/m] (the field of Eq. 1)."""
    voltage_v = require_finite('voltage_v', voltage_v)
    thickness_m = require_positive('thickness_m', thickness_m)
    return abs(voltage_v) / thickness_m


def capacitive_force_n(voltage_v: float, thickness_m: float, electrode_width_m: float,
                       relative_permittivity: float, layers: int = 1) -> float:
    """Electrostatic force along y of an electroded strip, Eq. 13, summed over layers.

    Eq. 13 is F = A·P with A = x₀·z the strip's cross-section normal to y and
    P from Eq. 1, so F = x₀ ε_r ε₀ V² / z per layer. On the bench this force
    *reduces* the tension the load cell reads (the film is pre-stretched and
    clamped, Sec. 4 of the paper).

    Args:
        voltage_v: voltage across each layer [V].
        thickness_m: thickness z of one layer [m], > 0.
        electrode_width_m: electrode width x₀ along x, in the stretched state [m], > 0.
        relative_permittivity: ε_r [-], > 0.
        layers: number of film layers in parallel (each sees the full voltage), >= 1.

    Returns:
        F [N], >= 0.
    """
    electrode_width_m = require_positive('electrode_width_m', electrode_width_m)
    if isinstance(layers, bool) or int(layers) != layers or layers < 1:
        raise ValueError(f'layers must be an integer >= 1, got {layers!r}')
    pressure = maxwell_pressure_pa(voltage_v, thickness_m, relative_permittivity)
    return int(layers) * electrode_width_m * thickness_m * pressure
