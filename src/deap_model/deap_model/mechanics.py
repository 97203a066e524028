"""Linear-elastic film mechanics of the paper, Sec. 3: Eqs. 2–9.

Sec. 3.1, the rectangular actuator (Eqs. 2–6): pre-stretched in x, held by two
rigid edges along x, free in y and pulling a load F_y. Sec. 3.2, the
force-control configuration (Eqs. 7–9): both edges fixed, pre-stretched in x
and y, so ε_x = ε_y = 0 and only the thickness changes.

The paper writes the stresses with the Maxwell pressure P of Eq. 1 split as
σ_z = -P/2 (Eq. 2). Strains are logarithmic: z = z₀ exp(ε_z), y = y₀ exp(ε_y).
Because P depends on z (Eq. 1) and z on P (Eqs. 5 and 9), z is the root of a
scalar equation; see :mod:`.thickness_solver` for the stable root and for
pull-in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from deap_common.checks import require_finite, require_in_range, require_non_negative, require_positive

from .electrostatics import VACUUM_PERMITTIVITY_F_PER_M, maxwell_pressure_pa
from .errors import PullInError
from .thickness_solver import PULL_IN_COEFFICIENT, stable_thickness_ratio


def _poisson_ratio(name: str, value: float) -> float:
    """Return a Poisson ratio; raise ``ValueError`` unless it is in [0, 0.5] (stable isotropic solid, no auxetics)."""
    return require_in_range(name, value, 0.0, 0.5)


# --------------------------------------------------------------------------- Sec. 3.1
@dataclass(frozen=True)
class RectangularActuatorState:
    """Equilibrium of the Sec. 3.1 rectangular actuator (Eqs. 2–6).

    Attributes:
        thickness_m: final thickness z [m].
        length_y_m: final length y = y₀ exp(ε_y) [m].
        strain_y: ε_y, Eq. 4 [-].
        strain_z: ε_z, Eq. 5 [-].
        maxwell_pressure_pa: P at the final thickness, Eq. 1 [Pa].
        stress_x_pa: σ_x, Eq. 3 [Pa].
        stress_y_pa: σ_y, Eq. 2 [Pa].
        stress_z_pa: σ_z = -P/2, Eq. 2 [Pa].
    """

    thickness_m: float
    length_y_m: float
    strain_y: float
    strain_z: float
    maxwell_pressure_pa: float
    stress_x_pa: float
    stress_y_pa: float
    stress_z_pa: float


def _strain_args(maxwell_pressure_pa: float, force_y_n: float, width_x_m: float, thickness_m: float,
                 youngs_modulus_pa: float, poisson_ratio: float) -> tuple[float, float, float, float]:
    """The checked arguments of Eqs. 4-5 as (P, F_y / (x z), E, nu)."""
    p = require_non_negative('maxwell_pressure_pa', maxwell_pressure_pa)
    f = require_finite('force_y_n', force_y_n)
    x = require_positive('width_x_m', width_x_m)
    z = require_positive('thickness_m', thickness_m)
    e = require_positive('youngs_modulus_pa', youngs_modulus_pa)
    return p, f / (x * z), e, _poisson_ratio('poisson_ratio', poisson_ratio)


def rectangular_strain_y(maxwell_pressure_pa: float, force_y_n: float, width_x_m: float,
                         thickness_m: float, youngs_modulus_pa: float, poisson_ratio: float) -> float:
    """ε_y of the rectangular actuator, Eq. 4: ε_y = [F_y/(xz)·(1-ν²) + P/2·(1+ν)] / E."""
    p, stress, e, nu = _strain_args(maxwell_pressure_pa, force_y_n, width_x_m, thickness_m,
                                    youngs_modulus_pa, poisson_ratio)
    return (stress * (1.0 - nu * nu) + 0.5 * p * (1.0 + nu)) / e


def rectangular_strain_z(maxwell_pressure_pa: float, force_y_n: float, width_x_m: float,
                         thickness_m: float, youngs_modulus_pa: float, poisson_ratio: float) -> float:
    """ε_z of the rectangular actuator, Eq. 5: ε_z = -(1+ν)/E · [P/2 + ν F_y/(xz)]."""
    p, stress, e, nu = _strain_args(maxwell_pressure_pa, force_y_n, width_x_m, thickness_m,
                                    youngs_modulus_pa, poisson_ratio)
    return -(1.0 + nu) / e * (0.5 * p + nu * stress)


def rectangular_force_y_n(strain_y: float, maxwell_pressure_pa: float, width_x_m: float,
                          thickness_m: float, youngs_modulus_pa: float, poisson_ratio: float) -> float:
    """Actuation force of the rectangular actuator, Eq. 6.

    F_y = E x z ε_y / (1-ν²) - P/2 · x z / (1-ν), valid for the isotropic
    (E_x = E) and the anisotropic case alike (ε_y and ε_z do not depend on E_x).
    """
    eps = require_finite('strain_y', strain_y)
    p = require_non_negative('maxwell_pressure_pa', maxwell_pressure_pa)
    x = require_positive('width_x_m', width_x_m)
    z = require_positive('thickness_m', thickness_m)
    e = require_positive('youngs_modulus_pa', youngs_modulus_pa)
    nu = require_in_range('poisson_ratio', poisson_ratio, 0.0, 0.5)
    return e * x * z * eps / (1.0 - nu * nu) - 0.5 * p * x * z / (1.0 - nu)


def rectangular_actuator(voltage_v: float, force_y_n: float, *, width_x_m: float, thickness0_m: float,
                         length0_y_m: float, relative_permittivity: float, youngs_modulus_pa: float,
                         poisson_ratio: float, modulus_x_pa: float | None = None) -> RectangularActuatorState:
    """Solve the Sec. 3.1 rectangular actuator for z, then ε_y and y (Eqs. 1–6).

    z = z₀ exp(ε_z) with ε_z from Eq. 5 and P from Eq. 1 evaluated at z; the
    stable root is found numerically (:func:`.stable_thickness_ratio`), as the
    paper says ("one can implement a numeric solution to find z"). Then ε_y
    follows from Eq. 4, y = y₀ exp(ε_y), and the stresses from Eqs. 2–3.

    Args:
        voltage_v: applied voltage V [V].
        force_y_n: load F_y pulling along y [N].
        width_x_m: film length x along the rigid edges (after the x pre-stretch) [m].
        thickness0_m: thickness z₀ before actuation (after the pre-stretch) [m].
        length0_y_m: length y₀ along y before actuation [m].
        relative_permittivity: ε_r [-].
        youngs_modulus_pa: nominal modulus E in y and z [Pa].
        poisson_ratio: ν [-], in [0, 0.5].
        modulus_x_pa: E_x, the modulus along the pre-stretched x direction; None
            for the isotropic case E_x = E. Only σ_x depends on it (Eq. 3).

    Raises:
        PullInError: no stable thickness exists (past pull-in).
    """
    v = require_finite('voltage_v', voltage_v)
    f = require_finite('force_y_n', force_y_n)
    x = require_positive('width_x_m', width_x_m)
    z0 = require_positive('thickness0_m', thickness0_m)
    y0 = require_positive('length0_y_m', length0_y_m)
    eps_r = require_positive('relative_permittivity', relative_permittivity)
    e = require_positive('youngs_modulus_pa', youngs_modulus_pa)
    nu = _poisson_ratio('poisson_ratio', poisson_ratio)
    ex = e if modulus_x_pa is None else require_positive('modulus_x_pa', modulus_x_pa)
    # ln u = -(1+ν)/E [ε V²/(2 z₀² u²) + ν F/(x z₀ u)]
    a = (1.0 + nu) / e * 0.5 * eps_r * VACUUM_PERMITTIVITY_F_PER_M * v * v / (z0 * z0)
    b = (1.0 + nu) / e * nu * f / (x * z0)
    u = stable_thickness_ratio(a, b, voltage_v=v)
    z = z0 * u
    p = maxwell_pressure_pa(v, z, eps_r)
    strain_y = rectangular_strain_y(p, f, x, z, e, nu)
    return RectangularActuatorState(
        thickness_m=z,
        length_y_m=y0 * math.exp(strain_y),
        strain_y=strain_y,
        strain_z=math.log(u),
        maxwell_pressure_pa=p,
        stress_x_pa=nu * f / (x * z) * ex / e,
        stress_y_pa=0.5 * p + f / (x * z),
        stress_z_pa=-0.5 * p,
    )


# --------------------------------------------------------------------------- Sec. 3.2
def force_control_stresses_pa(maxwell_pressure_pa: float, poisson_ratio: float, modulus_x_pa: float,
                              modulus_y_pa: float, modulus_z_pa: float) -> tuple[float, float, float]:
    """In-plane stresses of the clamped, biaxially pre-stretched film, Eq. 8 (and σ_z of Eq. 2).

    σ_x = -P/2 · ν/(1-ν) · E_x/E_z,  σ_y = -P/2 · ν/(1-ν) · E_y/E_z,  σ_z = -P/2.
    Both in-plane stresses are compressive: the edges hold the film that the
    pressure wants to spread.

    Returns:
        (σ_x, σ_y, σ_z) [Pa].
    """
    p = require_non_negative('maxwell_pressure_pa', maxwell_pressure_pa)
    nu = require_in_range('poisson_ratio', poisson_ratio, 0.0, 0.5)
    ex = require_positive('modulus_x_pa', modulus_x_pa)
    ey = require_positive('modulus_y_pa', modulus_y_pa)
    ez = require_positive('modulus_z_pa', modulus_z_pa)
    k = -0.5 * p * nu / (1.0 - nu)
    return k * ex / ez, k * ey / ez, -0.5 * p


def force_control_strain_z(maxwell_pressure_pa: float, poisson_ratio: float, modulus_z_pa: float) -> float:
    """Thickness strain of the clamped film, Eq. 9: ε_z = P/E_z · [ν²/(1-ν) - 1/2].

    ν = 0.5 gives ε_z = 0 (volume conservation with ε_x = ε_y = 0).
    """
    p = require_non_negative('maxwell_pressure_pa', maxwell_pressure_pa)
    nu = _poisson_ratio('poisson_ratio', poisson_ratio)
    ez = require_positive('modulus_z_pa', modulus_z_pa)
    return p / ez * (nu * nu / (1.0 - nu) - 0.5)


def force_control_pressure_coefficient(prestretched_thickness_m: float, relative_permittivity: float,
                                       modulus_z_pa: float, poisson_ratio: float) -> float:
    """k such that Eqs. 1 + 9 read ln u + k V² / u² = 0 with u = z / z_p [1/V²].

    k = -[ν²/(1-ν) - 1/2] · ε_r ε₀ / (E_z z_p²) >= 0.
    """
    zp = require_positive('prestretched_thickness_m', prestretched_thickness_m)
    eps_r = require_positive('relative_permittivity', relative_permittivity)
    ez = require_positive('modulus_z_pa', modulus_z_pa)
    nu = _poisson_ratio('poisson_ratio', poisson_ratio)
    coefficient = nu * nu / (1.0 - nu) - 0.5
    return max(0.0, -coefficient) * eps_r * VACUUM_PERMITTIVITY_F_PER_M / (ez * zp * zp)


def pull_in_voltage_v(prestretched_thickness_m: float, relative_permittivity: float,
                      modulus_z_pa: float, poisson_ratio: float) -> float:
    """Voltage above which Eqs. 1 + 9 have no root (pull-in): k V² = 1/(2e). Infinite for ν = 0.5."""
    k = force_control_pressure_coefficient(prestretched_thickness_m, relative_permittivity,
                                           modulus_z_pa, poisson_ratio)
    return math.inf if k == 0.0 else math.sqrt(PULL_IN_COEFFICIENT / k)


def force_control_thickness_m(voltage_v: float, prestretched_thickness_m: float, relative_permittivity: float,
                              modulus_z_pa: float, poisson_ratio: float) -> float:
    """Thickness of the clamped film under voltage: the stable root of Eqs. 1 and 9.

    z = z_p exp(ε_z), ε_z = P(z)/E_z · [ν²/(1-ν) - 1/2], P(z) = ε_r ε₀ V²/z².
    The root is the largest one below z_p (see :mod:`.thickness_solver`).

    Raises:
        PullInError: past pull-in (no root); ``critical_voltage_v`` carries the pull-in voltage.
    """
    v = require_finite('voltage_v', voltage_v)
    k = force_control_pressure_coefficient(prestretched_thickness_m, relative_permittivity,
                                           modulus_z_pa, poisson_ratio)
    try:
        u = stable_thickness_ratio(k * v * v, 0.0, voltage_v=v)
    except PullInError as error:
        raise PullInError(str(error), v, math.sqrt(PULL_IN_COEFFICIENT / k)) from None
    return prestretched_thickness_m * u
