"""The paper's proposed nonlinear force controller (Eqs. 16–19).

It is the PID of Eq. 11 (:class:`~.pid.PidController`, same gains, same
error convention, same limits, anti-windup and dt handling) whose output q
is multiplied by a gain factor and then compensated for the amplifier's
offset and gain:

    g      = √(z / F_es) / √(z_cal / F_es,cal)                  (Eqs. 16–17)
    V_sig' = g · q
    V_Nsig = (V_sig' − C_11/1000) / (C_10/1000)                    (Eq. 18)

so that the amplifier (Eq. 12, V_kv = C_10 V_Nsig + C_11) puts out
V_kv = 1000 · V_sig' exactly. V_Nsig is the command sent to the amplifier.
With F_es = A V_kv²/z (Eq. 13, A = x_0 ε_r ε_0 per layer count) the
electrostatic force then follows the PID output linearly,
F_es = 1000 q √A / √(z_cal/F_es,cal) (Eq. 19): the loop gain no longer
depends on the operating point, so gains tuned at one set point hold at all.

Which force F (physics decision of the project). Eq. 13's F is the
*electrostatic* force. On this bench the load cell measures the pre-tension
minus it, F_meas = F_mech − F_es, so the law estimates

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
normalised factor are reported. Two things keep equal gains from meaning an
identical loop there: the Eq. 18 map (V_kv = 1000 V_sig') differs from the
standard PID's amplifier gain (V_kv = C_10 V_sig) by 1000/C_10 = 0.93, and
the inner loop described next.

What "the same loop" can and cannot mean. Because the factor is computed
from the *measured* force, it closes a fast inner loop: a rise of q raises
V_kv, F_es rises, the measured force falls, the factor falls. Linearised at
(q_0, F_0), the PID core sees the plant

    δF_es/δq = (2 F_0/q_0) · G_a / (1 + G_a H),

with G_a the amplifier and H the load-cell path (driver low-pass, delay):
F_0/q_0 at low frequency (the algebraic relation of Eq. 19) but 2 F_0/q_0
above the corner of H (the factor frozen, V² acting alone). This gain does
not depend on the operating point — that is the point of the law — but its
shape differs from the standard PID's plant, so equal gains do not give an
identical loop even at the calibration force, whatever the normalisation
(checked in simulation). The project therefore tunes each law at the
calibration force on its own (§5.3: "the gains are tuned to optimise a
specific step response"), and the factor's normalisation to 1 there makes
the nonlinear law's gains the ones it applies at that force.
``force_filter_s`` > 0 slows the inner loop down; on the simulated bench it
makes the response less consistent, so the default is 0.

The thickness z comes from the film model (``deap_model``); the law takes
it as a function of the estimated electrostatic force (the state (F, z) the
paper schedules on), e.g. a :class:`ThicknessTable` from
:func:`deap_control.laws.film_model.thickness_table`, or as a constant.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from deap_common.checks import require_finite, require_non_negative, require_positive
from deap_model import pretension_force_n
from deap_common.params import ParamSpec

from .base import LawContext
from .limits import OutputLimits
from .pid import ControlOutput, PidController, PidGains, gain_specs, gains_from_params

ThicknessModel = Callable[[float], float]
"""z [m] of one film layer as a function of the electrostatic force F_es [N]."""


@dataclass(frozen=True)
class NonlinearSettings:
    """Settings of the gain factor and the Eq. 18 compensation.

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
"""The ``nonlinear`` law's tunables (unprefixed); laws built on it start from these."""


def relabelled(specs: tuple[ParamSpec, ...], old: str, new: str) -> tuple[ParamSpec, ...]:
    """``specs`` with ``old`` replaced by ``new`` in their descriptions (a derived law's own copy)."""
    return tuple(dataclasses.replace(spec, description=spec.description.replace(old, new))
                 for spec in specs)


def nonlinear_settings(params: Mapping[str, Any], context: LawContext) -> NonlinearSettings:
    """The :class:`NonlinearSettings` among a law's values (F_mech 0 = the film model's)."""
    return NonlinearSettings(
        mechanical_force_n=params['mechanical_force_n'] or pretension_force_n(context.film),
        calibration_force_n=params['calibration_force_n'],
        amplifier_gain_c10=context.amplifier_gain_c10,
        amplifier_offset_c11_v=context.amplifier_offset_c11_v,
        min_electrostatic_force_n=params['min_electrostatic_force_n'],
        force_filter_s=params['force_filter_s'])


