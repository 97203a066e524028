"""The PID and nonlinear laws of the shipped ``force_controller.yaml``, built as the node builds them."""

from __future__ import annotations

from typing import Any

import yaml

from deap_control.laws import NonlinearController, NonlinearSettings, OutputLimits, PidController, PidGains
from deap_control.laws.film_model import mechanical_force_n, thickness_table

from .repo import config_file

CONFIG = config_file('deap_control', 'force_controller.yaml')
GAIN_NAMES = ('kp', 'ti_s', 'td_s', 'derivative_filter_s', 'tracking_time_s')


def defaults() -> dict[str, Any]:
    """The ``force_controller`` parameters of the shipped configuration."""
    return yaml.safe_load(CONFIG.read_text())['force_controller']['ros__parameters']


def limits_from_config() -> OutputLimits:
    d = defaults()
    return OutputLimits(min_v=d['command_min_v'], max_v=d['command_max_v'],
                        max_rate_v_per_s=d['command_rate_limit_v_per_s'], max_dt_s=d['max_dt_s'])


def pid_from_config() -> PidController:
    p = defaults()['pid']
    return PidController(PidGains(**{k: p[k] for k in GAIN_NAMES}), limits_from_config())


def nonlinear_from_config() -> NonlinearController:
    d = defaults()
    p = d['nonlinear']
    settings = NonlinearSettings(
        mechanical_force_n=p['mechanical_force_n'] or mechanical_force_n(),   # 0 = from the model
        calibration_force_n=p['calibration_force_n'],
        amplifier_gain_c10=d['amplifier_gain_c10'], amplifier_offset_c11_v=d['amplifier_offset_c11_v'],
        min_electrostatic_force_n=p['min_electrostatic_force_n'], force_filter_s=p['force_filter_s'])
    return NonlinearController(PidGains(**{k: p[k] for k in GAIN_NAMES}), settings, thickness_table(),
                               limits_from_config())
