"""The controller node's tunables as ParamSpecs, and the laws they build (no rclpy).

Both laws keep their own gains (``pid.*`` and ``nonlinear.*``): §5.3 tunes
each at the calibration force. Switching ``controller_type`` picks the other
set, bumplessly. Everything here is validated the same way whether it comes
from a YAML file, ``--ros-args -p`` or ``ros2 param set``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deap_control.laws import (NonlinearController, NonlinearSettings, OutputLimits, PidController,
                               PidGains)
from deap_control.laws.film_model import mechanical_force_n, thickness_table
from deap_sim.model import DEFAULT_PARAMETERS, Parameters, reachable_force_range_n
from deap_sim.params import ParamSpec

CONTROLLER_TYPES = ('pid', 'nonlinear')


def _gain_specs(prefix: str, law: str, kp: float, ti_s: float, td_s: float,
                filter_s: float) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec(f'{prefix}.kp', kp, f'Proportional gain K_p of the {law} (Eq. 11)', 'V/N',
                  min=0.0, max=1000.0),
        ParamSpec(f'{prefix}.ti_s', ti_s, f'Integral time T_i of the {law}, the paper\'s K_i '
                  '(Eq. 11); 0 disables the integral', 's', min=0.0, max=1000.0),
        ParamSpec(f'{prefix}.td_s', td_s, f'Derivative time T_d of the {law}, the paper\'s K_d '
                  '(Eq. 11); 0 disables the derivative', 's', min=0.0, max=100.0),
        ParamSpec(f'{prefix}.derivative_filter_s', filter_s,
                  f'Time constant of the low-pass on the {law}\'s derivative (on the measurement)',
                  's', min=0.0, max=10.0),
        ParamSpec(f'{prefix}.tracking_time_s', 0.0, f'Anti-windup (back-calculation) tracking '
                  f'time of the {law}; 0 = sqrt(T_i T_d)', 's', min=0.0, max=1000.0),
    )


CONTROLLER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('controller_type', 'pid', 'Control law: pid (Eqs. 10-11) or nonlinear (Eqs. 16-19)',
              choices=CONTROLLER_TYPES),
    # defaults: config/force_controller.yaml (tests/test_control_config.py checks they agree)
    *_gain_specs('pid', 'standard PID', 2.2, 0.057, 0.0047, 0.00047),
    *_gain_specs('nonlinear', 'nonlinear controller', 0.6, 0.012, 0.0117, 0.00117),
    ParamSpec('nonlinear.calibration_force_n', 4.0, 'Force at which the gain factor sqrt(z/F) '
              'is normalised to 1 (the high-force set point the gains were tuned at)', 'N',
              min=0.0, max=100.0),
    ParamSpec('nonlinear.mechanical_force_n', 0.0, 'Force at 0 V (pre-tension) used to estimate '
              'F_es = F_mech - F_measured; 0 = from the film model', 'N', min=0.0, max=100.0),
    ParamSpec('nonlinear.min_electrostatic_force_n', 0.05, 'Floor of the F_es estimate, bounds '
              'the gain factor near 0 V', 'N', min=1e-6, max=100.0),
    ParamSpec('nonlinear.force_filter_s', 0.0, 'Low-pass on the F_es estimate feeding the factor; '
              '0 = none', 's', min=0.0, max=10.0),
    ParamSpec('amplifier_gain_c10', 1071.0, 'C10 of the amplifier model Eq. 12 (used by Eq. 18)',
              'V/V', min=1.0, max=10000.0),
    ParamSpec('amplifier_offset_c11_v', 210.0, 'C11 of the amplifier model Eq. 12 (used by Eq. 18)',
              'V', min=-1000.0, max=1000.0),
    ParamSpec('command_min_v', 0.0, 'Lowest command V_sig', 'V', min=0.0, max=10.0),
    ParamSpec('command_max_v', 10.0, 'Highest command V_sig (the HV driver has its own limit)',
              'V', min=0.0, max=10.0),
    ParamSpec('command_rate_limit_v_per_s', 0.0, 'Largest rate of change of the command; 0 = none',
              'V/s', min=0.0, max=10000.0),
    ParamSpec('max_dt_s', 0.1, 'A longer gap between load-cell stamps re-synchronises the law',
              's', min=1e-4, max=10.0),
    ParamSpec('setpoint_min_n', 2.0, 'Set points below this are refused', 'N',
              min=0.0, max=100.0),
    ParamSpec('setpoint_max_n', 5.0, 'Set points above this are refused', 'N',
              min=0.0, max=100.0),
    ParamSpec('breakdown_margin', 0.01, 'A set point is refused when the film model says it '
              'needs a voltage within this fraction of the breakdown voltage', '',
              min=0.0, max=0.5),
    ParamSpec('measurement_lowpass_hz', 3.0, 'Cut-off of the first-order low-pass on the measured '
              'force before the law sees it (the load cell publishes it raw); 0 = off', 'Hz',
              min=0.0, max=500.0),
    ParamSpec('sensor_timeout_s', 0.15, 'No load-cell sample for this long: command 0 and report '
              'a fault until data returns and a new set point arrives (below the HV driver\'s '
              '0.2 s, so that the controller goes to 0 first)', 's', min=0.001, max=10.0),
)


def _sub(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}


def gains(values: Mapping[str, Any], law: str) -> PidGains:
    return PidGains(**{k: v for k, v in _sub(values, law + '.').items()
                       if k in ('kp', 'ti_s', 'td_s', 'derivative_filter_s', 'tracking_time_s')})


def limits(values: Mapping[str, Any]) -> OutputLimits:
    return OutputLimits(min_v=values['command_min_v'], max_v=values['command_max_v'],
                        max_rate_v_per_s=values['command_rate_limit_v_per_s'],
                        max_dt_s=values['max_dt_s'])


def nonlinear_settings(values: Mapping[str, Any], film: Parameters) -> NonlinearSettings:
    f_mech = values['nonlinear.mechanical_force_n'] or mechanical_force_n(film)
    return NonlinearSettings(
        mechanical_force_n=f_mech, calibration_force_n=values['nonlinear.calibration_force_n'],
        amplifier_gain_c10=values['amplifier_gain_c10'],
        amplifier_offset_c11_v=values['amplifier_offset_c11_v'],
        min_electrostatic_force_n=values['nonlinear.min_electrostatic_force_n'],
        force_filter_s=values['nonlinear.force_filter_s'])


def build_law(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS,
              thickness=None) -> PidController:
    """The law ``values['controller_type']`` names, with its gains and the limits."""
    law = values['controller_type']
    if law == 'pid':
        return PidController(gains(values, 'pid'), limits(values))
    return NonlinearController(gains(values, 'nonlinear'), nonlinear_settings(values, film),
                               thickness if thickness is not None else thickness_table(film),
                               limits(values))


def check(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS) -> str | None:
    """Why this full set of values cannot run, or None (cross-parameter rules)."""
    try:
        gains(values, 'pid')
        gains(values, 'nonlinear')
        limits(values)
        nonlinear_settings(values, film)
    except ValueError as exc:
        return str(exc)
    if values['setpoint_min_n'] >= values['setpoint_max_n']:
        return (f'setpoint_min_n ({values["setpoint_min_n"]} N) must be below setpoint_max_n '
                f'({values["setpoint_max_n"]} N)')
    return None


def reachable_range_n(values: Mapping[str, Any], film: Parameters = DEFAULT_PARAMETERS
                      ) -> tuple[float, float]:
    """Forces the film model says can be held below breakdown (with the margin) [N]."""
    return reachable_force_range_n(film, margin_fraction=values['breakdown_margin'])