class ThicknessTable:
    """z(F_es) by linear interpolation in a table computed from the film model.

    Build it once (e.g. from the model's equilibria over a voltage sweep);
    a call costs a bisection on Python lists, cheap enough for 1 kHz. Outside
    the table the end values are held.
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


class NonlinearController(PidController):
    """The PID of Eq. 11 with the gain factor and compensation of Eqs. 16–18.

    Args:
        gains: PID gains, with the same meaning as for the standard PID at
            the calibration force.
        settings: the factor's and the amplifier's settings.
        thickness: z [m] as a function of F_es [N] (e.g. :class:`ThicknessTable`)
            or a constant thickness.
        limits: limits on the command V_Nsig [V].
    """

    controller_type = 'nonlinear'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return NONLINEAR_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> 'NonlinearController':
        return cls(gains_from_params(params), nonlinear_settings(params, context), context.thickness,
                   context.limits)

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New gains, settings, thickness model and limits, bumplessly."""
        self.set_limits(context.limits)
        settings = nonlinear_settings(params, context)
        if context.thickness is not self._thickness:
            self._thickness = self._checked_thickness(context.thickness)
            settings_changed = True
        else:
            settings_changed = settings != self._settings
        if settings_changed:
            self.set_settings(settings)
        gains = gains_from_params(params)
        if gains != self._gains:
            self.set_gains(gains)

    def __init__(self, gains: PidGains, settings: NonlinearSettings,
                 thickness: ThicknessModel | float, limits: OutputLimits | None = None) -> None:
        self._thickness = self._checked_thickness(thickness)
        self._settings = self._checked_settings(settings)
        self._raw_factor_cal = self._raw_factor(settings.calibration_electrostatic_force_n)[0]
        super().__init__(gains, limits)

    @property
    def settings(self) -> NonlinearSettings:
        """The factor's settings in use."""
        return self._settings

    def set_settings(self, settings: NonlinearSettings) -> None:
        """Change the settings live; bumpless, as :meth:`set_gains`."""
        self._settings = self._checked_settings(settings)
        self._raw_factor_cal = self._raw_factor(settings.calibration_electrostatic_force_n)[0]
        if self._last_output is not None:
            self._schedule(self._last_measured_n, 0.0)
            self._rebase_integral()

    def set_thickness(self, thickness: ThicknessModel | float) -> None:
        """Change the thickness model live; bumpless, as :meth:`set_gains`."""
        self._thickness = self._checked_thickness(thickness)
        self.set_settings(self._settings)

    def gain_factor(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass.

        Returns:
            (normalised factor [-], raw factor √(z/F_es) [√(m/N)], z [m],
            F_es estimate [N]).
        """
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        f_es = self._estimate_electrostatic_force(measured_force_n)
        raw, z = self._raw_factor(f_es)
        return raw / self._raw_factor_cal, raw, z, f_es

    # ---------------------------------------------------------------- internals
    def _estimate_electrostatic_force(self, measured_force_n: float) -> float:
        s = self._settings
        return max(s.mechanical_force_n - measured_force_n, s.min_electrostatic_force_n)

    def _raw_factor(self, electrostatic_force_n: float) -> tuple[float, float]:
        z = self._thickness(electrostatic_force_n)
        return math.sqrt(z / electrostatic_force_n), z

    def _reset_schedule(self) -> None:
        self._f_es_n = self._settings.calibration_electrostatic_force_n
        self._z_m = self._thickness(self._f_es_n)
        self._raw = self._raw_factor_cal
        self._factor = 1.0

    def _schedule(self, measured_force_n: float, dt_s: float) -> None:
        f_es = self._estimate_electrostatic_force(measured_force_n)
        tau_s = self._settings.force_filter_s
        if dt_s > 0.0 and tau_s > 0.0:
            f_es = self._f_es_n + dt_s / (tau_s + dt_s) * (f_es - self._f_es_n)
        self._f_es_n = f_es
        self._raw, self._z_m = self._raw_factor(f_es)
        self._factor = self._raw / self._raw_factor_cal

    def _to_command(self, pid_output_v: float) -> float:
        s = self._settings
        return (self._high_voltage_v(pid_output_v) - s.amplifier_offset_c11_v) / s.amplifier_gain_c10

    def _to_pid_output(self, command_v: float) -> float:
        s = self._settings
        return self._pid_output_for_v(command_v * s.amplifier_gain_c10 + s.amplifier_offset_c11_v)

    # Hooks of the laws built on this one, in volts of high voltage V_kv.
    def _high_voltage_v(self, pid_output_v: float) -> float:
        """V_kv the law asks for: 1000 · g · q (Eqs. 16-18) [V]."""
        return 1000.0 * self._factor * pid_output_v

    def _pid_output_for_v(self, high_voltage_v: float) -> float:
        """Inverse of :meth:`_high_voltage_v` at the present schedule."""
        return high_voltage_v / (1000.0 * self._factor)

    def _make_output(self, setpoint_n: float, measured_force_n: float, error_n: float,
                     stamp_s: float, p_v: float, i_v: float, d_v: float, command_v: float,
                     saturated: bool) -> ControlOutput:
        return ControlOutput(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                             p_v, i_v, d_v, self._factor, self._raw, self._z_m, self._f_es_n,
                             command_v, saturated)

    @staticmethod
    def _checked_settings(settings: NonlinearSettings) -> NonlinearSettings:
        if not isinstance(settings, NonlinearSettings):
            raise ValueError(f'settings must be a NonlinearSettings, got {type(settings).__name__}')
        return settings

    @staticmethod
    def _checked_thickness(thickness: ThicknessModel | float) -> ThicknessModel:
        if callable(thickness):
            return thickness
        z = require_positive('thickness', thickness)
        return lambda _force_n: z
