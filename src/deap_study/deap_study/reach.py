"""Which set points a film can hold at all, whatever the law (no I/O).

A film far from the nominal cannot hold a staircase made for the nominal one: its force at
0 V (the pre-tension, less the little C11 takes off) is below the upper levels, or the HV
driver's clamp -- or breakdown -- stops it above the lower ones. A level outside
:func:`film_reach_n` is *out of reach*: no law can settle there, and a study's metrics on
such a step say what the bench cannot do, not what the law does. The reach is the static
model's (Eqs. 1-9 and 12, :mod:`deap_model.static`).
"""

from __future__ import annotations

from collections.abc import Sequence

from deap_model import Parameters
from deap_model.static import breakdown_voltage_v, static_force_n

#: How far below breakdown the lowest level must stay, as a fraction of the breakdown voltage
#: (the margin of :func:`deap_model.static.reachable_force_range_n`).
BREAKDOWN_MARGIN = 0.01


def film_reach_n(plant: Parameters, v_sig_limit_v: float,
                 breakdown_margin: float = BREAKDOWN_MARGIN) -> tuple[float, float]:
    """(lowest, highest) static force [N] ``plant`` holds with V_sig from 0 to ``v_sig_limit_v``
    (0: no clamp, the amplifier's own saturation), ``breakdown_margin`` below breakdown.

    The highest is the force at V_sig = 0 (the HV at C11, Eq. 12); the lowest the force at the
    smallest of the clamp's HV (C10 x limit + C11), the amplifier's saturation and
    (1 - margin) x the breakdown voltage.

    Raises:
        ValueError: the model has no equilibrium there (``PullInError``).
    """
    hv_max_v = plant.amplifier_max_output_v
    if v_sig_limit_v > 0.0:
        hv_max_v = min(hv_max_v, plant.amplifier_gain_c10 * v_sig_limit_v + plant.amplifier_offset_c11_v)
    hv_max_v = min(hv_max_v, (1.0 - breakdown_margin) * breakdown_voltage_v(plant))
    return static_force_n(hv_max_v, plant), static_force_n(max(plant.amplifier_offset_c11_v, 0.0), plant)


def out_of_reach(levels_n: Sequence[float], plant: Parameters, v_sig_limit_v: float) -> tuple[tuple[float, ...], str]:
    """The levels of ``levels_n`` outside :func:`film_reach_n`, and why in words (``''`` when none
    is); all of them when the model has no equilibrium at the clamp."""
    try:
        low, high = film_reach_n(plant, v_sig_limit_v)
    except ValueError as exc:   # past pull-in, a plant the model refuses
        return tuple(levels_n), f'out of reach: {exc}'
    outside = tuple(level for level in levels_n if not low <= level <= high)
    if not outside:
        return (), ''
    return outside, (f'out of reach: the film holds {low:.2f}–{high:.2f} N, not '
                     + ', '.join(f'{level:g}' for level in outside) + ' N')


def levels_out_of_reach(levels_n: Sequence[float], plant: Parameters, v_sig_limit_v: float) -> tuple[float, ...]:
    """The levels of ``levels_n`` outside :func:`film_reach_n` (:func:`out_of_reach`)."""
    return out_of_reach(levels_n, plant, v_sig_limit_v)[0]


__all__ = ['BREAKDOWN_MARGIN', 'film_reach_n', 'levels_out_of_reach', 'out_of_reach']
