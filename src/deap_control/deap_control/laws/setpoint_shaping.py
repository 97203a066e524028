"""The set point as the ``feedforward`` law follows it: a half-cosine transition, then a reference model.

* Transition. A new set point is reached along a half-cosine in force of
  ``transition_time_s``: every step then takes the same time, whatever the
  voltage step (the HV driver slews V_sig at 20 V/s; at the 1 kHz loop a
  0.3 N step at 4.3 N needs 1.2 kV, at 2.8 N 0.5 kV). The first sample after
  a reset starts a transition from the force it measures; a set point that
  changes during a transition starts a new one from where the shaped set
  point is.
* Reference. The PID's reference is the shaped set point through a
  first-order lag of ``reference_lag_s`` (the amplifier and the loop delay)
  and then the first-order low-pass ``reference_lowpass_hz`` the node puts
  on the measured force: with an exact model the measurement follows that
  reference, so the error stays near zero during a step.
"""

from __future__ import annotations

import math

from deap_common.checks import require_non_negative

from .filters import FirstOrderLowPass


def lag_cutoff_hz(lag_s: float) -> float:
    """The cut-off of a first-order lag of time constant ``lag_s`` [s]: 1/(2π lag) [Hz]; 0 = none."""
    lag_s = require_non_negative('reference_lag_s', lag_s)
    return 1.0 / (2.0 * math.pi * lag_s) if lag_s > 0.0 else 0.0


class SetpointShaper:
    """The shaped set point and the PID's reference of each sample (module docstring).

    Args:
        transition_time_s: length of the half-cosine to a new set point [s]; 0 = at once.
        reference_lowpass_hz: cut-off of the low-pass on the reference [Hz]; 0 = none.
        reference_lag_s: time constant of the lag on the reference [s]; 0 = none.
    """

    __slots__ = ('_transition_s', '_reference', '_lag', '_from_n', '_to_n', '_shaped_n',
                 '_reference_n', '_change_stamp_s')

    def __init__(self, transition_time_s: float, reference_lowpass_hz: float,
                 reference_lag_s: float) -> None:
        self.transition_time_s = transition_time_s
        self._reference = FirstOrderLowPass(reference_lowpass_hz)
        self._lag = FirstOrderLowPass(lag_cutoff_hz(reference_lag_s))
        self._from_n = self._to_n = self._shaped_n = self._reference_n = math.nan
        self._change_stamp_s = 0.0

    # ------------------------------------------------------------------ settings
    @property
    def transition_time_s(self) -> float:
        """Length of the half-cosine [s]; a new value applies from the next set-point change."""
        return self._transition_s

    @transition_time_s.setter
    def transition_time_s(self, value: float) -> None:
        self._transition_s = require_non_negative('transition_time_s', value)

    def set_reference(self, reference_lowpass_hz: float, reference_lag_s: float) -> None:
        """New cut-off [Hz] and lag [s] of the reference; the filters' states are kept."""
        self._reference.cutoff_hz = reference_lowpass_hz
        self._lag.cutoff_hz = lag_cutoff_hz(reference_lag_s)

    # ------------------------------------------------------------------ state
    @property
    def shaped_n(self) -> float:
        """The set point along its transition at the last sample [N]."""
        return self._shaped_n

    @property
    def reference_n(self) -> float:
        """The PID's reference at the last sample [N]."""
        return self._reference_n

    @property
    def change_stamp_s(self) -> float:
        """Stamp of the sample that started the present transition [s]."""
        return self._change_stamp_s

    def reset(self) -> None:
        """The next sample starts a transition from the force it measures; the filters start again."""
        self._to_n = math.nan
        self._reference.reset()
        self._lag.reset()

    def update(self, setpoint_n: float, measured_force_n: float, stamp_s: float) -> float:
        """Shape one sample's set point [N] at ``stamp_s`` [s]; return the shaped set point [N]."""
        if self._to_n != self._to_n:           # first step: start from where the film is
            self._from_n = self._shaped_n = measured_force_n
            self._to_n, self._change_stamp_s = setpoint_n, stamp_s
        elif setpoint_n != self._to_n:         # a new set point: from wherever the transition is
            self._from_n, self._to_n, self._change_stamp_s = self._shaped_n, setpoint_n, stamp_s
        period_s = self._transition_s
        into = (stamp_s - self._change_stamp_s) / period_s if period_s > 0.0 else 1.0
        if into >= 1.0:
            shaped = self._to_n
        elif into <= 0.0:
            shaped = self._from_n
        else:
            shaped = self._from_n + (self._to_n - self._from_n) * 0.5 * (1.0 - math.cos(math.pi * into))
        self._shaped_n = shaped
        self._reference_n = self._reference.update(self._lag.update(shaped, stamp_s), stamp_s)
        return shaped
