"""``creep_compensated``: the nonlinear law plus a feed-forward of the film's viscoelastic creep.

The nonlinear law (Eqs. 16–19, :mod:`.nonlinear`) removes the creep of the
paper's Figs. 10–11 only through its integral term, which therefore drifts
for minutes after every step. This law runs the film model's hereditary
integral on the force it applies (:class:`~.creep_compensation.CreepPredictor`)
and so knows, before each step, the part of the drop the history adds, Δ.
The PID output q of the nonlinear law asks, through Eq. 19, for a drop
F_q = c V_q²/z with V_q = 1000 g q; the law applies instead the voltage
whose instantaneous force is F_q − Δ
(:class:`~.creep_compensation.CreepCompensation`):

    V_kv = sign(V_q) √(max(V_q² − Δ z/c, 0)),

so that the drop, creep included, is what the PID asked for and the
integral term no longer has to follow the creep. ``creep_compensation_gain``
scales Δ (1 = the film model's creep, 0 = the plain nonlinear law). The
kernel comes from the film model the node uses (``film_params_file``, e.g.
identified), whose Prony series and creep fraction are those of Figs. 5 and
10–11.

One step: the predictor moves to the sample's stamp and sets Δ z/c (z of the
factor as it stands, from the previous sample); the nonlinear law's step
follows, with V_kv corrected; the force the new command applies (Eq. 12,
then Eq. 13 at the new z) is handed to the predictor.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deap_common.checks import require_finite
from deap_common.params import ParamSpec

from .amplifier import HIGH_VOLTAGE_PER_V
from .base import ControlLaw, ControlOutput, LawContext
from .creep_compensation import CREEP_GAIN_SPEC, CreepCompensation, CreepPredictor, creep_kernel
from .film_model import FilmInverse, ThicknessModel
from .gain_schedule import NONLINEAR_PARAMS, GainSchedule, NonlinearSettings, nonlinear_settings
from .limits import SATURATION_TOLERANCE_V, OutputLimits, checked_limits
from .pid_core import PidCore, PidGains, gains_from_params, relabelled
from .sample_clock import SampleClock

__all__ = ['CREEP_COMPENSATED_PARAMS', 'CreepCompensatedController', 'CreepPredictor', 'creep_kernel']

# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
CREEP_COMPENSATED_PARAMS: tuple[ParamSpec, ...] = (
    *relabelled(NONLINEAR_PARAMS, 'nonlinear controller', 'creep-compensated controller'),
    CREEP_GAIN_SPEC,
)
"""The ``creep_compensated`` law's tunables: the nonlinear law's, and the creep gain."""


class CreepCompensatedController(ControlLaw):
    """The nonlinear law (Eqs. 16–19) with the creep feed-forward of the module docstring.

    Args:
        gains, settings, thickness, limits: as :class:`~.nonlinear.NonlinearController`.
        film: the film inverse (Eq. 13 both ways) of the model the kernel is from.
        predictor: the creep predictor (kernel and gain).
    """

    controller_type = 'creep_compensated'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return CREEP_COMPENSATED_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> CreepCompensatedController:
        return cls(gains_from_params(params), nonlinear_settings(params, context), context.thickness,
                   context.limits, film=FilmInverse(context.film, context.thickness),
                   predictor=CreepPredictor(creep_kernel(context.film), params['creep_compensation_gain']))

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New creep gain (from the next step), gains, settings, thickness and limits, bumplessly.

        A new film model (kernel) takes effect when the law is built again
        (the node's ``film_params_file`` is read at start-up only).
        """
        self._predictor.gain = params['creep_compensation_gain']
        self.set_limits(context.limits)
        if self._schedule.reconfigure(nonlinear_settings(params, context), context.thickness):
            self._rescheduled()
        gains = gains_from_params(params)
        if gains != self._pid.gains:
            self.set_gains(gains)

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness: ThicknessModel | float,
                 limits: OutputLimits | None = None, *, film: FilmInverse,
                 predictor: CreepPredictor) -> None:
        if not isinstance(film, FilmInverse):
            raise ValueError(f'film must be a FilmInverse, got {type(film).__name__}')
        if not isinstance(predictor, CreepPredictor):
            raise ValueError(f'predictor must be a CreepPredictor, got {type(predictor).__name__}')
        self._film = film
        self._predictor = predictor
        self._creep = CreepCompensation(film.electrostatic_coefficient)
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
    def predictor(self) -> CreepPredictor:
        """The creep predictor (kernel and gain)."""
        return self._predictor

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._last_output

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live; the integral is re-initialised so that the command does not jump."""
        self._pid.gains = gains
        self._rebase()

    def set_settings(self, settings: NonlinearSettings) -> None:
        """Change the factor's settings live; bumpless, as :meth:`set_gains`."""
        self._schedule.settings = settings
        self._rescheduled()

    def set_thickness(self, thickness: ThicknessModel | float) -> None:
        """Change the factor's thickness model live; bumpless, as :meth:`set_gains`."""
        self._schedule.thickness = thickness
        self._rescheduled()

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._limits = checked_limits(limits)

    def gain_factor(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass (as the nonlinear law's)."""
        return self._schedule.factor_at(measured_force_n)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state; the film is taken as relaxed at the given command (0 V_sig if None)."""
        if command_v is not None:
            command_v = require_finite('command_v', command_v)
        self._last_command_v: float | None = command_v
        self._last_output: ControlOutput | None = None
        self._pid.reset()
        self._clock.reset()
        self._schedule.reset()
        self._predictor.reset(self._applied_force_n(command_v if command_v is not None else 0.0))

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output (as ``pid``'s)."""
        setpoint_n = require_finite('setpoint_n', setpoint_n)
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        stamp_s = require_finite('stamp_s', stamp_s)
        predictor, schedule = self._predictor, self._schedule
        predictor.advance(stamp_s)                                   # the creep up to this sample
        self._creep.update(predictor.history_drop_n, schedule.thickness_m)   # Δ z/c
        error_n = measured_force_n - setpoint_n                      # Eq. 10, reverse acting
        limits = self._limits
        dt_s = self._clock.period_s(stamp_s, limits.max_dt_s)
        if dt_s is None:                                             # the stamp does not advance:
            predictor.apply(self._applied_force_n(self._last_output.command_v))   # the last command
            return self._last_output

        schedule.update(measured_force_n, dt_s)                      # g of Eqs. 16-17
        pid = self._pid
        p_v, d_v = pid.step(error_n, measured_force_n, dt_s)        # Eq. 11, D on the measurement
        last_command_v = self._last_command_v
        if dt_s == 0.0 and last_command_v is not None:              # no period: continue from the command
            pid.hold(self._pid_output_v(limits.apply(last_command_v, None, 0.0)), p_v)
        pid_output_v = p_v + pid.integral_v + d_v

        requested_v = HIGH_VOLTAGE_PER_V * schedule.factor * pid_output_v      # V_q = 1000 g q
        high_voltage_v = self._creep.high_voltage_v(requested_v)               # less the creep
        unlimited_v = self._amplifier.command_v(high_voltage_v)                # Eq. 18
        command_v = limits.apply(unlimited_v, last_command_v, dt_s)
        saturated = abs(command_v - unlimited_v) > SATURATION_TOLERANCE_V
        if saturated:
            pid.track(self._pid_output_v(command_v), pid_output_v, dt_s)        # anti-windup
        output = ControlOutput(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                               p_v, pid.integral_v, d_v, schedule.factor, schedule.raw_factor,
                               schedule.thickness_m, schedule.electrostatic_force_n,
                               command_v, saturated)
        self._clock.accept(stamp_s)
        self._last_command_v = command_v
        self._last_output = output
        predictor.apply(self._applied_force_n(command_v))            # held until the next sample
        return output

    # ---------------------------------------------------------------- internals
    def _applied_force_n(self, command_v: float) -> float:
        """x = c V_kv²/z of a command, through Eq. 12, at the present z [N]."""
        return self._film.applied_force_n(self._amplifier.high_voltage_v(command_v),
                                          self._schedule.thickness_m)

    def _pid_output_v(self, command_v: float) -> float:
        """The PID output q that gives ``command_v`` at the present factor and creep correction."""
        requested_v = self._creep.requested_high_voltage_v(self._amplifier.high_voltage_v(command_v))
        return requested_v / (HIGH_VOLTAGE_PER_V * self._schedule.factor)

    def _rebase(self) -> None:
        """Re-initialise the integral so that the present gains and maps reproduce the last command."""
        if self._last_output is not None:
            self._pid.rebase(self._pid_output_v(self._last_command_v))

    def _rescheduled(self) -> None:
        """After new settings or thickness: the factor at the last sample again, then :meth:`_rebase`."""
        self._amplifier = self._schedule.settings.amplifier
        if self._last_output is not None:
            self._schedule.refresh()
            self._rebase()
