"""``feedforward``: the film model's inverse applied at once, plus a PID for what it misses.

The nonlinear law (Eqs. 16–19) makes the loop gain independent of the set
point, but it still reaches each level only as fast as its PID lets it. This
law applies the voltage the film model says the set point needs as soon as
the set point arrives, and leaves the PID only the model's error:

1. Model inverse (:class:`~.film_model.FilmInverse`). The load cell reads
   F = F_mech − F_es (pre-tension minus the electrostatic force, the
   nonlinear law's convention), so the set point F* needs F_es* = F_mech − F*.
   With Eq. 13, F_es = c V²/z (c = layers · x₀ ε_r ε₀), and the thickness
   z(F_es) of Eqs. 1 + 9 (the nonlinear law's thickness table), the
   feedforward is

       V_ff = √(F_es* · z(F_es*) / c),

   from the film model the node uses (``film_params_file``, e.g. from
   identification). With ``creep_compensation_gain`` > 0 the creep the film's
   history adds (:class:`~.creep_compensation.CreepPredictor`, Figs. 10–11)
   is taken off F_es* first, so the feedforward holds the force while the
   film creeps.
2. Set-point shaping (:class:`~.setpoint_shaping.SetpointShaper`): a
   half-cosine in force of ``transition_time_s`` to each new set point, so
   every step takes the same time whatever its voltage step.
3. The PID of the nonlinear law (its gain factor √(z/F_es),
   :class:`~.gain_schedule.GainSchedule`, and the Eq. 18 map: a correction q
   adds 1000 · g · q to V_kv, Eq. 19) acts on the error against the shaped
   set point passed through ``reference_lag_s`` (the amplifier and the loop
   delay) and ``reference_lowpass_hz`` (the node's measurement low-pass):
   with an exact model the measurement follows that reference, the error
   stays near zero during a step and the PID does not fight the
   feedforward. Its derivative acts on that error (the reference is smooth:
   no kick), and its integral holds still for ``integral_hold_s`` after a
   set-point change (the feedforward moves the force; the integral takes out
   the model error after).

The command is V_Nsig = (V_ff + 1000 g q − C₁₁)/C₁₀ (Eqs. 12, 18).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deap_common.checks import require_non_negative
from deap_common.params import ParamSpec

from .amplifier import HIGH_VOLTAGE_PER_V
from .base import ControlLaw, ControlOutput, LawContext
from .creep_compensation import CREEP_GAIN_SPEC, CreepPredictor
from .film_model import FilmInverse, ThicknessModel
from .gain_schedule import NONLINEAR_PARAMS, NonlinearSettings
from .law_parts import (
    NonlinearParts,
    checked_film,
    checked_predictor,
    creep_arguments,
    finite_sample,
    nonlinear_arguments,
)
from .limits import OutputLimits
from .pid_core import PidGains, relabelled
from .setpoint_shaping import SetpointShaper

__all__ = ['FEEDFORWARD_PARAMS', 'FeedforwardController']

# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
FEEDFORWARD_PARAMS: tuple[ParamSpec, ...] = (
    *relabelled(NONLINEAR_PARAMS, 'nonlinear controller', 'feedforward law\'s PID'),
    CREEP_GAIN_SPEC,
    ParamSpec('transition_time_s', 0.08, 'The feedforward moves to a new set point along a '
              'half-cosine in force of this length (the same time for every step); 0 = at once',
              's', min=0.0, max=10.0),
    ParamSpec('reference_lowpass_hz', 3.0, 'Cut-off of the low-pass between the shaped set point '
              'and the PID\'s reference; set it to measurement_lowpass_hz; 0 = none', 'Hz',
              min=0.0, max=500.0),
    ParamSpec('reference_lag_s', 0.013, 'Time constant of a first-order lag in the PID\'s reference '
              'for the actuator path (amplifier lag 10 ms, loop delay); 0 = none', 's',
              min=0.0, max=10.0),
    ParamSpec('integral_hold_s', 0.15, 'The integral holds still for this long after a set-point '
              'change (the feedforward moves the force; the integral takes out the model error '
              'after); 0 = never held', 's', min=0.0, max=10.0),
)
"""The ``feedforward`` law's tunables."""


