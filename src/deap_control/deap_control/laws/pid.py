"""The standard PID of the paper's Eqs. 10–11, as a discrete-time controller.

The paper (Fig. 3) computes, in standard (ISA) form,

    V_sig = K_p (e + K_d de/dt + (1/K_i) ∫ e dt)                     (Eq. 11)

with K_i and K_d the integral and derivative *times*. Here they are ``ti_s``
and ``td_s``, ``kp`` is in volts at the amplifier input per newton, and the
output is V_sig, the 0–10 V command of the HV amplifier, directly.

Error convention (reverse acting). On this bench a higher voltage *lowers*
the measured force (the film is pre-tensioned; the Maxwell pressure relaxes
it, Eqs. 1, 9, 13), so the loop is reverse acting. To keep every gain
positive the law uses

    error_n = measured_force_n − setpoint_n

(the paper's Eq. 10 with the sign flipped, and in newtons rather than volts
of the load-cell signal V_f = C_2 F, Eq. 14). A force above the set point
gives a positive error, which raises the voltage, which lowers the force.
``error_n`` in :class:`ControlOutput` (and in ``deap_msgs/ControllerState``)
uses this convention.

What the discrete law adds to Eq. 11, as a serious PID must (compare
ros-controls/control_toolbox ``Pid`` and simple-pid):

* Derivative on the measurement, not on the error, so a set-point step
  gives no derivative kick, through a first-order low-pass of time constant
  ``derivative_filter_s`` (T_f; ``td_s/N`` in the N notation), discretised
  by backward Euler, which is stable for any sample period:

      ḟ_k = T_f/(T_f + h) ḟ_{k-1} + (y_k − y_{k-1})/(T_f + h),   D_k = K_p T_d ḟ_k

* Integral by backward Euler on the current error, held in volts:
  I_k = I_{k-1} + K_p h/T_i e_k. ``ti_s = 0`` disables integral action;
  I then acts as a constant bias (zero after :meth:`PidController.reset`,
  set by bumpless transfer).
* Anti-windup by back-calculation (Åström & Hägglund): after the output
  limits and the rate limit, I_k += min(h/T_t, 1)·(u_k − v_k), where v_k is
  the unlimited PID output and u_k the applied command mapped back to a PID
  output (the same thing for the standard PID; through Eq. 18 and the gain
  factor for the nonlinear law). Back-calculation was chosen
  over conditional integration because it also unwinds the integral when the
  *rate* limit, not only the range, holds the output back, and it has a single
  well-understood knob. ``tracking_time_s = 0`` selects T_t = √(T_i T_d)
  (T_i when T_d = 0).
* Output range and rate limits on V_sig (:class:`~.limits.OutputLimits`).
* The sample period h is taken from the measurement stamps. A stamp that does
  not advance (h ≤ 0, a duplicate or an out-of-order sample) changes nothing
  and returns the previous output. A gap longer than ``limits.max_dt_s``
  re-synchronises the law: nothing is integrated or differentiated across the
  gap and the integral is re-initialised so that the output continues from
  the last command (bumpless); the next sample then proceeds normally.
* The first step after construction or :meth:`~PidController.reset` has no
  derivative (there is no previous sample) and does not integrate (there is
  no period yet); its output is K_p e_0 plus the integral (zero), or exactly
  the command given to ``reset(command_v=...)`` (bumpless start).
* Bumpless transfer: :meth:`~PidController.set_gains` re-initialises the
  integral from the last applied command, so changing gains mid-run does not
  make the output jump; to switch from one law to another, call
  ``new_law.reset(command_v=old_law.last_output.command_v)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from deap_common.checks import require_finite, require_non_negative
from deap_common.params import ParamSpec

from .base import ControlLaw, LawContext
from .limits import OutputLimits

# A command is reported as limited only when the limits moved it by more
# than this; it absorbs the round-off of mapping a command back and forth.
_SATURATION_TOLERANCE_V = 1e-9


@dataclass(frozen=True)
class PidGains:
    """Gains of Eq. 11 in standard form, plus the discrete-time settings.

    Attributes:
        kp: proportional gain K_p [V/N] (volts of V_sig per newton of error).
        ti_s: integral time, the paper's K_i [s]; 0 disables integral action.
        td_s: derivative time, the paper's K_d [s]; 0 disables the derivative.
        derivative_filter_s: time constant T_f of the first-order low-pass
            on the derivative [s]; 0 is a plain backward difference.
        tracking_time_s: anti-windup tracking time T_t [s]; 0 selects
            √(T_i T_d) (T_i when T_d = 0).
    """

    kp: float
    ti_s: float = 0.0
    td_s: float = 0.0
    derivative_filter_s: float = 0.0
    tracking_time_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ('kp', 'ti_s', 'td_s', 'derivative_filter_s', 'tracking_time_s'):
            object.__setattr__(self, name, require_non_negative(name, getattr(self, name)))

    @property
    def effective_tracking_time_s(self) -> float:
        """T_t used by the back-calculation [s] (0 when there is no integral)."""
        if self.ti_s == 0.0:
            return 0.0
        if self.tracking_time_s > 0.0:
            return self.tracking_time_s
        if self.td_s > 0.0:
            return math.sqrt(self.ti_s * self.td_s)
        return self.ti_s


GAIN_NAMES = ('kp', 'ti_s', 'td_s', 'derivative_filter_s', 'tracking_time_s')
"""The :class:`PidGains` fields, also the names of every PID-based law's gain parameters."""


