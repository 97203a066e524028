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

from deap_common.checks import require_finite
from deap_common.params import ParamSpec

from .amplifier import HIGH_VOLTAGE_PER_V
from .base import ControlLaw, ControlOutput, LawContext
from .film_model import ThicknessModel, ThicknessTable
from .gain_schedule import NONLINEAR_PARAMS, GainSchedule, NonlinearSettings, nonlinear_settings
from .limits import SATURATION_TOLERANCE_V, OutputLimits, checked_limits
from .pid_core import PidCore, PidGains, gains_from_params
from .sample_clock import SampleClock

__all__ = ['NONLINEAR_PARAMS', 'NonlinearController', 'NonlinearSettings', 'ThicknessModel',
           'ThicknessTable']


class NonlinearController(ControlLaw):
    """The PID of Eq. 11 with the gain factor and compensation of Eqs. 16–18 (module docstring).

    The ``nonlinear`` entry of the law group ``deap_control.laws``; its
    parameters are :data:`~.gain_schedule.NONLINEAR_PARAMS` under ``nonlinear.``.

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
        return cls(gains_from_params(params), nonlinear_settings(params, context), context.thickness,
                   context.limits)

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New gains, settings, thickness model and limits, bumplessly."""
        self.set_limits(context.limits)
        if self._schedule.reconfigure(nonlinear_settings(params, context), context.thickness):
            self._rescheduled()
        gains = gains_from_params(params)
        if gains != self._pid.gains:
            self.set_gains(gains)

    def __init__(self, gains: PidGains, settings: NonlinearSettings,
                 thickness: ThicknessModel | float, limits: OutputLimits | None = None) -> None:
        self._schedule = GainSchedule(settings, thickness)
        self._amplifier = settings.amplifier
        self._pid = PidCore(gains)
        self._limits = OutputLimits() if limits is None else checked_limits(limits)
        self._clock = SampleClock()
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def gains(self) -> PidGains:
        """The gains in use."""
        return self._pid.gains

    @property
    def settings(self) -> NonlinearSettings:
        """The factor's settings in use."""
        return self._schedule.settings

    @property
    def limits(self) -> OutputLimits:
        """The output limits in use."""
        return self._limits

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._last_output

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live; the integral is re-initialised so that the command does not jump."""
        self._pid.gains = gains
        self._rebase()

    def set_settings(self, settings: NonlinearSettings) -> None:
        """Change the settings live; bumpless, as :meth:`set_gains`."""
        self._schedule.settings = settings
        self._rescheduled()

    def set_thickness(self, thickness: ThicknessModel | float) -> None:
        """Change the thickness model live; bumpless, as :meth:`set_gains`."""
        self._schedule.thickness = thickness
        self._rescheduled()

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._limits = checked_limits(limits)

    def gain_factor(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass.

        Returns:
            (normalised factor [-], raw factor √(z/F_es) [√(m/N)], z [m],
            F_es estimate [N]).
        """
        return self._schedule.factor_at(measured_force_n)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state, the factor back at the calibration force (as ``pid``'s reset)."""
        if command_v is not None:
            command_v = require_finite('command_v', command_v)
        self._last_command_v: float | None = command_v
        self._last_output: ControlOutput | None = None
        self._pid.reset()
        self._clock.reset()
        self._schedule.reset()

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output (as ``pid``'s)."""
        setpoint_n = require_finite('setpoint_n', setpoint_n)
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        stamp_s = require_finite('stamp_s', stamp_s)
        error_n = measured_force_n - setpoint_n                      # Eq. 10, reverse acting
        limits = self._limits
        dt_s = self._clock.period_s(stamp_s, limits.max_dt_s)
        if dt_s is None:                                             # the stamp does not advance
            return self._last_output

        schedule = self._schedule
        schedule.update(measured_force_n, dt_s)                      # g of Eqs. 16-17
        pid = self._pid
        p_v, d_v = pid.step(error_n, measured_force_n, dt_s)        # Eq. 11, D on the measurement
        last_command_v = self._last_command_v
        if dt_s == 0.0 and last_command_v is not None:              # no period: continue from the command
            pid.hold(self._pid_output_v(limits.apply(last_command_v, None, 0.0)), p_v)
        pid_output_v = p_v + pid.integral_v + d_v

        high_voltage_v = HIGH_VOLTAGE_PER_V * schedule.factor * pid_output_v    # V_kv = 1000 g q
        unlimited_v = self._amplifier.command_v(high_voltage_v)                 # Eq. 18
        command_v = limits.apply(unlimited_v, last_command_v, dt_s)
        saturated = abs(command_v - unlimited_v) > SATURATION_TOLERANCE_V
        if saturated:
            pid.track(self._pid_output_v(command_v), pid_output_v, dt_s)         # anti-windup
        output = ControlOutput(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                               p_v, pid.integral_v, d_v, schedule.factor, schedule.raw_factor,
                               schedule.thickness_m, schedule.electrostatic_force_n,
                               command_v, saturated)
        self._clock.accept(stamp_s)
        self._last_command_v = command_v
        self._last_output = output
        return output

    # ---------------------------------------------------------------- internals
    def _pid_output_v(self, command_v: float) -> float:
        """The PID output q that gives ``command_v`` at the present factor (Eq. 18, 1000 g q inverted)."""
        return self._amplifier.high_voltage_v(command_v) / (HIGH_VOLTAGE_PER_V * self._schedule.factor)

    def _rebase(self) -> None:
        """Re-initialise the integral so that the present gains and factor reproduce the last command."""
        if self._last_output is not None:
            self._pid.rebase(self._pid_output_v(self._last_command_v))

    def _rescheduled(self) -> None:
        """After new settings or thickness: the factor at the last sample again, then :meth:`_rebase`."""
        self._amplifier = self._schedule.settings.amplifier
        if self._last_output is not None:
            self._schedule.refresh()
            self._rebase()
