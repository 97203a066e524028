"""``creep_compensated``: the nonlinear law plus a feed-forward of the film's viscoelastic creep.

What it compensates (the paper's Figs. 10–11). At a constant voltage the
force drop of the clamped film keeps growing for minutes: "after having
reached a low desired force (corresponding to high voltages), the controller
output has to slowly drift to guarantee a constant generated force". The
film model holds it as a quasi-linear viscoelastic creep of the Eq. 13 force
(:mod:`deap_model.viscoelastic`): the drop the load cell sees is

    y(t) = ∫ K(t − s) dx(s),   K(t) = 1 + κ (1 − Σ (g_i/Σg) e^(−t/τ_i)),

with x = c V²/z the instantaneous electrostatic force (Eq. 13), g_i, τ_i the
Prony series of the film's relaxation and κ its long-term creep fraction.
The nonlinear law (Eqs. 16–19) removes it only through its integral term,
which therefore drifts for minutes after every step.

This law runs the same hereditary integral on the force it applies
(:class:`CreepPredictor`, O(1) per sample) and so knows, before each step,
the part of the drop the history adds, Δ = y − x. The PID output q of the
nonlinear law asks, through Eq. 19, for a drop F_q = c V_q²/z with
V_q = 1000 g q; the law applies instead the voltage whose instantaneous
force is F_q − Δ:

    V_kv = sign(V_q) √(max(V_q² − Δ z/c, 0)),

so that the drop, creep included, is what the PID asked for and the
integral term no longer has to follow the creep. ``creep_compensation_gain``
scales Δ (1 = the film model's creep, 0 = the plain nonlinear law). The
kernel comes from the film model the node uses (``film_params_file``, e.g.
identified), whose Prony series and creep fraction are those of Figs. 5 and
10–11.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from deap_common.checks import require_finite, require_non_negative
from deap_model import HereditaryFilter, Parameters, PronyKernel, prony_series
from deap_common.params import ParamSpec

from .base import LawContext
from .film_model import FilmInverse
from .limits import OutputLimits
from .nonlinear import (NONLINEAR_PARAMS, NonlinearController, NonlinearSettings, nonlinear_settings,
                        relabelled)
from .pid import PidGains, gains_from_params

CREEP_GAIN_SPEC = ParamSpec(
    'creep_compensation_gain', 1.0, 'Fraction of the film model\'s viscoelastic creep (Prony '
    'series and creep fraction, Figs. 10-11) fed forward; 0 = none', '', min=0.0, max=2.0)


def creep_kernel(film: Parameters) -> PronyKernel:
    """The film model's creep kernel K(t) of the Eq. 13 force (module docstring)."""
    return prony_series(film).creep_kernel(film.electrostatic_creep_fraction)


class CreepPredictor:
    """The hereditary integral of the applied Eq. 13 force, and the drop its history adds.

    Call :meth:`advance` at each sample stamp (the force applied since the
    last stamp was held, zero-order), then :meth:`apply` with the force the
    new command applies until the next. :attr:`history_drop_n` is
    ``gain`` × (y − x): what the creep adds to the drop of the force applied
    now [N].

    Args:
        kernel: K(t) of the creep, K(0) = 1.
        gain: the fraction of the predicted creep reported, >= 0.
    """

    __slots__ = ('_filter', '_gain', '_x', '_stamp_s')

    def __init__(self, kernel: PronyKernel, gain: float = 1.0) -> None:
        self._filter = HereditaryFilter(kernel)
        self._gain = require_non_negative('gain', gain)
        self.reset()

    @property
    def gain(self) -> float:
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = require_non_negative('gain', value)

    @property
    def kernel(self) -> PronyKernel:
        return self._filter.kernel

    def reset(self, electrostatic_force_n: float = 0.0) -> None:
        """Forget the history: the film is relaxed at this force (held for ever) [N]."""
        self._x = require_finite('electrostatic_force_n', electrostatic_force_n)
        self._filter.reset(self._x)
        self._stamp_s: float | None = None

    def advance(self, stamp_s: float) -> None:
        """Move to ``stamp_s`` with the last applied force held (a stamp that does not advance: nothing)."""
        last = self._stamp_s
        if last is None:
            self._stamp_s = stamp_s
        elif stamp_s > last:
            self._filter.step(self._x, stamp_s - last)
            self._stamp_s = stamp_s

    def apply(self, electrostatic_force_n: float) -> None:
        """The force applied from the present stamp on [N]."""
        self._x = electrostatic_force_n

    @property
    def history_drop_n(self) -> float:
        """``gain`` × (y − x): the creep's part of the drop at the force applied now [N]."""
        return self._gain * (self._filter.output - self._x) if self._stamp_s is not None else 0.0

    @property
    def total_drop_n(self) -> float:
        """y: the predicted drop, creep included (without ``gain``) [N]."""
        return self._filter.output


