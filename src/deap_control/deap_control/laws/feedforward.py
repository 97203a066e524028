"""``feedforward``: the film model's inverse applied at once, plus a PID for what it misses.

The nonlinear law (Eqs. 16–19) makes the loop gain independent of the set
point, but it still reaches each level only as fast as its PID lets it. This
law applies the voltage the film model says the set point needs as soon as
the set point arrives, and leaves the PID only the model's error:

1. Model inverse. The load cell reads F = F_mech − F_es (pre-tension minus
   the electrostatic force, the nonlinear law's convention), so the set
   point F* needs F_es* = F_mech − F*. With Eq. 13, F_es = c V²/z
   (c = layers · x₀ ε_r ε₀), and the thickness z(F_es) of Eqs. 1 + 9 (the
   thickness table the nonlinear law already builds), the feedforward is

       V_ff = √(F_es* · z(F_es*) / c),

   from the film model the node uses (``film_params_file``, e.g. from
   identification). With ``creep_compensation_gain`` > 0 the creep the film's
   history adds (:mod:`.creep`, Figs. 10–11) is taken off F_es* first, so the
   feedforward holds the force while the film creeps.
2. Set-point shaping. A new set point is reached along a half-cosine in
   force of ``transition_time_s``: every step then takes the same time,
   whatever the voltage step (the HV driver slews V_sig at 20 V/s; at the
   1 kHz loop a 0.3 N step at 4.3 N needs 1.2 kV, at 2.8 N 0.5 kV).
3. The PID of the nonlinear law (its gain factor √(z/F_es) and the Eq. 18
   map: a correction q adds 1000 · g · q to V_kv, Eq. 19) acts on the error
   against the shaped set point passed through ``reference_lowpass_hz``, the
   first-order low-pass the node puts on the measured force, after a lag of
   ``reference_lag_s`` for the amplifier and the loop delay: with an exact
   model the measurement follows that reference, the error stays near zero
   during a step and the PID does not fight the feedforward.

The command is V_Nsig = (V_ff + 1000 g q − C₁₁)/C₁₀ (Eqs. 12, 18).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from deap_common.checks import require_non_negative
from deap_common.params import ParamSpec

from .base import LawContext
from .creep import CREEP_GAIN_SPEC, CreepCompensatedController, CreepPredictor, creep_kernel
from .film_model import FilmInverse
from .filters import FirstOrderLowPass
from .limits import OutputLimits
from .nonlinear import NONLINEAR_PARAMS, NonlinearSettings, nonlinear_settings, relabelled
from .pid import PidGains, gains_from_params


class FeedforwardController(CreepCompensatedController):
    """Model-inverse feedforward plus the nonlinear law's PID (module docstring).

    Args:
        gains, settings, thickness, limits, film, predictor: as
            :class:`~.creep.CreepCompensatedController` (``predictor.gain`` is
            the creep compensation of the feedforward).
        transition_time_s: time to move the feedforward to a new set point [s]; 0 = at once.
        reference_lowpass_hz: cut-off of the low-pass between the shaped set
            point and the PID's reference [Hz]; 0 = none.
    """

    controller_type = 'feedforward'

    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return FEEDFORWARD_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> 'FeedforwardController':
        return cls(gains_from_params(params), nonlinear_settings(params, context), context.thickness,
                   context.limits, film=FilmInverse(context.film, context.thickness),
                   predictor=CreepPredictor(creep_kernel(context.film), params['creep_compensation_gain']),
                   transition_time_s=params['transition_time_s'],
                   reference_lowpass_hz=params['reference_lowpass_hz'],
                   reference_lag_s=params['reference_lag_s'],
                   integral_hold_s=params['integral_hold_s'])

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """As the nonlinear law's; a new shaping applies from the next set point change."""
        self._transition_s = require_non_negative('transition_time_s', params['transition_time_s'])
        self._integral_hold_s = require_non_negative('integral_hold_s', params['integral_hold_s'])
        self._reference.cutoff_hz = params['reference_lowpass_hz']
        self._lag.cutoff_hz = self._lag_cutoff_hz(params['reference_lag_s'])
        super().configure(params, context)

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness,
                 limits: OutputLimits | None = None, *, film: FilmInverse, predictor: CreepPredictor,
                 transition_time_s: float = 0.08, reference_lowpass_hz: float = 3.0,
                 reference_lag_s: float = 0.0, integral_hold_s: float = 0.15) -> None:
        self._transition_s = require_non_negative('transition_time_s', transition_time_s)
        self._integral_hold_s = require_non_negative('integral_hold_s', integral_hold_s)
        self._reference = FirstOrderLowPass(reference_lowpass_hz)
        self._lag = FirstOrderLowPass(self._lag_cutoff_hz(reference_lag_s))
        self._from_n = self._to_n = self._shaped_n = self._reference_value_n = math.nan
        self._start_s = 0.0
        self._feedforward_v = 0.0
        super().__init__(gains, settings, thickness, limits, film=film, predictor=predictor)

    @property
    def feedforward_v(self) -> float:
        """V_ff of the last step, the model's high voltage for the shaped set point [V]."""
        return self._feedforward_v

    @property
    def shaped_setpoint_n(self) -> float:
        """The set point along its transition at the last step [N]."""
        return self._shaped_n

    def reset(self, command_v: float | None = None) -> None:
        """As :meth:`PidController.reset`; the next step starts a transition from the force it measures."""
        super().reset(command_v)
        self._to_n = math.nan
        self._reference.reset()
        self._lag.reset()

    # ---------------------------------------------------------------- internals
    @staticmethod
    def _lag_cutoff_hz(lag_s: float) -> float:
        lag_s = require_non_negative('reference_lag_s', lag_s)
        return 1.0 / (2.0 * math.pi * lag_s) if lag_s > 0.0 else 0.0

    def _prepare(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> None:
        if self._to_n != self._to_n:           # first step: start from where the film is
            self._from_n = self._shaped_n = measured_force_n
            self._to_n, self._start_s = setpoint_n, stamp_s
        elif setpoint_n != self._to_n:         # a new set point: from wherever the transition is
            self._from_n, self._to_n, self._start_s = self._shaped_n, setpoint_n, stamp_s
        period = self._transition_s
        into = (stamp_s - self._start_s) / period if period > 0.0 else 1.0
        if into >= 1.0:
            shaped = self._to_n
        elif into <= 0.0:
            shaped = self._from_n
        else:
            shaped = self._from_n + (self._to_n - self._from_n) * 0.5 * (1.0 - math.cos(math.pi * into))
        self._shaped_n = shaped
        self._reference_value_n = self._reference.update(self._lag.update(shaped, stamp_s), stamp_s)
        self._derivative_offset_n = self._reference_value_n      # D on the error, not the measurement
        self._integrating = stamp_s - self._start_s >= self._integral_hold_s
        target_n = self._settings.mechanical_force_n - shaped - self._predictor.history_drop_n
        self._feedforward_v = self._film.high_voltage_for_force_v(target_n)

    def _reference_n(self, setpoint_n: float, stamp_s: float) -> float:
        return self._reference_value_n

    def _high_voltage_v(self, pid_output_v: float) -> float:
        return self._feedforward_v + 1000.0 * self._factor * pid_output_v

    def _pid_output_for_v(self, high_voltage_v: float) -> float:
        return (high_voltage_v - self._feedforward_v) / (1000.0 * self._factor)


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
