"""The gain factor √(z/F) of the paper's Eqs. 16–17, scheduled on the measured force.

The nonlinear law multiplies the PID output q by

    g = √(z / F_es) / √(z_cal / F_es,cal)                           (Eqs. 16–17)

Which force F (physics decision of the project). Eq. 13's F is the
*electrostatic* force. On this bench the load cell measures the pre-tension
minus it, F_meas = F_mech − F_es, so the schedule estimates

    F_es = max(F_mech − F_meas, min_electrostatic_force_n)

with F_mech the force at zero high voltage (a setting: from the model or
measured at start-up), floored so that the factor stays bounded near 0 V.
Reading Eq. 16 literally with F = F_meas would *raise* the gain where the
plant gain dF/dV is already highest (low measured force, high voltage), the
opposite of the paper's intent; with F_es the map q → F_es is linear
(dF_es/dq constant), which is what Eq. 19 states.

Normalisation. The raw factor √(z/F_es) [√(m/N)] is divided by its value at
``calibration_force_n`` (the high-force set point of §5.3), so the applied
factor is 1 there: at that force the law applies its ``kp``, ``ti_s``,
``td_s`` unscaled, as the standard PID always does — §5.3's "the standard
PID is set with the same proportional gain of the nonlinear control
(K_p (z/F)^½), calibrated for a high desired force". Both the raw and the
normalised factor are reported.

The thickness z comes from the film model (``deap_model``); the schedule
takes it as a function of the estimated electrostatic force (the state
(F, z) the paper schedules on), e.g. a :class:`~.film_model.ThicknessTable`
from :func:`~.film_model.thickness_table`, or as a constant.
``force_filter_s`` > 0 low-passes the F_es estimate that feeds the factor.

:class:`NonlinearSettings` holds the factor's settings and the amplifier
constants of Eq. 18 (:mod:`.amplifier`); :data:`NONLINEAR_PARAMS` are the
tunables of the laws built on the factor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from deap_common.checks import require_finite, require_non_negative, require_positive
from deap_common.params import ParamSpec
from deap_model import pretension_force_n

from .amplifier import AmplifierCompensation
from .base import LawContext
from .film_model import ThicknessModel
from .pid_core import gain_specs


@dataclass(frozen=True)
class NonlinearSettings:
    """Settings of the gain factor (Eqs. 16–17) and the Eq. 18 compensation.

    Attributes:
        mechanical_force_n: F_mech, the force on the load cell at zero high
            voltage (pre-tension) [N].
        calibration_force_n: measured force at which the factor is
            normalised to 1, the high-force set point the gains were tuned at
            [N]; must be below ``mechanical_force_n`` by more than
            ``min_electrostatic_force_n``.
        amplifier_gain_c10: C_10 of Eq. 12 [V/V] (the paper: about 1071).
        amplifier_offset_c11_v: C_11 of Eq. 12 [V] (the paper: about 210 V).
        min_electrostatic_force_n: floor of the F_es estimate [N].
        force_filter_s: time constant of a first-order low-pass on the F_es
            estimate that feeds the factor [s]; 0 uses each sample as it is.
    """

    mechanical_force_n: float
    calibration_force_n: float
    amplifier_gain_c10: float = 1071.0
    amplifier_offset_c11_v: float = 210.0
    min_electrostatic_force_n: float = 0.05
    force_filter_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'mechanical_force_n',
                           require_finite('mechanical_force_n', self.mechanical_force_n))
        object.__setattr__(self, 'calibration_force_n',
                           require_finite('calibration_force_n', self.calibration_force_n))
        object.__setattr__(self, 'amplifier_gain_c10',
                           require_positive('amplifier_gain_c10', self.amplifier_gain_c10))
        object.__setattr__(self, 'amplifier_offset_c11_v',
                           require_finite('amplifier_offset_c11_v', self.amplifier_offset_c11_v))
        object.__setattr__(self, 'min_electrostatic_force_n',
                           require_positive('min_electrostatic_force_n',
                                            self.min_electrostatic_force_n))
        object.__setattr__(self, 'force_filter_s',
                           require_non_negative('force_filter_s', self.force_filter_s))
        if self.calibration_electrostatic_force_n <= self.min_electrostatic_force_n:
            raise ValueError(
                'calibration_force_n must be below mechanical_force_n by more than '
                f'min_electrostatic_force_n, got calibration_force_n={self.calibration_force_n:g}, '
                f'mechanical_force_n={self.mechanical_force_n:g}, '
                f'min_electrostatic_force_n={self.min_electrostatic_force_n:g}')

    @property
    def calibration_electrostatic_force_n(self) -> float:
        """F_es at the calibration force, F_mech − calibration_force_n [N]."""
        return self.mechanical_force_n - self.calibration_force_n

    @property
    def amplifier(self) -> AmplifierCompensation:
        """The Eq. 18 compensation of these amplifier constants."""
        return AmplifierCompensation(self.amplifier_gain_c10, self.amplifier_offset_c11_v)


# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
NONLINEAR_PARAMS: tuple[ParamSpec, ...] = (
    *gain_specs('nonlinear controller', 0.6, 0.012, 0.0117, 0.00117),
    ParamSpec('calibration_force_n', 4.0, 'Force at which the gain factor sqrt(z/F) '
              'is normalised to 1 (the high-force set point the gains were tuned at)', 'N',
              min=0.0, max=100.0),
    ParamSpec('mechanical_force_n', 0.0, 'Force at 0 V (pre-tension) used to estimate '
              'F_es = F_mech - F_measured; 0 = from the film model', 'N', min=0.0, max=100.0),
    ParamSpec('min_electrostatic_force_n', 0.05, 'Floor of the F_es estimate, bounds '
              'the gain factor near 0 V', 'N', min=1e-6, max=100.0),
    ParamSpec('force_filter_s', 0.0, 'Low-pass on the F_es estimate feeding the factor; '
              '0 = none', 's', min=0.0, max=10.0),
)
"""The ``nonlinear`` law's tunables (unprefixed); the laws that carry its factor start from these."""


