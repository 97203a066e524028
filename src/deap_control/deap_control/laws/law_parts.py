"""The plumbing the four laws share: the PID of Eq. 11 with its clock, limits and bumpless start.

Every law of this package runs the same frame around its own map from the
PID output to the command (the law's physics):

1. the sample's values must be finite (:func:`finite_sample`);
2. h from the stamps (:class:`~.sample_clock.SampleClock`); a stamp that
   does not advance holds the last output;
3. the terms of Eq. 11 (:class:`~.pid_core.PidCore`); on a step without a
   period the integral is set so that the output continues from the last
   command, mapped back to a PID output by the law (bumpless);
4. the law maps the PID output q to an unlimited command;
5. the limits (:class:`~.limits.OutputLimits`), and on a limited step the
   back-calculation of the integral against the applied command, again
   mapped back to a PID output by the law;
6. the :class:`~.base.ControlOutput` of the step, remembered.

:class:`PidParts` holds the parts of steps 2, 3, 5 and 6, and the state that
goes with them (last command, last output); the ``pid`` law holds one, with
the identity as its map (V_sig is the PID output, Eq. 11).
:class:`NonlinearParts` adds the gain factor of Eqs. 16–17
(:class:`~.gain_schedule.GainSchedule`) and the amplifier compensation of
Eq. 18 (:class:`~.amplifier.AmplifierCompensation`), and their live
changes; the ``nonlinear``, ``creep_compensated`` and ``feedforward`` laws
each hold one. A law hands its inverse map, command → PID output, to the
methods that re-initialise or track the integral (``to_pid_output``); the
forward map stays in the law's own :meth:`~.base.ControlLaw.update`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from deap_common.checks import require_finite

from .amplifier import AmplifierCompensation
from .base import ControlOutput, LawContext
from .creep_compensation import CreepPredictor, creep_kernel
from .film_model import FilmInverse, ThicknessModel
from .gain_schedule import GainSchedule, NonlinearSettings, nonlinear_settings
from .limits import SATURATION_TOLERANCE_V, OutputLimits, checked_limits
from .pid_core import PidCore, PidGains, gains_from_params
from .sample_clock import SampleClock

CommandMap = Callable[[float], float]
"""A law's map from a command [V] back to the PID output q that gives it [V]."""


def same_output(command_v: float) -> float:
    """The ``pid`` law's map: V_sig is the PID output itself (Eq. 11) [V]."""
    return command_v


def finite_sample(setpoint_n: float, measured_force_n: float,
                  stamp_s: float) -> tuple[float, float, float]:
    """A step's set point [N], measured force [N] and stamp [s] as floats.

    Raises:
        ValueError: one is NaN or infinite (the first such is named); nothing has changed yet.
    """
    return (require_finite('setpoint_n', setpoint_n), require_finite('measured_force_n', measured_force_n),
            require_finite('stamp_s', stamp_s))


def nonlinear_arguments(params: Mapping[str, Any], context: LawContext
                        ) -> tuple[PidGains, NonlinearSettings, ThicknessModel, OutputLimits]:
    """The gains, settings, thickness and limits of a law built on the factor of Eqs. 16–17, from its values."""
    return gains_from_params(params), nonlinear_settings(params, context), context.thickness, context.limits


def creep_arguments(params: Mapping[str, Any], context: LawContext) -> dict[str, Any]:
    """``film`` (Eq. 13 both ways) and ``predictor`` (Figs. 10–11) of a law that predicts the creep."""
    return {'film': FilmInverse(context.film, context.thickness),
            'predictor': CreepPredictor(creep_kernel(context.film), params['creep_compensation_gain'])}


def checked_film(film: FilmInverse) -> FilmInverse:
    """``film``, or ``ValueError`` if it is not a :class:`~.film_model.FilmInverse`."""
    if not isinstance(film, FilmInverse):
        raise ValueError(f'film must be a FilmInverse, got {type(film).__name__}')
    return film


def checked_predictor(predictor: CreepPredictor) -> CreepPredictor:
    """``predictor``, or ``ValueError`` if it is not a :class:`~.creep_compensation.CreepPredictor`."""
    if not isinstance(predictor, CreepPredictor):
        raise ValueError(f'predictor must be a CreepPredictor, got {type(predictor).__name__}')
    return predictor


