"""Dielectric breakdown of the stretched VHB film.

The breakdown field of VHB rises steeply with stretch: the paper quotes
Kofod (2001), "from 18 MV/m to 218 MV/m after strains up to 500 % in both
planar directions"; Pelrine et al. (Science 287, 2000) report 412 MV/m at
300 % × 300 %; Huang et al. (Appl. Phys. Lett. 101, 122905, 2012) fit
E_B ∝ h^-0.25 λ^0.63 for VHB 4905. This project uses a power law in the area
stretch λ_A = λ_x λ_y = z₀/z (incompressible film):

    E_B(λ_A) = E_B0 · λ_A^k,

with E_B0 = 18 MV/m (Kofod's unstretched value) and the exponent k chosen so
that the paper's film (z₀ = 0.5 mm, 400 % × 360 %, λ_A = 23) breaks down at
about 7.5 kV (Sec. 5.2), i.e. E_B ≈ 345 MV/m; the default k = 0.942 lies
between Kofod's (≈ 0.77 over λ_A = 1…25) and Pelrine's (≈ 1.1) data. Because
λ_A is taken as z₀/z, voltage-induced thinning raises E_B a little too.

Breakdown happens when the nominal field V/z reaches E_B. The film is then
destroyed: a conductive path shorts the electrodes, the electrostatic force
vanishes and a hole tears the pre-stretched film; the plant keeps only a
fraction of the mechanical pre-tension until it is reset.
"""

from __future__ import annotations

from deap_common.checks import require_at_least, require_finite, require_non_negative, require_positive


def breakdown_field_v_per_m(area_stretch: float, field_unstretched_v_per_m: float, exponent: float) -> float:
    """E_B = E_B0 · λ_A^k [V/m] (module docstring).

    Args:
        area_stretch: λ_A = λ_x λ_y = z₀/z [-], >= 1.
        field_unstretched_v_per_m: E_B0 [V/m], > 0.
        exponent: k [-], >= 0.
    """
    lam = require_at_least('area_stretch', area_stretch, 1.0)
    e0 = require_positive('field_unstretched_v_per_m', field_unstretched_v_per_m)
    k = require_non_negative('exponent', exponent)
    return e0 * lam ** k


def is_breakdown(voltage_v: float, thickness_m: float, breakdown_field: float) -> bool:
    """True when the field |V|/z has reached the breakdown field."""
    v = require_finite('voltage_v', voltage_v)
    z = require_positive('thickness_m', thickness_m)
    return abs(v) / z >= require_positive('breakdown_field', breakdown_field)