def nonlinear_settings(params: Mapping[str, Any], context: LawContext) -> NonlinearSettings:
    """The :class:`NonlinearSettings` among a law's values (F_mech 0 = the film model's)."""
    return NonlinearSettings(
        mechanical_force_n=params['mechanical_force_n'] or pretension_force_n(context.film),
        calibration_force_n=params['calibration_force_n'],
        amplifier_gain_c10=context.amplifier_gain_c10,
        amplifier_offset_c11_v=context.amplifier_offset_c11_v,
        min_electrostatic_force_n=params['min_electrostatic_force_n'],
        force_filter_s=params['force_filter_s'])


def checked_thickness(thickness: ThicknessModel | float) -> ThicknessModel:
    """``thickness`` as z(F_es): a callable as it is, a positive constant [m] as a constant function."""
    if callable(thickness):
        return thickness
    z = require_positive('thickness', thickness)
    return lambda _force_n: z


def checked_settings(settings: NonlinearSettings) -> NonlinearSettings:
    """``settings``, or ``ValueError`` if it is not a :class:`NonlinearSettings`."""
    if not isinstance(settings, NonlinearSettings):
        raise ValueError(f'settings must be a NonlinearSettings, got {type(settings).__name__}')
    return settings


class GainSchedule:
    """The factor g of Eqs. 16–17 at the present sample (module docstring).

    :meth:`update` takes each sample's measured force; the factor, its raw
    value, z and the F_es estimate then hold until the next.

    Args:
        settings: the factor's settings.
        thickness: z [m] as a function of F_es [N] (e.g. a
            :class:`~.film_model.ThicknessTable`) or a constant thickness.
    """

    __slots__ = ('_thickness', '_settings', '_raw_factor_cal', '_f_es_n', '_z_m', '_raw', '_factor',
                 '_measured_force_n')

    def __init__(self, settings: NonlinearSettings, thickness: ThicknessModel | float) -> None:
        self._thickness = checked_thickness(thickness)
        self._settings = checked_settings(settings)
        self._calibrate()
        self._measured_force_n = 0.0
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def settings(self) -> NonlinearSettings:
        """The factor's settings in use."""
        return self._settings

    @settings.setter
    def settings(self, settings: NonlinearSettings) -> None:
        self._settings = checked_settings(settings)
        self._calibrate()

    @property
    def thickness(self) -> ThicknessModel:
        """z(F_es) in use."""
        return self._thickness

    @thickness.setter
    def thickness(self, thickness: ThicknessModel | float) -> None:
        self._thickness = checked_thickness(thickness)
        self._calibrate()

    def reconfigure(self, settings: NonlinearSettings, thickness: ThicknessModel) -> bool:
        """Take ``settings`` and ``thickness``; True when either differs from the ones in use."""
        if thickness is not self._thickness:
            self._thickness = checked_thickness(thickness)
        elif settings == self._settings:
            return False
        self.settings = settings
        return True

    # ------------------------------------------------------------------ the factor
    @property
    def factor(self) -> float:
        """g, normalised to 1 at the calibration force [-]."""
        return self._factor

    @property
    def raw_factor(self) -> float:
        """√(z/F_es) [√(m/N)]."""
        return self._raw

    @property
    def thickness_m(self) -> float:
        """z at the F_es estimate [m]."""
        return self._z_m

    @property
    def electrostatic_force_n(self) -> float:
        """The F_es estimate (low-passed with ``force_filter_s``) [N]."""
        return self._f_es_n

    def reset(self) -> None:
        """The state at the calibration force: g = 1."""
        self._f_es_n = self._settings.calibration_electrostatic_force_n
        self._z_m = self._thickness(self._f_es_n)
        self._raw = self._raw_factor_cal
        self._factor = 1.0

    def update(self, measured_force_n: float, dt_s: float) -> None:
        """The factor at a sample's measured force [N]; ``dt_s`` = h [s], 0 seeds the low-pass."""
        self._measured_force_n = measured_force_n
        f_es = self._electrostatic_force_n(measured_force_n)
        tau_s = self._settings.force_filter_s
        if dt_s > 0.0 and tau_s > 0.0:
            f_es = self._f_es_n + dt_s / (tau_s + dt_s) * (f_es - self._f_es_n)
        self._f_es_n = f_es
        self._raw, self._z_m = self._raw_factor(f_es)
        self._factor = self._raw / self._raw_factor_cal

    def refresh(self) -> None:
        """The factor again at the last measured force, with the settings and thickness in use."""
        self.update(self._measured_force_n, 0.0)

    def factor_at(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass; the state is not changed.

        Returns:
            (normalised factor [-], raw factor √(z/F_es) [√(m/N)], z [m],
            F_es estimate [N]).
        """
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        f_es = self._electrostatic_force_n(measured_force_n)
        raw, z = self._raw_factor(f_es)
        return raw / self._raw_factor_cal, raw, z, f_es

    # ---------------------------------------------------------------- internals
    def _calibrate(self) -> None:
        self._raw_factor_cal = self._raw_factor(self._settings.calibration_electrostatic_force_n)[0]

    def _electrostatic_force_n(self, measured_force_n: float) -> float:
        s = self._settings
        return max(s.mechanical_force_n - measured_force_n, s.min_electrostatic_force_n)

    def _raw_factor(self, electrostatic_force_n: float) -> tuple[float, float]:
        z = self._thickness(electrostatic_force_n)
        return math.sqrt(z / electrostatic_force_n), z
