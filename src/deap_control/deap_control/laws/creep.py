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

from deap_common.params import ParamSpec

from .amplifier import HIGH_VOLTAGE_PER_V
from .base import ControlLaw, ControlOutput, LawContext
from .creep_compensation import CREEP_GAIN_SPEC, CreepCompensation, CreepPredictor, creep_kernel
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

__all__ = ['CREEP_COMPENSATED_PARAMS', 'CreepCompensatedController', 'CreepPredictor', 'creep_kernel']

# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
CREEP_COMPENSATED_PARAMS: tuple[ParamSpec, ...] = (
    *relabelled(NONLINEAR_PARAMS, 'nonlinear controller', 'creep-compensated controller'),
    CREEP_GAIN_SPEC,
)
"""The ``creep_compensated`` law's tunables: the nonlinear law's, and the creep gain."""


class CreepCompensatedController(ControlLaw):
    """The nonlinear law (Eqs. 16–19) with the creep feed-forward of the module docstring.

    Its PID core, clock, limits, factor and amplifier compensation are a
    :class:`~.law_parts.NonlinearParts`, as the nonlinear law's.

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
        return cls(*nonlinear_arguments(params, context), **creep_arguments(params, context))

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New creep gain (from the next step), gains, settings, thickness and limits, bumplessly.

        A new film model (kernel) takes effect when the law is built again
        (the node's ``film_params_file`` is read at start-up only).
        """
        self._predictor.gain = params['creep_compensation_gain']
        self._parts.configure(params, context, self._pid_output_v)

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness: ThicknessModel | float,
                 limits: OutputLimits | None = None, *, film: FilmInverse,
                 predictor: CreepPredictor) -> None:
        self._film = checked_film(film)
        self._predictor = checked_predictor(predictor)
        self._creep = CreepCompensation(film.electrostatic_coefficient)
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
        """Forget all state; the film is taken as relaxed at the given command (0 V_sig if None)."""
        self._parts.reset(command_v)
        self._predictor.reset(self._parts.held_force_n(self._film))   # the film relaxed at that command

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output (as ``pid``'s)."""
        setpoint_n, measured_force_n, stamp_s = finite_sample(setpoint_n, measured_force_n, stamp_s)
        parts, predictor, film = self._parts, self._predictor, self._film
        schedule = parts.schedule
        predictor.advance(stamp_s)                                   # the creep up to this sample
        self._creep.update(predictor.history_drop_n, schedule.thickness_m)   # Δ z/c
        error_n = measured_force_n - setpoint_n                      # Eq. 10, reverse acting
        dt_s = parts.period_s(stamp_s)
        if dt_s is None:                                             # the stamp does not advance:
            predictor.apply(parts.applied_force_n(film, parts.last_output.command_v))   # the last command
            return parts.last_output

        schedule.update(measured_force_n, dt_s)                      # g of Eqs. 16-17
        # Eq. 11, D on the measurement; without a period, continuing from the last command
        p_v, d_v, pid_output_v = parts.pid_terms(error_n, measured_force_n, dt_s, self._pid_output_v)
        requested_v = HIGH_VOLTAGE_PER_V * schedule.factor * pid_output_v      # V_q = 1000 g q
        high_voltage_v = self._creep.high_voltage_v(requested_v)               # less the creep
        unlimited_v = parts.amplifier.command_v(high_voltage_v)                # Eq. 18
        command_v, saturated = parts.limit(unlimited_v, pid_output_v, dt_s, self._pid_output_v)
        output = parts.accept(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                              p_v, d_v, command_v, saturated)
        predictor.apply(parts.applied_force_n(film, command_v))     # held until the next sample
        return output

    # ---------------------------------------------------------------- internals
    def _pid_output_v(self, command_v: float) -> float:
        """The PID output q that gives ``command_v`` at the present factor and creep correction."""
        parts = self._parts
        requested_v = self._creep.requested_high_voltage_v(parts.amplifier.high_voltage_v(command_v))
        return requested_v / (HIGH_VOLTAGE_PER_V * parts.schedule.factor)