def gain_specs(law: str, kp: float, ti_s: float, td_s: float,
               derivative_filter_s: float) -> tuple[ParamSpec, ...]:
    """The five gain tunables of a PID-based law (Eq. 11, standard form), unprefixed.

    Args:
        law: how the descriptions name the law (``'standard PID'``).
        kp, ti_s, td_s, derivative_filter_s: the defaults.
    """
    return (
        ParamSpec('kp', kp, f'Proportional gain K_p of the {law} (Eq. 11)', 'V/N',
                  min=0.0, max=1000.0),
        ParamSpec('ti_s', ti_s, f'Integral time T_i of the {law}, the paper\'s K_i '
                  '(Eq. 11); 0 disables the integral', 's', min=0.0, max=1000.0),
        ParamSpec('td_s', td_s, f'Derivative time T_d of the {law}, the paper\'s K_d '
                  '(Eq. 11); 0 disables the derivative', 's', min=0.0, max=100.0),
        ParamSpec('derivative_filter_s', derivative_filter_s,
                  f'Time constant of the low-pass on the {law}\'s derivative (on the measurement)',
                  's', min=0.0, max=10.0),
        ParamSpec('tracking_time_s', 0.0, f'Anti-windup (back-calculation) tracking '
                  f'time of the {law}; 0 = sqrt(T_i T_d)', 's', min=0.0, max=1000.0),
    )


def gains_from_params(params: Mapping[str, Any]) -> PidGains:
    """The :class:`PidGains` among a law's (unprefixed) values."""
    return PidGains(**{name: params[name] for name in GAIN_NAMES})


# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
PID_PARAMS = gain_specs('standard PID', 2.2, 0.057, 0.0047, 0.00047)
"""The ``pid`` law's tunables (unprefixed)."""