class PidParts:
    """The PID of Eq. 11, the sample clock, the limits, the last command and output (module docstring).

    Args:
        gains: the gains of Eq. 11.
        limits: limits on the command [V]; None for 0–10 V.
    """

    __slots__ = ('pid', 'clock', 'limits', 'last_command_v', 'last_output')

    def __init__(self, gains: PidGains, limits: OutputLimits | None) -> None:
        self.pid = PidCore(gains)
        self.limits = OutputLimits() if limits is None else checked_limits(limits)
        self.clock = SampleClock()
        self.last_command_v: float | None = None
        self.last_output: ControlOutput | None = None

    # ------------------------------------------------------------------ settings
    def configure(self, params: Mapping[str, Any], context: LawContext,
                  to_pid_output: CommandMap = same_output) -> None:
        """New gains (checked first) and limits, bumplessly (:meth:`set_gains`)."""
        gains = gains_from_params(params)
        self.set_limits(context.limits)
        if gains != self.pid.gains:
            self.set_gains(gains, to_pid_output)

    def set_gains(self, gains: PidGains, to_pid_output: CommandMap = same_output) -> None:
        """New gains; the integral is re-initialised so that they reproduce the last command."""
        self.pid.gains = gains
        self.rebase(to_pid_output)

    def set_limits(self, limits: OutputLimits) -> None:
        """New output limits; the next step respects them."""
        self.limits = checked_limits(limits)

    def rebase(self, to_pid_output: CommandMap = same_output) -> None:
        """After a step: the integral such that the present gains and map reproduce the last command."""
        if self.last_output is not None:
            self.pid.rebase(to_pid_output(self.last_command_v))

    def reset(self, command_v: float | None) -> None:
        """Forget the state; with ``command_v`` (checked finite), the next step continues from it."""
        if command_v is not None:
            command_v = require_finite('command_v', command_v)
        self.last_command_v = command_v
        self.last_output = None
        self.pid.reset()
        self.clock.reset()

    # ---------------------------------------------------------------- the step
    def period_s(self, stamp_s: float) -> float | None:
        """h of a step on the sample stamped ``stamp_s`` [s]; None holds the last output (:mod:`.sample_clock`)."""
        return self.clock.period_s(stamp_s, self.limits.max_dt_s)

    def pid_terms(self, error_n: float, derivative_input_n: float, dt_s: float,
                  to_pid_output: CommandMap = same_output, integrate: bool = True) -> tuple[float, float, float]:
        """P, D and the PID output q = P + I + D of Eq. 11 [V] (:meth:`~.pid_core.PidCore.step`).

        On a step without a period after a command (the first after
        ``reset(command_v=...)``, or after a gap), the integral is first set
        so that q gives that command, clamped to the limits (bumpless).
        """
        pid = self.pid
        p_v, d_v = pid.step(error_n, derivative_input_n, dt_s, integrate)
        last_command_v = self.last_command_v
        if dt_s == 0.0 and last_command_v is not None:              # no period: continue from the command
            pid.hold(to_pid_output(self.limits.apply(last_command_v, None, 0.0)), p_v)
        return p_v, d_v, p_v + pid.integral_v + d_v

    def limit(self, unlimited_v: float, pid_output_v: float, dt_s: float,
              to_pid_output: CommandMap = same_output) -> tuple[float, bool]:
        """The command within the limits [V], and whether they changed it; if so, the integral
        tracks the applied command (back-calculation, :meth:`~.pid_core.PidCore.track`)."""
        command_v = self.limits.apply(unlimited_v, self.last_command_v, dt_s)
        saturated = abs(command_v - unlimited_v) > SATURATION_TOLERANCE_V
        if saturated:
            self.pid.track(to_pid_output(command_v), pid_output_v, dt_s)    # anti-windup
        return command_v, saturated

    def accept(self, controller_type: str, stamp_s: float, setpoint_n: float, measured_force_n: float,
               error_n: float, p_v: float, d_v: float, command_v: float, saturated: bool) -> ControlOutput:
        """The step's output (no gain factor: 1, the estimates NaN), remembered with its stamp and command."""
        return self.remember(ControlOutput(controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                                           p_v, self.pid.integral_v, d_v, 1.0, math.nan, math.nan, math.nan,
                                           command_v, saturated))

    def remember(self, output: ControlOutput) -> ControlOutput:
        """``output`` as the last step's: its stamp, its command; returned as it is."""
        self.clock.accept(output.stamp_s)
        self.last_command_v = output.command_v
        self.last_output = output
        return output


