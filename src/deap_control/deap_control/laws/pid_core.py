"""The PID of the paper's Eq. 11 as a discrete-time core: its gains, its terms, its integral.

The paper (Fig. 3) computes, in standard (ISA) form,

    V_sig = K_p (e + K_d de/dt + (1/K_i) ∫ e dt)                     (Eq. 11)

with K_i and K_d the integral and derivative *times*. Here they are ``ti_s``
and ``td_s``; ``kp`` is in volts per newton of error. The error is the law's
(``error_n = measured − setpoint``, reverse acting, :mod:`.pid`).

:class:`PidCore` holds what a serious discrete PID adds to Eq. 11 (compare
ros-controls/control_toolbox ``Pid`` and simple-pid), for a sample period h
the law gives it (:class:`~.sample_clock.SampleClock`):

* the derivative acts on a signal the law chooses (the measurement, so a
  set-point step gives no derivative kick), through a first-order low-pass
  of time constant ``derivative_filter_s`` (T_f; ``td_s/N`` in the N
  notation), discretised by backward Euler, which is stable for any h:

      ḟ_k = T_f/(T_f + h) ḟ_{k-1} + (y_k − y_{k-1})/(T_f + h),   D_k = K_p T_d ḟ_k

* the integral by backward Euler on the current error, held in volts:
  I_k = I_{k-1} + K_p h/T_i e_k. ``ti_s = 0`` disables integral action; I
  then acts as a constant bias (zero after a reset, set by a bumpless start);
* anti-windup by back-calculation (Åström & Hägglund): after the law's
  limits, I_k += min(h/T_t, 1)·(u_k − v_k), with v_k the unlimited PID output
  and u_k the applied command mapped back to a PID output
  (:meth:`PidCore.track`). It also unwinds the integral when the *rate*
  limit, not only the range, holds the output back, and it has a single
  knob. ``tracking_time_s = 0`` selects T_t = √(T_i T_d) (T_i when T_d = 0);
* a step with h = 0 (the first, or after a long gap) has no derivative and
  does not integrate: P alone, plus the integral as it stands;
* bumpless re-initialisation of the integral: :meth:`PidCore.hold` (start
  from a given output) and :meth:`PidCore.rebase` (new gains reproduce the
  last output).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from deap_common.checks import require_non_negative
from deap_common.params import ParamSpec


@dataclass(frozen=True)
class PidGains:
    """Gains of Eq. 11 in standard form, plus the discrete-time settings.

    Attributes:
        kp: proportional gain K_p [V/N] (volts of PID output per newton of error).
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


def relabelled(specs: tuple[ParamSpec, ...], old: str, new: str) -> tuple[ParamSpec, ...]:
    """``specs`` with ``old`` replaced by ``new`` in their descriptions (a law's own copy of another's)."""
    return tuple(dataclasses.replace(spec, description=spec.description.replace(old, new))
                 for spec in specs)


class PidCore:
    """The terms of Eq. 11 and the integral's state, one :meth:`step` per sample (module docstring).

    The core knows nothing of the command: the law maps its output
    ``p_v + integral_v + d_v`` to the command, limits it, and hands the
    applied command back, mapped to a PID output, to :meth:`track`.

    Args:
        gains: the gains of Eq. 11.
    """

    __slots__ = ('_gains', '_integral_v', '_rate_n_per_s', '_last_input_n', '_last_error_n')

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self.reset()

    @property
    def gains(self) -> PidGains:
        """The gains in use."""
        return self._gains

    @gains.setter
    def gains(self, gains: PidGains) -> None:
        if not isinstance(gains, PidGains):
            raise ValueError(f'gains must be a PidGains, got {type(gains).__name__}')
        self._gains = gains

    @property
    def integral_v(self) -> float:
        """I, the integral term and the integrator's state [V]."""
        return self._integral_v

    def reset(self) -> None:
        """Zero the integral, the filtered derivative and the memory of the last sample."""
        self._integral_v = 0.0
        self._rate_n_per_s = 0.0
        self._last_input_n = 0.0
        self._last_error_n = 0.0

    def step(self, error_n: float, derivative_input_n: float, dt_s: float,
             integrate: bool = True) -> tuple[float, float]:
        """One sample: the P and D terms [V], and the integral advanced by h = ``dt_s``.

        Args:
            error_n: the law's error e_k [N].
            derivative_input_n: the signal the derivative acts on, y_k [N]
                (the measurement; the measurement minus a smooth reference).
            dt_s: h [s]; 0 for a step without a period (no D, no integration).
            integrate: False holds the integral still for this step.
        """
        gains = self._gains
        kp = gains.kp
        if dt_s > 0.0:
            tf_s = gains.derivative_filter_s
            self._rate_n_per_s = (tf_s * self._rate_n_per_s
                                  + (derivative_input_n - self._last_input_n)) / (tf_s + dt_s)
            d_v = kp * gains.td_s * self._rate_n_per_s
            if gains.ti_s > 0.0 and integrate:
                self._integral_v += kp * dt_s / gains.ti_s * error_n
        else:
            self._rate_n_per_s = 0.0
            d_v = 0.0
        self._last_input_n = derivative_input_n
        self._last_error_n = error_n
        return kp * error_n, d_v

    def track(self, applied_output_v: float, unlimited_output_v: float, dt_s: float) -> None:
        """Back-calculation anti-windup: I += min(h/T_t, 1)·(u − v) (module docstring).

        Args:
            applied_output_v: u, the applied command mapped back to a PID output [V].
            unlimited_output_v: v, this step's PID output before the limits [V].
            dt_s: h [s]; nothing is tracked on a step without a period.
        """
        tracking_s = self._gains.effective_tracking_time_s
        if dt_s > 0.0 and tracking_s > 0.0:
            self._integral_v += min(dt_s / tracking_s, 1.0) * (applied_output_v - unlimited_output_v)

    def hold(self, output_v: float, p_v: float) -> None:
        """Set the integral so that this step's output, P + I (no D), is ``output_v`` [V] (bumpless)."""
        self._integral_v = output_v - p_v

    def rebase(self, output_v: float) -> None:
        """Set the integral so that the present gains, applied to the last error and the
        last filtered derivative, give ``output_v`` [V] (bumpless change of gains)."""
        gains = self._gains
        self._integral_v = (output_v - gains.kp * self._last_error_n
                            - gains.kp * gains.td_s * self._rate_n_per_s)
