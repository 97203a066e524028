"""Static (instantaneous, no relaxation) answers about the bench, for tests and controllers.

"Static" means the equilibrium of the intact film right after a voltage is
applied: no viscoelastic drift (:mod:`.viscoelastic`), no amplifier dynamics,
no sensor noise. The measured force is

    F(V) = F_mech - F_es(V, z(V)),

with F_mech the pre-tension (Ogden at the pre-stretch over the whole film
width) and F_es the Eq. 13 force of the electrodes, z(V) the root of Eqs. 1
and 9. Voltages are V_kv of Eq. 12, in volts.
"""

from __future__ import annotations

import functools
import math

from scipy.optimize import brentq

from deap_common.checks import require_finite, require_in_range, require_non_negative, require_positive

from .amplifier import amplifier_input_for_output_v
from .breakdown import breakdown_field_v_per_m
from .errors import PullInError
from .film import prestretched_film
from .parameters import DEFAULT_PARAMETERS, Parameters
from .thickness_solver import stable_thickness_ratio


def thickness_m(v_kv: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """Thickness z of one layer at voltage ``v_kv`` [V]: the stable root of Eqs. 1 and 9 [m].

    Raises:
        PullInError: past pull-in.
    """
    v = require_finite('v_kv', v_kv)
    film = prestretched_film(params)
    try:
        u = stable_thickness_ratio(film.pressure_coefficient_per_v2 * v * v, voltage_v=v)
    except PullInError as error:
        raise PullInError(str(error), v, film.pull_in_voltage_v) from None
    return film.thickness_m * u


def electrostatic_force_n(v_kv: float, thickness_m: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """Eq. 13 summed over the layers: F_es = layers · x₀ · ε_r ε₀ V² / z [N]."""
    v = require_finite('v_kv', v_kv)
    z = require_positive('thickness_m', thickness_m)
    return prestretched_film(params).electrostatic_coefficient * v * v / z


def pretension_force_n(params: Parameters = DEFAULT_PARAMETERS) -> float:
    """F_mech: the load-cell force at 0 V (relaxed Ogden pre-tension over the film width) [N]."""
    return prestretched_film(params).pretension_force_n


def static_force_n(v_kv: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """The measured force at equilibrium, F = F_mech - F_es(V, z(V)) [N] (intact film).

    Raises:
        PullInError: past pull-in.
    """
    z = thickness_m(v_kv, params)
    return pretension_force_n(params) - electrostatic_force_n(v_kv, z, params)


def breakdown_voltage_v(params: Parameters = DEFAULT_PARAMETERS) -> float:
    """The voltage at which V/z(V) reaches the breakdown field E_B(z₀/z) [V] (cached per parameter set).

    If pull-in comes first, the pull-in voltage (the film collapses and breaks
    down there).
    """
    prestretched_film(params)  # validates the type
    return _breakdown_voltage_v(params)


@functools.lru_cache(maxsize=64)
def _breakdown_voltage_v(params: Parameters) -> float:
    film = prestretched_film(params)
    z0 = params.film_thickness_m

    def margin(v: float) -> float:
        z = thickness_m(v, params)
        eb = breakdown_field_v_per_m(z0 / z, params.breakdown_field_unstretched_v_per_m,
                                     params.breakdown_stretch_exponent)
        return v / z - eb

    upper = film.breakdown_field_v_per_m * film.thickness_m
    ceiling = film.pull_in_voltage_v * (1.0 - 1e-12)
    while upper < ceiling and margin(upper) < 0.0:
        upper *= 2.0
    if upper >= ceiling:
        upper = ceiling
        if margin(upper) < 0.0:
            return film.pull_in_voltage_v
    return brentq(margin, 0.0, upper, xtol=1e-9, rtol=1e-14)


def v_sig_for_voltage(v_kv: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """Inverse of Eq. 12: the amplifier input V_sig that gives ``v_kv`` [V].

    Below the offset C₁₁ the result is negative (the amplifier cannot go
    there); above ``amplifier_max_output_v`` it raises ``ValueError``.
    """
    v = require_non_negative('v_kv', v_kv)
    if v > params.amplifier_max_output_v:
        raise ValueError(f'v_kv must be <= amplifier_max_output_v ({params.amplifier_max_output_v} V), got {v_kv!r}')
    return amplifier_input_for_output_v(v, params.amplifier_gain_c10, params.amplifier_offset_c11_v)


def voltage_for_force_v(force_n: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """The voltage at which the static force equals ``force_n`` [V] (inverse of :func:`static_force_n`).

    Raises:
        ValueError: ``force_n`` is above F_mech or below the force at breakdown.
    """
    f = require_finite('force_n', force_n)
    high = pretension_force_n(params)
    v_bd = breakdown_voltage_v(params)
    low = static_force_n(v_bd, params)
    if not low <= f <= high:
        raise ValueError(f'force_n must be in [{low:.4f}, {high:.4f}] N (breakdown .. 0 V), got {force_n!r}')
    if f == high:
        return 0.0
    return brentq(lambda v: static_force_n(v, params) - f, 0.0, v_bd, xtol=1e-9, rtol=1e-14)


def lowest_reachable_force_n(params: Parameters = DEFAULT_PARAMETERS, margin_fraction: float = 0.01) -> float:
    """Static force at (1 - margin_fraction) × the breakdown voltage [N].

    Set points below it would take the film within ``margin_fraction`` of
    breakdown (or past it); a controller should refuse them. With the default
    parameters: 2.48 N at 1 % (7.43 kV), 2.53 N at 2 %, 2.44 N at 0 %.
    """
    m = require_in_range('margin_fraction', margin_fraction, 0.0, 1.0)
    return static_force_n((1.0 - m) * breakdown_voltage_v(params), params)


def reachable_force_range_n(params: Parameters = DEFAULT_PARAMETERS,
                            margin_fraction: float = 0.01) -> tuple[float, float]:
    """(lowest, highest) static force the enabled amplifier can hold below breakdown [N].

    The highest is the force at V_sig = 0, i.e. at the amplifier offset C₁₁
    (210 V by default, 2 mN below F_mech).
    """
    lowest = lowest_reachable_force_n(params, margin_fraction)
    highest = static_force_n(min(max(params.amplifier_offset_c11_v, 0.0), params.amplifier_max_output_v), params)
    return lowest, highest


def thickness_for_electrostatic_force_m(force_es_n: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """z of one layer in the state where the Eq. 13 force is ``force_es_n`` [m] (the (F, z) of Eqs. 16–17).

    With F_es = c V²/z (c = layers x₀ ε_r ε₀) and z = z_p u, Eqs. 1 + 9 become
    ln u + k V²/u² = ln u + b/u = 0 with b = k F_es z_p / c: one scalar root,
    no voltage needed.

    Raises:
        ValueError: ``force_es_n`` < 0.
        PullInError: no intact-film state has that force (b > 1/e).
    """
    f = require_non_negative('force_es_n', force_es_n)
    film = prestretched_film(params)
    b = film.pressure_coefficient_per_v2 * f * film.thickness_m / film.electrostatic_coefficient
    try:
        u = stable_thickness_ratio(0.0, b)
    except PullInError as error:
        raise PullInError(f'force_es_n={force_es_n!r} N is beyond pull-in: {error}', math.nan,
                          film.pull_in_voltage_v) from None
    return film.thickness_m * u


def voltage_for_electrostatic_force_v(force_es_n: float, params: Parameters = DEFAULT_PARAMETERS) -> float:
    """The voltage whose Eq. 13 force (at the Eqs. 1+9 thickness) is ``force_es_n`` [V]: V = √(F_es z / c).

    Raises:
        ValueError: ``force_es_n`` < 0.
        PullInError: no intact-film voltage gives that force.
    """
    z = thickness_for_electrostatic_force_m(force_es_n, params)
    return math.sqrt(force_es_n * z / prestretched_film(params).electrostatic_coefficient)