class NonlinearParts(PidParts):
    """:class:`PidParts` plus the gain factor of Eqs. 16–17 and the compensation of Eq. 18.

    Args:
        gains: the gains of Eq. 11, as the standard PID's at the calibration force.
        settings: the factor's and the amplifier's settings.
        thickness: z [m] as a function of F_es [N], or a constant thickness.
        limits: limits on the command V_Nsig [V]; None for 0–10 V.
    """

    __slots__ = ('schedule', 'amplifier')

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness: ThicknessModel | float,
                 limits: OutputLimits | None) -> None:
        self.schedule = GainSchedule(settings, thickness)
        self.amplifier: AmplifierCompensation = settings.amplifier
        super().__init__(gains, limits)

    # ------------------------------------------------------------------ settings
    def configure(self, params: Mapping[str, Any], context: LawContext,
                  to_pid_output: CommandMap = same_output) -> None:
        """New limits, settings, thickness model and gains, in that order, bumplessly."""
        self.set_limits(context.limits)
        if self.schedule.reconfigure(nonlinear_settings(params, context), context.thickness):
            self.rescheduled(to_pid_output)
        gains = gains_from_params(params)
        if gains != self.pid.gains:
            self.set_gains(gains, to_pid_output)

    def set_settings(self, settings: NonlinearSettings, to_pid_output: CommandMap) -> None:
        """New settings of the factor and the amplifier, bumplessly (:meth:`rescheduled`)."""
        self.schedule.settings = settings
        self.rescheduled(to_pid_output)

    def set_thickness(self, thickness: ThicknessModel | float, to_pid_output: CommandMap) -> None:
        """A new thickness model z(F_es), bumplessly (:meth:`rescheduled`)."""
        self.schedule.thickness = thickness
        self.rescheduled(to_pid_output)

    def rescheduled(self, to_pid_output: CommandMap) -> None:
        """After new settings or thickness: the amplifier of Eq. 18 and, after a step, the factor at
        the last sample again, then the integral that reproduces the last command (:meth:`rebase`)."""
        self.amplifier = self.schedule.settings.amplifier
        if self.last_output is not None:
            self.schedule.refresh()
            self.rebase(to_pid_output)

    def reset(self, command_v: float | None) -> None:
        """As :meth:`PidParts.reset`, and the factor back at the calibration force (g = 1)."""
        super().reset(command_v)
        self.schedule.reset()

    # ---------------------------------------------------------------- the step
    def applied_force_n(self, film: FilmInverse, command_v: float) -> float:
        """x = c V_kv²/z of a command, V_kv through Eq. 12, at the present z (Eq. 13) [N]."""
        return film.applied_force_n(self.amplifier.high_voltage_v(command_v), self.schedule.thickness_m)

    def held_force_n(self, film: FilmInverse) -> float:
        """x of the last command (after a reset: the one it was given, 0 V_sig if none) [N]."""
        held_v = self.last_command_v
        return self.applied_force_n(film, held_v if held_v is not None else 0.0)

    def accept(self, controller_type: str, stamp_s: float, setpoint_n: float, measured_force_n: float,
               error_n: float, p_v: float, d_v: float, command_v: float, saturated: bool) -> ControlOutput:
        """The step's output with the factor, z and the F_es estimate of this sample, remembered."""
        schedule = self.schedule
        return self.remember(ControlOutput(controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                                           p_v, self.pid.integral_v, d_v, schedule.factor, schedule.raw_factor,
                                           schedule.thickness_m, schedule.electrostatic_force_n,
                                           command_v, saturated))
