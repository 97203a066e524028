"""The pre-stretched bench film: everything that follows from :class:`~.parameters.Parameters`.

How ν and E_z of Eq. 9 are obtained (docs/architecture.md, "Physics notes"). The film is
nearly incompressible and much stiffer pre-stretched than at rest, so both
come from the Ogden model at the pre-stretched state, not from small-strain
values:

* E_x, E_y, E_z are the tangent Young's moduli of the Ogden solid about
  (λ_x, λ_y, 1/(λ_x λ_y)) (:meth:`.OgdenModel.tangent_moduli_pa`); E_z is
  1.43 MPa for the default set, 12× the small-strain 3 G₀ = 121 kPa;
* the bulk modulus is K = ``bulk_to_shear_ratio`` · G₀ (VHB: ~10⁵ G₀);
* ν is the Poisson ratio that E_z and K imply for an isotropic solid,
  E = 3K(1 - 2ν), i.e. ν = 1/2 - E_z/(6K) (0.49994 for the defaults).

Then Eq. 9 gives ε_z ≈ -P/(2K): the clamped film hardly thins (0.06 % at
7.5 kV) and pull-in (130 kV) lies far above breakdown. With ν = 0.49 and
E_z = 50 kPa instead, pull-in would come at 1.9 kV.

The spreading strip (``electrode_spread_modulus_pa``, default 0 = off). Eq. 9
takes the electroded strip as fully confined. On a bench only the electrodes
carry the Maxwell pressure, and the strip can spread in the plane into the
passive film around it, which gives way elastically. Lumped as a stiffness
M_s against the strip's in-plane strain, the pressure thins the
(incompressible) strip by a further P/M_s:

    ε_z = P · ([ν²/(1-ν) - 1/2] / E_z - 1/M_s),

the same form as Eq. 9, so k (:attr:`PrestretchedFilm.pressure_coefficient_per_v2`)
gains ε_r ε₀ / (M_s z_p²) and every user of k (the static model, the plant,
the nonlinear law's thickness table, ``identify``) sees it. This is the
paper's 1/z of Eq. 13, which "makes the system more sensitive when close to
breakdown voltages" (Sec. 4). For scale: M_s = 28 MPa (about 9 times the
passive film's in-plane tangent modulus E_x) with 7.72 mm electrodes (the
same 2.72 N at 7 kV) puts pull-in at 7.63 kV, just above the field
breakdown (then 7.36 kV); the strip thins 5.5 % at 4 kV and 23 % at 7 kV,
and dF/dV rises 2.1× from 4.0 to 3.1 N and 3.5× to 2.5 N, against 1.6× and
1.9× for the fully confined film. It is off by default because it does not
by itself give the paper's Fig. 8 (docs/controllers.md).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from .breakdown import breakdown_field_v_per_m
from .electrostatics import VACUUM_PERMITTIVITY_F_PER_M
from .mechanics import force_control_pressure_coefficient
from .ogden import OgdenModel
from .parameters import Parameters
from .thickness_solver import PULL_IN_COEFFICIENT
from .viscoelastic import PronySeries


@dataclass(frozen=True)
class PrestretchedFilm:
    """Derived state of the clamped, pre-stretched film at 0 V (per layer unless noted).

    Attributes:
        thickness_m: z_p = z₀ / (λ_x λ_y) [m].
        area_stretch: λ_x λ_y [-].
        stress_x_pa, stress_y_pa: relaxed Cauchy pre-stresses (Ogden, σ_z = 0) [Pa].
        pretension_force_n: F_mech = layers · σ_y · film_width · z_p, the load-cell reading at 0 V [N].
        modulus_x_pa, modulus_y_pa, modulus_z_pa: tangent moduli E_x, E_y, E_z [Pa].
        shear_modulus_pa: small-strain G₀ [Pa].
        bulk_modulus_pa: K [Pa].
        poisson_ratio: ν = 1/2 - E_z/(6K) [-].
        pressure_coefficient_per_v2: k of Eqs. 1+9 written ln(z/z_p) + k V²/(z/z_p)² = 0 [1/V²].
        pull_in_voltage_v: where Eqs. 1+9 lose their root [V] (inf for ν = 0.5).
        breakdown_field_v_per_m: E_B at the pre-stretch [V/m].
        electrostatic_coefficient: layers · x₀ · ε_r ε₀, so that Eq. 13 is F_es = c V²/z [F].
        ogden: the Ogden model.
        prony: the relaxation function.
    """

    thickness_m: float
    area_stretch: float
    stress_x_pa: float
    stress_y_pa: float
    pretension_force_n: float
    modulus_x_pa: float
    modulus_y_pa: float
    modulus_z_pa: float
    shear_modulus_pa: float
    bulk_modulus_pa: float
    poisson_ratio: float
    pressure_coefficient_per_v2: float
    pull_in_voltage_v: float
    breakdown_field_v_per_m: float
    electrostatic_coefficient: float
    ogden: OgdenModel
    prony: PronySeries


def spread_pressure_coefficient_per_v2(prestretched_thickness_m: float, relative_permittivity: float,
                                       spread_modulus_pa: float) -> float:
    """The spreading term of k (module docstring): ε_z gains -P/M_s, so k gains ε_r ε₀ / (M_s z_p²) [1/V²]."""
    return relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M / (spread_modulus_pa * prestretched_thickness_m ** 2)


def ogden_model(params: Parameters) -> OgdenModel:
    """The Ogden model of ``params``."""
    return OgdenModel(params.ogden_mu1_pa, params.ogden_alpha1, params.ogden_mu2_pa, params.ogden_alpha2)


def prony_series(params: Parameters) -> PronySeries:
    """The relaxation function of ``params``."""
    return PronySeries((params.prony_g1, params.prony_g2, params.prony_g3),
                       (params.prony_tau1_s, params.prony_tau2_s, params.prony_tau3_s))


def prestretched_film(params: Parameters) -> PrestretchedFilm:
    """Derive the pre-stretched film of ``params`` (cached; module docstring for ν and E_z)."""
    if not isinstance(params, Parameters):
        raise ValueError(f'params must be a Parameters, got {type(params).__name__}')
    return _prestretched_film(params)


@functools.lru_cache(maxsize=64)
def _prestretched_film(params: Parameters) -> PrestretchedFilm:
    ogden = ogden_model(params)
    lx, ly = params.prestretch_x, params.prestretch_y
    area = lx * ly
    zp = params.film_thickness_m / area
    sx, sy = ogden.biaxial_stress_pa(lx, ly)
    ex, ey, ez = ogden.tangent_moduli_pa(lx, ly)
    g0 = ogden.shear_modulus_pa
    bulk = params.bulk_to_shear_ratio * g0
    nu = 0.5 - ez / (6.0 * bulk)
    if not 0.0 <= nu <= 0.5:
        raise ValueError(f'bulk_to_shear_ratio={params.bulk_to_shear_ratio} gives a Poisson ratio {nu:.4g} '
                         'outside [0, 0.5] at the pre-stretch; raise bulk_to_shear_ratio')
    k = force_control_pressure_coefficient(zp, params.relative_permittivity, ez, nu)
    if params.electrode_spread_modulus_pa > 0.0:
        k += spread_pressure_coefficient_per_v2(zp, params.relative_permittivity, params.electrode_spread_modulus_pa)
    return PrestretchedFilm(
        thickness_m=zp,
        area_stretch=area,
        stress_x_pa=sx,
        stress_y_pa=sy,
        pretension_force_n=params.layers * sy * params.film_width_m * zp,
        modulus_x_pa=ex,
        modulus_y_pa=ey,
        modulus_z_pa=ez,
        shear_modulus_pa=g0,
        bulk_modulus_pa=bulk,
        poisson_ratio=nu,
        pressure_coefficient_per_v2=k,
        pull_in_voltage_v=math.inf if k == 0.0 else math.sqrt(PULL_IN_COEFFICIENT / k),
        breakdown_field_v_per_m=breakdown_field_v_per_m(
            area, params.breakdown_field_unstretched_v_per_m, params.breakdown_stretch_exponent),
        electrostatic_coefficient=(params.layers * params.electrode_width_m * params.relative_permittivity
                                   * VACUUM_PERMITTIVITY_F_PER_M),
        ogden=ogden,
        prony=prony_series(params),
    )