class CreepCompensatedController(NonlinearController):
    """The nonlinear law (Eqs. 16–19) with the creep feed-forward of the module docstring.

    Args:
        gains, settings, thickness, limits: as :class:`NonlinearController`.
        film: the film inverse (Eq. 13 both ways) of the model the kernel is from.
        predictor: the creep predictor (kernel and gain).
    """

    controller_type = 'creep_compensated'

    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return CREEP_COMPENSATED_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> 'CreepCompensatedController':
        return cls(gains_from_params(params), nonlinear_settings(params, context), context.thickness,
                   context.limits, film=FilmInverse(context.film, context.thickness),
                   predictor=CreepPredictor(creep_kernel(context.film), params['creep_compensation_gain']))

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """As :meth:`NonlinearController.configure`; the gain applies from the next step.

        A new film model (kernel) takes effect when the law is built again
        (the node's ``film_params_file`` is read at start-up only).
        """
        self._predictor.gain = params['creep_compensation_gain']
        super().configure(params, context)

    def __init__(self, gains: PidGains, settings: NonlinearSettings, thickness,
                 limits: OutputLimits | None = None, *, film: FilmInverse,
                 predictor: CreepPredictor) -> None:
        if not isinstance(film, FilmInverse):
            raise ValueError(f'film must be a FilmInverse, got {type(film).__name__}')
        if not isinstance(predictor, CreepPredictor):
            raise ValueError(f'predictor must be a CreepPredictor, got {type(predictor).__name__}')
        self._film = film
        self._predictor = predictor
        self._creep_v2 = 0.0
        super().__init__(gains, settings, thickness, limits)

    @property
    def predictor(self) -> CreepPredictor:
        return self._predictor

    def reset(self, command_v: float | None = None) -> None:
        """As :meth:`PidController.reset`; the film is taken as relaxed at the given command."""
        super().reset(command_v)
        self._predictor.reset(self._applied_force_n(command_v if command_v is not None else 0.0))

    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float):
        setpoint_n = require_finite('setpoint_n', setpoint_n)
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        stamp_s = require_finite('stamp_s', stamp_s)
        predictor = self._predictor
        predictor.advance(stamp_s)
        self._prepare(setpoint_n, measured_force_n, stamp_s)
        out = super().update(setpoint_n, measured_force_n, stamp_s)
        predictor.apply(self._applied_force_n(out.command_v))
        return out

    def _prepare(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> None:
        """Before the PID step, with the predictor at ``stamp_s``: the creep term in V² [V²]."""
        self._creep_v2 = self._predictor.history_drop_n * self._z_m / self._film.electrostatic_coefficient

    # ---------------------------------------------------------------- internals
    def _applied_force_n(self, command_v: float) -> float:
        """x = c V_kv²/z of a command, through the amplifier model of Eq. 12 [N]."""
        s = self._settings
        v = command_v * s.amplifier_gain_c10 + s.amplifier_offset_c11_v
        return self._film.force_of_high_voltage_n(v, self._z_m) if v > 0.0 else 0.0

    def _high_voltage_v(self, pid_output_v: float) -> float:
        v = 1000.0 * self._factor * pid_output_v
        v2 = v * v - self._creep_v2
        return math.copysign(math.sqrt(v2), v) if v2 > 0.0 else 0.0

    def _pid_output_for_v(self, high_voltage_v: float) -> float:
        v2 = high_voltage_v * high_voltage_v + self._creep_v2
        v = math.copysign(math.sqrt(v2), high_voltage_v) if v2 > 0.0 else 0.0
        return v / (1000.0 * self._factor)


# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
CREEP_COMPENSATED_PARAMS: tuple[ParamSpec, ...] = (
    *relabelled(NONLINEAR_PARAMS, 'nonlinear controller', 'creep-compensated controller'),
    CREEP_GAIN_SPEC,
)
"""The ``creep_compensated`` law's tunables: the nonlinear law's, and the creep gain."""
