"""The high-voltage amplifier: Eq. 12 plus saturation, dynamics and an enable input.

Static map (Eq. 12): V_kv = C₁₀ · V_sig + C₁₁, clipped to [0, V_max]
(the paper: C₁₀ ≈ 1071, C₁₁ ≈ 210 V, 10 kV maximum).

Dynamics: the output follows its target with a first-order lag τ and its rate
is limited to a slew rate (the converter's current limit charging the film's
capacitance). The paper gives neither; the defaults of
:class:`~.parameters.Parameters` are typical of a compact 10 kV DC–DC module.

Enable: a real HV module has an enable (inhibit) pin. Disabled, the target is
0 V whatever V_sig is, so a disarmed bench is never energised by the 210 V
offset; the output then decays to 0 with the same lag and slew (bleeder).
"""

from __future__ import annotations

import math

from deap_common.checks import require_finite, require_non_negative, require_positive


def amplifier_output_v(v_sig_v: float, gain_c10: float, offset_c11_v: float, max_output_v: float) -> float:
    """Steady-state output of Eq. 12, V_kv = C₁₀ V_sig + C₁₁, saturated to [0, max_output_v] [V]."""
    v_sig = require_finite('v_sig_v', v_sig_v)
    gain = require_positive('gain_c10', gain_c10)
    offset = require_finite('offset_c11_v', offset_c11_v)
    v_max = require_positive('max_output_v', max_output_v)
    return min(max(gain * v_sig + offset, 0.0), v_max)


def amplifier_input_for_output_v(v_kv: float, gain_c10: float, offset_c11_v: float) -> float:
    """Inverse of Eq. 12: V_sig = (V_kv - C₁₁) / C₁₀ [V] (negative below the offset C₁₁)."""
    v = require_finite('v_kv', v_kv)
    gain = require_positive('gain_c10', gain_c10)
    offset = require_finite('offset_c11_v', offset_c11_v)
    return (v - offset) / gain


class HighVoltageAmplifier:
    """Eq. 12 with saturation, first-order lag, slew-rate limit and an enable input.

    Args:
        gain_c10: C₁₀ [V/V], > 0.
        offset_c11_v: C₁₁ [V].
        max_output_v: saturation V_max [V], > 0.
        tau_s: first-order time constant [s], >= 0 (0: no lag, slew only).
        slew_v_per_s: maximum |dV/dt| of the output [V/s], > 0.
    """

    __slots__ = ('gain_c10', 'offset_c11_v', 'max_output_v', 'tau_s', 'slew_v_per_s',
                 '_v', '_dt', '_lag', '_max_step')

    def __init__(self, gain_c10: float = 1071.0, offset_c11_v: float = 210.0, max_output_v: float = 10_000.0,
                 tau_s: float = 0.01, slew_v_per_s: float = 20_000.0) -> None:
        self.gain_c10 = require_positive('gain_c10', gain_c10)
        self.offset_c11_v = require_finite('offset_c11_v', offset_c11_v)
        self.max_output_v = require_positive('max_output_v', max_output_v)
        self.tau_s = require_non_negative('tau_s', tau_s)
        self.slew_v_per_s = require_positive('slew_v_per_s', slew_v_per_s)
        self._v = 0.0
        self._dt = math.nan
        self._lag = 0.0
        self._max_step = 0.0

    @property
    def output_v(self) -> float:
        """The present output voltage V_kv [V]."""
        return self._v

    def target_v(self, v_sig_v: float, enabled: bool) -> float:
        """The steady-state output for this input: Eq. 12 saturated, or 0 V when disabled [V]."""
        if not enabled:
            return 0.0
        return min(max(self.gain_c10 * v_sig_v + self.offset_c11_v, 0.0), self.max_output_v)

    def reset(self) -> None:
        """Output to 0 V (discharged)."""
        self._v = 0.0

    def collapse(self) -> None:
        """The load shorted (film breakdown): the output falls to 0 V at once."""
        self._v = 0.0

    def step(self, v_sig_v: float, enabled: bool, dt_s: float) -> float:
        """Advance by ``dt_s`` with the input held at ``v_sig_v``; return the new output [V].

        The first-order step is exact for a constant target,
        v ← T + (v - T) e^{-Δt/τ}, and the change is then clipped to ±slew·Δt.
        """
        if dt_s != self._dt:
            require_positive('dt_s', dt_s)
            self._dt = dt_s
            self._lag = 1.0 - math.exp(-dt_s / self.tau_s) if self.tau_s > 0.0 else 1.0
            self._max_step = self.slew_v_per_s * dt_s
        if v_sig_v != v_sig_v or v_sig_v in (math.inf, -math.inf):
            raise ValueError(f'v_sig_v must be finite, got {v_sig_v!r}')
        if enabled:
            target = self.gain_c10 * v_sig_v + self.offset_c11_v
            if target < 0.0:
                target = 0.0
            elif target > self.max_output_v:
                target = self.max_output_v
        else:
            target = 0.0
        change = (target - self._v) * self._lag
        limit = self._max_step
        if change > limit:
            change = limit
        elif change < -limit:
            change = -limit
        self._v += change
        return self._v