class FeedforwardController(ControlLaw):
    """Model-inverse feedforward plus the nonlinear law's PID (module docstring).

    Its PID core, clock, limits, factor and amplifier compensation are a
    :class:`~.law_parts.NonlinearParts`, as the nonlinear law's.

    Args:
        gains, settings, thickness, limits: as :class:`~.nonlinear.NonlinearController`.
        film: the film inverse (Eq. 13 both ways) of the model the kernel is from.
        predictor: the creep predictor; ``predictor.gain`` is the creep
            compensation of the feedforward.
        transition_time_s: time to move the feedforward to a new set point [s]; 0 = at once.
        reference_lowpass_hz: cut-off of the low-pass between the shaped set
            point and the PID's reference [Hz]; 0 = none.
        reference_lag_s: time constant of the lag in the PID's reference [s]; 0 = none.
        integral_hold_s: the integral holds still this long after a set-point change [s].
    """

    controller_type = 'feedforward'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return FEEDFORWARD_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> FeedforwardController:
        return cls(*nonlinear_arguments(params, context), **creep_arguments(params, context),
                   transition_time_s=params['transition_time_s'],
                   reference_lowpass_hz=params['reference_lowpass_hz'],
                   reference_lag_s=params['reference_lag_s'],
                   integral_hold_s=params['integral_hold_s'])

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """As the nonlinear law's; a new shaping applies from the next set-point change."""
        self._shaper.transition_time_s = params['transition_time_s']
        self._integral_hold_s = require_non_negative('integral_hold_s', params['integral_hold_s'])
        self._shaper.set_reference(params['reference_lowpass_hz'], params['reference_lag_s'])
        self._predictor.gain = params['creep_compensation_gain']
        self._parts.configure(params, context, self._pid_output_v)

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness: ThicknessModel | float,
                 limits: OutputLimits | None = None, *, film: FilmInverse, predictor: CreepPredictor,
                 transition_time_s: float = 0.08, reference_lowpass_hz: float = 3.0,
                 reference_lag_s: float = 0.0, integral_hold_s: float = 0.15) -> None:
        transition_time_s = require_non_negative('transition_time_s', transition_time_s)
        self._integral_hold_s = require_non_negative('integral_hold_s', integral_hold_s)
        self._shaper = SetpointShaper(transition_time_s, reference_lowpass_hz, reference_lag_s)
        self._feedforward_v = 0.0
        self._film = checked_film(film)
        self._predictor = checked_predictor(predictor)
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
    def predictor(self) -> CreepPredictor:
        """The creep predictor (kernel and gain)."""
        return self._predictor

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._parts.last_output

    @property
    def feedforward_v(self) -> float:
        """V_ff of the last step, the model's high voltage for the shaped set point [V]."""
        return self._feedforward_v

    @property
    def shaped_setpoint_n(self) -> float:
        """The set point along its transition at the last step [N]."""
        return self._shaper.shaped_n

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live; the integral is re-initialised so that the command does not jump."""
        self._parts.set_gains(gains, self._pid_output_v)

    def set_settings(self, settings: NonlinearSettings) -> None:
        """Change the factor's settings live; bumpless, as :meth:`set_gains`."""
        self._parts.set_settings(settings, self._pid_output_v)

    def set_thickness(self, thickness: ThicknessModel | float) -> None:
        """Change the factor's thickness model live; bumpless, as :meth:`set_gains`."""
        self._parts.set_thickness(thickness, self._pid_output_v)

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._parts.set_limits(limits)

    def gain_factor(self, measured_force_n: float) -> tuple[float, float, float, float]:
        """The factor for a measured force, without the low-pass (as the nonlinear law's)."""
        return self._parts.schedule.factor_at(measured_force_n)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state; the next step starts a transition from the force it measures."""
        self._parts.reset(command_v)
        self._predictor.reset(self._parts.held_force_n(self._film))   # the film relaxed at that command
        self._shaper.reset()

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output (as ``pid``'s).

        ``error_n`` is taken against the PID's reference, not the set point.
        """
        setpoint_n, measured_force_n, stamp_s = finite_sample(setpoint_n, measured_force_n, stamp_s)
        parts, predictor, shaper, film = self._parts, self._predictor, self._shaper, self._film
        schedule = parts.schedule
        predictor.advance(stamp_s)                                   # the creep up to this sample
        shaped_n = shaper.update(setpoint_n, measured_force_n, stamp_s)         # the half-cosine
        target_n = schedule.settings.mechanical_force_n - shaped_n - predictor.history_drop_n  # F_es*
        self._feedforward_v = film.high_voltage_for_force_v(target_n)          # V_ff, Eq. 13
        error_n = measured_force_n - shaper.reference_n              # against the lagged reference
        dt_s = parts.period_s(stamp_s)
        if dt_s is None:                                             # the stamp does not advance:
            predictor.apply(parts.applied_force_n(film, parts.last_output.command_v))   # the last command
            return parts.last_output

        schedule.update(measured_force_n, dt_s)                      # g of Eqs. 16-17
        integrating = stamp_s - shaper.change_stamp_s >= self._integral_hold_s
        # Eq. 11, D on the error; without a period, continuing from the last command
        p_v, d_v, pid_output_v = parts.pid_terms(error_n, error_n, dt_s, self._pid_output_v, integrating)
        high_voltage_v = self._feedforward_v + HIGH_VOLTAGE_PER_V * schedule.factor * pid_output_v
        unlimited_v = parts.amplifier.command_v(high_voltage_v)                 # Eq. 18
        command_v, saturated = parts.limit(unlimited_v, pid_output_v, dt_s, self._pid_output_v)
        output = parts.accept(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                              p_v, d_v, command_v, saturated)
        predictor.apply(parts.applied_force_n(film, command_v))     # held until the next sample
        return output

    # ---------------------------------------------------------------- internals
    def _pid_output_v(self, command_v: float) -> float:
        """The PID output q that gives ``command_v`` at the present factor and feedforward."""
        parts = self._parts
        return ((parts.amplifier.high_voltage_v(command_v) - self._feedforward_v)
                / (HIGH_VOLTAGE_PER_V * parts.schedule.factor))
