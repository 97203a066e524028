"""The load cell and its acquisition: Eq. 14 plus noise, offset and ADC quantisation.

Eq. 14: V_f = C₂ F with C₂ = 3 mV / 22.24 N (a 5 lbf bridge with 3 mV full
scale, the paper's value), accuracy ±0.03 % FS. The simulated cell adds
Gaussian noise (default 0.03 % of the 3 mV full scale, 0.9 µV rms, about
6.7 mN) and an optional bridge offset, then quantises with the ADC assumed
here: a 24-bit bridge converter with a ×128 input gain and a 5 V reference
(the HX711 class commonly used with such cells), whose input range is
±0.5·5 V/128 = ±19.53 mV, so one LSB is 39.06 mV / 2²⁴ = 2.33 nV (17 µN).
The output is the bridge signal in volts as the ADC reads it (code × LSB),
saturating at the ends of the range.
"""

from __future__ import annotations

import random

from deap_common.checks import require_finite, require_non_negative, require_positive


def load_cell_signal_v(force_n: float, sensitivity_v_per_n: float) -> float:
    """Eq. 14: V_f = C₂ F [V]."""
    return require_positive('sensitivity_v_per_n', sensitivity_v_per_n) * require_finite('force_n', force_n)


def quantise_v(signal_v: float, adc_bits: int, adc_range_v: float) -> float:
    """Quantise a bridge signal like a bipolar ADC of ``adc_bits`` over ±``adc_range_v`` [V].

    Rounds to the nearest code, saturates at the end codes (-2^(n-1) … 2^(n-1)-1)
    and returns code × LSB with LSB = 2·range / 2^n.
    """
    signal = require_finite('signal_v', signal_v)
    if isinstance(adc_bits, bool) or int(adc_bits) != adc_bits or not 2 <= adc_bits <= 32:
        raise ValueError(f'adc_bits must be an integer in [2, 32], got {adc_bits!r}')
    rng = require_positive('adc_range_v', adc_range_v)
    lsb = 2.0 * rng / (1 << int(adc_bits))
    half = 1 << (int(adc_bits) - 1)
    code = round(signal / lsb)
    code = min(max(code, -half), half - 1)
    return code * lsb


class LoadCell:
    """A noisy, offset, quantised load cell (module docstring).

    Args:
        sensitivity_v_per_n: C₂ [V/N], > 0.
        noise_rms_v: standard deviation of the additive Gaussian noise [V], >= 0.
        offset_v: bridge output at zero force [V].
        adc_bits: ADC resolution [bits], 2–32.
        adc_range_v: ADC input range ±adc_range_v [V], > 0.
        rng: the random generator (seeded by the caller for reproducible runs).
    """

    __slots__ = ('sensitivity_v_per_n', 'noise_rms_v', 'offset_v', 'adc_bits', 'adc_range_v',
                 '_rng', '_lsb', '_inv_lsb', '_min_code', '_max_code')

    def __init__(self, sensitivity_v_per_n: float, noise_rms_v: float, offset_v: float = 0.0,
                 adc_bits: int = 24, adc_range_v: float = 0.01953125, rng: random.Random | None = None) -> None:
        self.sensitivity_v_per_n = require_positive('sensitivity_v_per_n', sensitivity_v_per_n)
        self.noise_rms_v = require_non_negative('noise_rms_v', noise_rms_v)
        self.offset_v = require_finite('offset_v', offset_v)
        quantise_v(0.0, adc_bits, adc_range_v)  # validates both
        self.adc_bits = int(adc_bits)
        self.adc_range_v = float(adc_range_v)
        self._rng = rng if rng is not None else random.Random(0)
        self._lsb = 2.0 * self.adc_range_v / (1 << self.adc_bits)
        self._inv_lsb = 1.0 / self._lsb
        self._max_code = (1 << (self.adc_bits - 1)) - 1
        self._min_code = -(1 << (self.adc_bits - 1))

    @property
    def lsb_v(self) -> float:
        """One ADC step [V]."""
        return self._lsb

    @property
    def rng(self) -> random.Random:
        return self._rng

    def read_v(self, force_n: float) -> float:
        """One acquisition: Eq. 14 + offset + noise, quantised [V]."""
        signal = self.sensitivity_v_per_n * force_n + self.offset_v
        if self.noise_rms_v > 0.0:
            signal += self._rng.gauss(0.0, self.noise_rms_v)
        code = round(signal * self._inv_lsb)
        if code > self._max_code:
            code = self._max_code
        elif code < self._min_code:
            code = self._min_code
        return code * self._lsb
