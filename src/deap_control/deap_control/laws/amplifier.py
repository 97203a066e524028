"""The amplifier-offset compensation of the paper's Eq. 18, from the amplifier model of Eq. 12.

The HV amplifier puts out V_kv = C_10 V_Nsig + C_11 (Eq. 12; the paper:
C_10 ≈ 1071, C_11 ≈ 210 V). The nonlinear law asks for a high voltage
V_kv = 1000 · V_sig' (:data:`HIGH_VOLTAGE_PER_V`) and sends the command

    V_Nsig = (V_sig' − C_11/1000) / (C_10/1000) = (V_kv − C_11) / C_10     (Eq. 18)

so that the amplifier's offset C_11 and gain C_10 cancel: the electrostatic
force then follows the PID output linearly (Eq. 19).
"""

from __future__ import annotations

from deap_common.checks import require_finite, require_positive

HIGH_VOLTAGE_PER_V = 1000.0
"""V_kv per volt of V_sig' in Eq. 18: the scheduled PID output q asks for V_kv = 1000 g q [V/V]."""


class AmplifierCompensation:
    """Eq. 12 both ways: the command V_Nsig for a high voltage (Eq. 18) and the high voltage of a command.

    Args:
        gain_c10: C_10 of Eq. 12 [V/V].
        offset_c11_v: C_11 of Eq. 12 [V].
    """

    __slots__ = ('_gain_c10', '_offset_c11_v')

    def __init__(self, gain_c10: float, offset_c11_v: float) -> None:
        self._gain_c10 = require_positive('amplifier_gain_c10', gain_c10)
        self._offset_c11_v = require_finite('amplifier_offset_c11_v', offset_c11_v)

    @property
    def gain_c10(self) -> float:
        """C_10 [V/V]."""
        return self._gain_c10

    @property
    def offset_c11_v(self) -> float:
        """C_11 [V]."""
        return self._offset_c11_v

    def command_v(self, high_voltage_v: float) -> float:
        """V_Nsig = (V_kv − C_11)/C_10, the command for a high voltage (Eq. 18) [V]."""
        return (high_voltage_v - self._offset_c11_v) / self._gain_c10

    def high_voltage_v(self, command_v: float) -> float:
        """V_kv = C_10 V_Nsig + C_11, the high voltage of a command (Eq. 12) [V]."""
        return command_v * self._gain_c10 + self._offset_c11_v