@dataclass(slots=True)
class ControlOutput:
    """Everything one control step computed; mirrors ``deap_msgs/ControllerState``.

    A new instance per step, to be read, not changed (it is not frozen only
    because a frozen dataclass costs about 4 µs more to build, per sample).

    Attributes:
        controller_type: ``"pid"`` or ``"nonlinear"``.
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


class PidController(ControlLaw):
    """Standard PID of Eqs. 10–11 with output V_sig [V]; see the module docstring.

    Call :meth:`update` once per load-cell sample. Subclasses (the nonlinear
    law) change only the map between the PID output and the command, through
    :meth:`_schedule`, :meth:`_to_command` and :meth:`_to_pid_output`.

    The ``pid`` entry of the law group ``deap_control.laws``
    (:mod:`.base`); its parameters are :data:`PID_PARAMS` under ``pid.``.
    """

    controller_type = 'pid'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return PID_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> 'PidController':
        return cls(gains_from_params(params), context.limits)

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New gains and limits, bumplessly (:meth:`set_gains`)."""
        gains = gains_from_params(params)
        self.set_limits(context.limits)
        if gains != self._gains:
            self.set_gains(gains)

    def __init__(self, gains: PidGains, limits: OutputLimits | None = None) -> None:
        if not isinstance(gains, PidGains):
            raise ValueError(f'gains must be a PidGains, got {type(gains).__name__}')
        self._gains = gains
        self._limits = OutputLimits() if limits is None else self._checked_limits(limits)
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def gains(self) -> PidGains:
        """The gains in use."""
        return self._gains

    @property
    def limits(self) -> OutputLimits:
        """The output limits in use."""
        return self._limits

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._last_output

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live, without a jump of the output (bumpless).

        The integral is re-initialised so that the new gains, applied to the
        last error and the last filtered derivative, reproduce the last
        applied command.
        """
        if not isinstance(gains, PidGains):
            raise ValueError(f'gains must be a PidGains, got {type(gains).__name__}')
        self._gains = gains
        self._rebase_integral()

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._limits = self._checked_limits(limits)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state. The next :meth:`update` is a first step.

        Args:
            command_v: if given, the command the actuator holds now; the
                first step then outputs exactly this command (clamped to the
                limits), which makes a start or a law switch bumpless. If
                None, the integral starts at zero.
        """
        if command_v is not None:
            command_v = require_finite('command_v', command_v)
        self._reference_command_v = command_v
        self._last_command_v: float | None = command_v
        self._integral_v = 0.0
        self._rate_n_per_s = 0.0
        self._last_stamp_s = 0.0
        self._last_measured_n = 0.0
        self._last_derivative_n = 0.0
        # what derived laws may set before a step: the derivative acts on the measurement
        # minus this offset (a reference), and the integral integrates only while this holds
        self._derivative_offset_n = 0.0
        self._integrating = True
        self._last_error_n = 0.0
        self._last_output: ControlOutput | None = None
        self._reset_schedule()

    # ---------------------------------------------------------------- the step
    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> ControlOutput:
        """Run one control step on a load-cell sample and return its output.

        Args:
            setpoint_n: force set point [N].
            measured_force_n: force from the load cell [N].
            stamp_s: the sample's stamp [s] (the load-cell header stamp).

        Raises:
            ValueError: an argument is NaN or infinite (named in the message);
                the state is left unchanged.
        """
        setpoint_n = require_finite('setpoint_n', setpoint_n)
        measured_force_n = require_finite('measured_force_n', measured_force_n)
        stamp_s = require_finite('stamp_s', stamp_s)
        gains = self._gains
        kp = gains.kp
        error_n = measured_force_n - self._reference_n(setpoint_n, stamp_s)

        if self._last_output is None:
            # First step: no previous sample, so no derivative and no period
            # to integrate over.
            return self._resynchronise(setpoint_n, measured_force_n, error_n, stamp_s,
                                       self._reference_command_v)
        dt_s = stamp_s - self._last_stamp_s
        if not dt_s > 0.0:
            return self._last_output
        if dt_s > self._limits.max_dt_s:
            return self._resynchronise(setpoint_n, measured_force_n, error_n, stamp_s,
                                       self._last_command_v)

        self._schedule(measured_force_n, dt_s)
        tf_s = gains.derivative_filter_s
        self._rate_n_per_s = (tf_s * self._rate_n_per_s
                              + (measured_force_n - self._derivative_offset_n - self._last_derivative_n)
                              ) / (tf_s + dt_s)
        p_v = kp * error_n
        d_v = kp * gains.td_s * self._rate_n_per_s
        if gains.ti_s > 0.0 and self._integrating:
            self._integral_v += kp * dt_s / gains.ti_s * error_n
        return self._finish(setpoint_n, measured_force_n, error_n, stamp_s, dt_s, p_v, d_v)

    # ---------------------------------------------------------------- internals
    def _rebase_integral(self) -> None:
        """Set the integral so that the present gains and schedule, applied to
        the last error and derivative, reproduce the last applied command."""
        if self._last_output is None or self._last_command_v is None:
            return
        gains = self._gains
        pid_output_v = self._to_pid_output(self._last_command_v)
        self._integral_v = (pid_output_v - gains.kp * self._last_error_n
                            - gains.kp * gains.td_s * self._rate_n_per_s)

    def _resynchronise(self, setpoint_n: float, measured_force_n: float, error_n: float,
                       stamp_s: float, command_v: float | None) -> ControlOutput:
        """A step without a usable previous sample: no D, no integration.

        With ``command_v`` the integral is set so that the output equals that
        command (clamped); without, the integral is kept as it is.
        """
        self._schedule(measured_force_n, 0.0)
        self._rate_n_per_s = 0.0
        p_v = self._gains.kp * error_n
        if command_v is not None:
            target_v = self._limits.apply(command_v, None, 0.0)
            self._integral_v = self._to_pid_output(target_v) - p_v
        return self._finish(setpoint_n, measured_force_n, error_n, stamp_s, 0.0, p_v, 0.0)

    def _finish(self, setpoint_n: float, measured_force_n: float, error_n: float,
                stamp_s: float, dt_s: float, p_v: float, d_v: float) -> ControlOutput:
        """Limit the output, apply anti-windup, store the state, build the output."""
        pid_output_v = p_v + self._integral_v + d_v
        unlimited_v = self._to_command(pid_output_v)
        command_v = self._limits.apply(unlimited_v, self._last_command_v, dt_s)
        saturated = abs(command_v - unlimited_v) > _SATURATION_TOLERANCE_V
        tracking_s = self._gains.effective_tracking_time_s
        if saturated and dt_s > 0.0 and tracking_s > 0.0:
            applied_pid_output_v = self._to_pid_output(command_v)
            self._integral_v += min(dt_s / tracking_s, 1.0) * (applied_pid_output_v - pid_output_v)

        output = self._make_output(setpoint_n, measured_force_n, error_n, stamp_s,
                                   p_v, self._integral_v, d_v, command_v, saturated)
        self._last_stamp_s = stamp_s
        self._last_measured_n = measured_force_n
        self._last_derivative_n = measured_force_n - self._derivative_offset_n
        self._last_error_n = error_n
        self._last_command_v = command_v
        self._last_output = output
        return output

    def _make_output(self, setpoint_n: float, measured_force_n: float, error_n: float,
                     stamp_s: float, p_v: float, i_v: float, d_v: float, command_v: float,
                     saturated: bool) -> ControlOutput:
        return ControlOutput(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                             p_v, i_v, d_v, 1.0, math.nan, math.nan, math.nan, command_v, saturated)

    @staticmethod
    def _checked_limits(limits: OutputLimits) -> OutputLimits:
        if not isinstance(limits, OutputLimits):
            raise ValueError(f'limits must be an OutputLimits, got {type(limits).__name__}')
        return limits

    # Hooks for laws that map the PID output to the command nonlinearly.
    def _reference_n(self, setpoint_n: float, stamp_s: float) -> float:
        """The force the PID's error is taken against [N]: the set point itself here."""
        return setpoint_n

    def _reset_schedule(self) -> None:
        """Forget any scheduling state (called by :meth:`reset`)."""

    def _schedule(self, measured_force_n: float, dt_s: float) -> None:
        """Update the scheduling state from a sample; ``dt_s = 0`` seeds it."""

    def _to_command(self, pid_output_v: float) -> float:
        """Map the PID output (Eq. 11) to the amplifier command V_sig."""
        return pid_output_v

    def _to_pid_output(self, command_v: float) -> float:
        """Inverse of :meth:`_to_command` at the present schedule."""
        return command_v
