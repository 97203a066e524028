"""``pid``: the standard PID of the paper's Eqs. 10–11, output V_sig directly (Fig. 3).

Error convention (reverse acting). On this bench a higher voltage *lowers*
the measured force (the film is pre-tensioned; the Maxwell pressure relaxes
it, Eqs. 1, 9, 13), so the loop is reverse acting. To keep every gain
positive the laws use

    error_n = measured_force_n − setpoint_n

(the paper's Eq. 10 with the sign flipped, and in newtons rather than volts
of the load-cell signal V_f = C_2 F, Eq. 14). A force above the set point
gives a positive error, which raises the voltage, which lowers the force.
``error_n`` in :class:`~.base.ControlOutput` (and in
``deap_msgs/ControllerState``) uses this convention.

One step of :class:`PidController` (:meth:`~PidController.update`):

1. h from the stamps (:class:`~.sample_clock.SampleClock`): a stamp that
   does not advance returns the previous output; the first step and a step
   after a gap longer than ``limits.max_dt_s`` have no period.
2. The terms of Eq. 11 (:class:`~.pid_core.PidCore`), the derivative on the
   measurement (no kick on a set-point step). A step without a period
   outputs K_p e plus the integral, and continues from the last command when
   there is one: exactly the command of ``reset(command_v=...)`` on the
   first step, the last command after a gap (bumpless).
3. V_sig = P + I + D, limited in range and rate (:class:`~.limits.OutputLimits`);
   on a limited step the integral tracks the applied command
   (back-calculation).

Gains change live without a jump of the output (:meth:`~PidController.set_gains`
re-initialises the integral from the last applied command); to switch from
one law to another, call ``new_law.reset(command_v=old_law.last_output.command_v)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deap_common.params import ParamSpec

from .base import ControlLaw, ControlOutput, LawContext
from .law_parts import PidParts, finite_sample
from .limits import OutputLimits
from .pid_core import GAIN_NAMES, PidGains, gain_specs, gains_from_params

__all__ = ['GAIN_NAMES', 'PID_PARAMS', 'ControlOutput', 'PidController', 'PidGains', 'gain_specs',
           'gains_from_params']

# defaults: config/force_controller.yaml (tests/test_config_files.py checks they agree)
PID_PARAMS = gain_specs('standard PID', 2.2, 0.057, 0.0047, 0.00047)
"""The ``pid`` law's tunables (unprefixed)."""


class PidController(ControlLaw):
    """Standard PID of Eqs. 10–11 with output V_sig [V]; see the module docstring.

    The ``pid`` entry of the law group ``deap_control.laws``; its parameters
    are :data:`PID_PARAMS` under ``pid.``. A lab's PID with its own defaults
    subclasses it and overrides :meth:`param_specs` only. Its PID core, clock,
    limits and last command are a :class:`~.law_parts.PidParts`.

    Args:
        gains: the gains of Eq. 11.
        limits: limits on the command V_sig [V]; default 0–10 V.
    """

    controller_type = 'pid'

    # ------------------------------------------------------------ the law interface
    @classmethod
    def param_specs(cls) -> tuple[ParamSpec, ...]:
        return PID_PARAMS

    @classmethod
    def from_params(cls, params: Mapping[str, Any], context: LawContext) -> PidController:
        return cls(gains_from_params(params), context.limits)

    def configure(self, params: Mapping[str, Any], context: LawContext) -> None:
        """New gains and limits, bumplessly (:meth:`set_gains`)."""
        self._parts.configure(params, context)

    def __init__(self, gains: PidGains, limits: OutputLimits | None = None) -> None:
        self._parts = PidParts(gains, limits)
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def gains(self) -> PidGains:
        """The gains in use."""
        return self._parts.pid.gains

    @property
    def limits(self) -> OutputLimits:
        """The output limits in use."""
        return self._parts.limits

    @property
    def last_output(self) -> ControlOutput | None:
        """The output of the last accepted step, None before the first one."""
        return self._parts.last_output

    def set_gains(self, gains: PidGains) -> None:
        """Change the gains live, without a jump of the output (bumpless).

        The integral is re-initialised so that the new gains, applied to the
        last error and the last filtered derivative, reproduce the last
        applied command.
        """
        self._parts.set_gains(gains)

    def set_limits(self, limits: OutputLimits) -> None:
        """Change the output limits; the next step respects them."""
        self._parts.set_limits(limits)

    def reset(self, command_v: float | None = None) -> None:
        """Forget all state. The next :meth:`update` is a first step.

        Args:
            command_v: if given, the command the actuator holds now; the
                first step then outputs exactly this command (clamped to the
                limits), which makes a start or a law switch bumpless. If
                None, the integral starts at zero.
        """
        self._parts.reset(command_v)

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
        setpoint_n, measured_force_n, stamp_s = finite_sample(setpoint_n, measured_force_n, stamp_s)
        error_n = measured_force_n - setpoint_n                      # Eq. 10, reverse acting
        parts = self._parts
        dt_s = parts.period_s(stamp_s)
        if dt_s is None:                                             # the stamp does not advance
            return parts.last_output

        # Eq. 11, D on the measurement; without a period, continuing from the last command
        p_v, d_v, pid_output_v = parts.pid_terms(error_n, measured_force_n, dt_s)
        # V_sig is the PID output, limited; the integral tracks the applied command (anti-windup)
        command_v, saturated = parts.limit(pid_output_v, pid_output_v, dt_s)
        return parts.accept(self.controller_type, stamp_s, setpoint_n, measured_force_n, error_n,
                            p_v, d_v, command_v, saturated)
