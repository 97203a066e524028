"""``nonlinear``: the paper's proposed nonlinear force controller (Eqs. 16–19).

It is the PID of Eq. 11 (:class:`~.pid_core.PidCore`: same gains, same
error convention, same limits, anti-windup and dt handling as ``pid``) whose
output q is multiplied by the gain factor of Eqs. 16–17
(:class:`~.gain_schedule.GainSchedule`) and then compensated for the
amplifier's offset and gain (Eq. 18, :class:`~.amplifier.AmplifierCompensation`):

    g      = √(z / F_es) / √(z_cal / F_es,cal)                  (Eqs. 16–17)
    V_sig' = g · q
    V_Nsig = (V_sig' − C_11/1000) / (C_10/1000)                    (Eq. 18)

so that the amplifier (Eq. 12, V_kv = C_10 V_Nsig + C_11) puts out
V_kv = 1000 · V_sig' exactly. V_Nsig is the command sent to the amplifier.
With F_es = A V_kv²/z (Eq. 13, A = x_0 ε_r ε_0 per layer count) the
electrostatic force then follows the PID output linearly,
F_es = 1000 q √A / √(z_cal/F_es,cal) (Eq. 19): the loop gain no longer
depends on the operating point, so gains tuned at one set point hold at all.
Which force the factor takes (F_es, not the measured force) and its
normalisation to 1 at ``calibration_force_n``: :mod:`.gain_schedule`.

Two things keep equal gains from meaning an identical loop at the
calibration force: the Eq. 18 map (V_kv = 1000 V_sig') differs from the
standard PID's amplifier gain (V_kv = C_10 V_sig) by 1000/C_10 = 0.93, and an
inner loop. Because the factor is computed from the *measured* force, it
closes a fast inner loop: a rise of q raises V_kv, F_es rises, the measured
force falls, the factor falls. Linearised at (q_0, F_0), the PID core sees
the plant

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
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deap_common.params import ParamSpec

from .amplifier import HIGH_VOLTAGE_PER_V
from .base import ControlLaw, ControlOutput, LawContext
from .film_model import ThicknessModel, ThicknessTable
from .gain_schedule import NONLINEAR_PARAMS, NonlinearSettings
from .law_parts import NonlinearParts, finite_sample, nonlinear_arguments
from .limits import OutputLimits
from .pid_core import PidGains

__all__ = ['NONLINEAR_PARAMS', 'NonlinearController', 'NonlinearSettings', 'ThicknessModel',
           'ThicknessTable']


class NonlinearController(ControlLaw):
    """The PID of Eq. 11 with the gain factor and compensation of Eqs. 16–18 (module docstring).

    The ``nonlinear`` entry of the law group ``deap_control.laws``; its
    parameters are :data:`~.gain_schedule.NONLINEAR_PARAMS` under ``nonlinear.``.
    Its PID core, clock, limits, factor and amplifier compensation are a
    :class:`~.law_parts.NonlinearParts`.

    Args:
        gains: PID gains, with the same meaning as for the standard PID at
            the calibration force.
        settings: the factor's and the amplifier's settings.
        thickness: z [m] as a function of F_es [N] (e.g. :class:`~.film_model.ThicknessTable`)
            or a constant thickness.
        limits: limits on the command V_Nsig [V]; default 0–10 V.
    """

    controller_type = 'nonlinear'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return NONLINEAR_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> NonlinearController:
        return cls(*nonlinear_arguments(params, context))

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New gains, settings, thickness model and limits, bumplessly."""
        self._parts.configure(params, context, self._pid_output_v)

    def __init__(self, gains: PidGains, settings: NonlinearSettings,
                 thickness: ThicknessModel | float, limits: OutputLimits | None = None) -> None:
        self._parts = NonlinearParts(gains, settings, thickness, limits)
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def gains(self) -> PidGains:
        """The gains in use."""
        return self._parts.pid.gains

    @property
    def settings(self) -> NonlinearSettings:
        """The factor's settings in use."""
        return self._parts.schedule.settings

    @property
    def limits(self) -> OutputLimits:
        """The output limits in use."""
        return self._parts.limits

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._parts.last_output

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live; the integral is re-initialised so that the command does not jump."""
        self._parts.set_gains(gains, self._pid_output_v)

    def set_settings(self, settings: NonlinearSettings) -> None:
        """Change the settings live; bumpless, as :meth:`set_gains`."""
        self._parts.set_settings(settings, self._pid_output_v)

    def set_thickness(self, thickness: ThicknessModel | float) -> None:
        """Change the thickness model live; bumpless, as :meth:`set_gains`."""
        self._parts.set_thickness(thickness, self._pid_output_v)

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._parts.set_limits(limits)

    def gain_factor(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass.

        Returns:
            (normalised factor [-], raw factor √(z/F_es) [√(m/N)], z [m],
            F_es estimate [N]).
        """
        return self._parts.schedule.factor_at(measured_force_n)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state, the factor back at the calibration force (as ``pid``'s reset)."""
        self._parts.reset(command_v)

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output (as ``pid``'s)."""
        setpoint_n, measured_force_n, stamp_s = finite_sample(setpoint_n, measured_force_n, stamp_s)
        error_n = measured_force_n - setpoint_n                      # Eq. 10, reverse acting
        parts = self._parts
        dt_s = parts.period_s(stamp_s)
        if dt_s is None:                                             # the stamp does not advance
            return parts.last_output

        schedule = parts.schedule
        schedule.update(measured_force_n, dt_s)                      # g of Eqs. 16-17
        # Eq. 11, D on the measurement; without a period, continuing from the last command
        p_v, d_v, pid_output_v = parts.pid_terms(error_n, measured_force_n, dt_s, self._pid_output_v)
        high_voltage_v = HIGH_VOLTAGE_PER_V * schedule.factor * pid_output_v    # V_kv = 1000 g q
        unlimited_v = parts.amplifier.command_v(high_voltage_v)                 # Eq. 18
        command_v, saturated = parts.limit(unlimited_v, pid_output_v, dt_s, self._pid_output_v)
        return parts.accept(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                            p_v, d_v, command_v, saturated)

    # ---------------------------------------------------------------- internals
    def _pid_output_v(self, command_v: float) -> float:
        """The PID output q that gives ``command_v`` at the present factor (Eq. 18, 1000 g q inverted)."""
        parts = self._parts
        return parts.amplifier.high_voltage_v(command_v) / (HIGH_VOLTAGE_PER_V * parts.schedule.factor)
