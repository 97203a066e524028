"""The interface every force-control law implements, and what it takes and returns.

A law is a pure class (no rclpy) that the ``force_controller`` node finds by
name in the entry-point group ``deap_control.laws`` (:mod:`.registry`):

* it declares its own tunables, :meth:`ControlLaw.param_specs`, as
  :class:`~deap_common.params.ParamSpec` named *without* a prefix; the node
  declares them as ROS parameters under ``<entry-point name>.``;
* :meth:`ControlLaw.from_params` builds it from those values (unprefixed)
  and a :class:`LawContext` (the settings every law shares: command limits,
  the amplifier model of Eq. 12, the film model of Eqs. 1, 9, 13);
* :meth:`ControlLaw.update` runs one step per load-cell sample and returns a
  :class:`ControlOutput`; :meth:`ControlLaw.reset` forgets the state,
  optionally starting from the command the actuator holds (bumpless switch);
  :meth:`ControlLaw.configure` applies changed values live, bumplessly.

The project's four laws (:mod:`.pid`, :mod:`.nonlinear`, :mod:`.creep`,
:mod:`.feedforward`) each subclass :class:`ControlLaw` once and build their
step from the parts of this package (:mod:`.pid_core`, :mod:`.gain_schedule`,
:mod:`.amplifier`, :mod:`.setpoint_shaping`, :mod:`.creep_compensation`).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from deap_common.checks import require_finite, require_positive
from deap_common.params import ParamSpec
from deap_model import DEFAULT_PARAMETERS, Parameters

from .film_model import ThicknessModel, thickness_table
from .limits import OutputLimits


@dataclass(frozen=True)
class LawContext:
    """The settings every law shares (the node's own parameters and its film model).

    Attributes:
        limits: limits on the command V_sig at the amplifier input.
        amplifier_gain_c10: C_10 of Eq. 12 [V/V].
        amplifier_offset_c11_v: C_11 of Eq. 12 [V].
        film: the plant parameters whose film model the laws use (the node's
            ``film_params_file``, e.g. from identification; else the defaults).
        thickness: z(F_es) of that film (Eqs. 1 + 9), e.g. the
            :func:`~.film_model.thickness_table` built once at start-up.
    """

    limits: OutputLimits
    amplifier_gain_c10: float
    amplifier_offset_c11_v: float
    film: Parameters
    thickness: ThicknessModel

    def __post_init__(self) -> None:
        if not isinstance(self.limits, OutputLimits):
            raise ValueError(f'limits must be an OutputLimits, got {type(self.limits).__name__}')
        object.__setattr__(self, 'amplifier_gain_c10',
                           require_positive('amplifier_gain_c10', self.amplifier_gain_c10))
        object.__setattr__(self, 'amplifier_offset_c11_v',
                           require_finite('amplifier_offset_c11_v', self.amplifier_offset_c11_v))
        if not isinstance(self.film, Parameters):
            raise ValueError(f'film must be a Parameters, got {type(self.film).__name__}')
        if not callable(self.thickness):
            raise ValueError('thickness must be callable: z [m] of F_es [N]')

    @classmethod
    def for_film(cls, film: Parameters = DEFAULT_PARAMETERS, limits: OutputLimits | None = None, *,
                 amplifier_gain_c10: float | None = None,
                 amplifier_offset_c11_v: float | None = None) -> LawContext:
        """The context of ``film`` with its own amplifier constants and thickness table (offline use)."""
        return cls(limits=OutputLimits() if limits is None else limits,
                   amplifier_gain_c10=(film.amplifier_gain_c10 if amplifier_gain_c10 is None
                                       else amplifier_gain_c10),
                   amplifier_offset_c11_v=(film.amplifier_offset_c11_v if amplifier_offset_c11_v is None
                                           else amplifier_offset_c11_v),
                   film=film, thickness=thickness_table(film))


@dataclass(slots=True)
class ControlOutput:
    """Everything one control step computed; mirrors ``deap_msgs/ControllerState``.

    A new instance per step, to be read, not changed (it is not frozen only
    because a frozen dataclass costs about 4 µs more to build, per sample).

    Attributes:
        controller_type: the law's entry-point name (``"pid"``, ``"nonlinear"``, ...).
        stamp_s: stamp of the load-cell sample this step used [s].
        setpoint_n: force set point [N].
        measured_force_n: force measured by the load cell [N].
        error_n: ``measured_force_n − setpoint_n`` (reverse acting) [N].
        p_term_v, i_term_v, d_term_v: the terms of Eq. 11 in volts, before
            any nonlinear scaling [V]. Their sum is the unlimited PID output,
            except on a limited step, where ``i_term_v`` already holds this
            step's anti-windup correction (it is the integrator's state).
        gain_factor: factor applied to the PID output, normalised to 1 at the
            calibration force (Eqs. 16–17); 1.0 for the standard PID [-].
        raw_gain_factor: √(z/F_es) of Eqs. 16–17 before normalisation
            [√(m/N)]; NaN for the standard PID.
        thickness_estimate_m: film thickness z from the model [m]; NaN for
            the standard PID.
        electrostatic_force_estimate_n: F_es estimated from the measurement
            (Eq. 13) [N]; NaN for the standard PID.
        command_v: V_sig sent to the amplifier input, after limits [V].
        saturated: True when an output or rate limit changed the command.
    """

    controller_type: str
    stamp_s: float
    setpoint_n: float
    measured_force_n: float
    error_n: float
    p_term_v: float
    i_term_v: float
    d_term_v: float
    gain_factor: float
    raw_gain_factor: float
    thickness_estimate_m: float
    electrostatic_force_estimate_n: float
    command_v: float
    saturated: bool


class ControlLaw(abc.ABC):
    """A force-control law: one :meth:`update` per load-cell sample (module docstring).

    Subclasses set ``controller_type`` to their entry-point name (it is the
    prefix of their parameters and what ``/controller/state`` reports).
    Error convention of the bench: ``error_n = measured − setpoint``
    (reverse acting: more voltage, less force), so gains are positive.
    """

    controller_type: ClassVar[str]

    # ------------------------------------------------------------ declaration
    @classmethod
    @abc.abstractmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        """The law's tunables, named without the prefix (``kp``, not ``pid.kp``)."""

    @classmethod
    @abc.abstractmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> ControlLaw:
        """Build the law from its values (unprefixed, every spec present) and the context.

        Raises:
            ValueError: the values cannot make a law (the message says why);
                the node refuses the parameter change with it.
        """

    # ------------------------------------------------------------ operation
    @abc.abstractmethod
    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """Apply changed values (all of the law's, unprefixed) live, without a jump of the command."""

    @abc.abstractmethod
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """One control step on a load-cell sample; ``command_v`` within ``context.limits``."""

    @abc.abstractmethod
    def reset(self, command_v: float | None = None) -> None:
        """Forget the state; with ``command_v``, the next step outputs exactly it (bumpless)."""

    @property
    @abc.abstractmethod
    def last_output(self) -> ControlOutput | None:
        """The output of the last step, None before the first."""


def default_params(law: type[ControlLaw]) -> dict[str, Any]:
    """``{name: default}`` of a law's own tunables (unprefixed)."""
    return {spec.name: spec.default for spec in law.param_specs()}
