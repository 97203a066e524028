"""The parts of the control loop between the plant and the law that are not the plant.

The offline closed loop (:mod:`deap_sim.closed_loop`) and the linear loop
model (:mod:`deap_control.loop_model`) both describe the loop with
:class:`LoopElements`: the sample period, the transport delay, the
controller's measurement low-pass and the HV driver's clamp and slew limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from deap_common.checks import require_non_negative, require_positive

from .laws.limits import OutputLimits


@dataclass(frozen=True)
class LoopElements:
    """The parts of the loop between plant and law that are not the plant.

    The defaults are the loop the default gains were tuned in. The 3 Hz
    low-pass is what the load cell's noise asks for: the simulated cell has
    6.7 mN rms of noise (0.03 % of full scale), the 1 % settling band of a
    0.3 N step is ±3 mN, and a first-order 3 Hz filter brings the noise the
    law sees to about 0.65 mN rms (6.7 mN · √(π/2 · 3 Hz / 500 Hz)). It is
    the controller's own filter (:class:`~deap_control.laws.filters.FirstOrderLowPass`,
    the ``force_controller`` parameter ``measurement_lowpass_hz``); the
    load-cell driver publishes the raw force. The slew limit is the HV
    driver's (``hv_amplifier`` ``slew_rate_v_per_s``) on V_sig, applied on
    top of the amplifier's own 20 kV/s (≈ 18.7 V/s of V_sig, in the plant).

    Attributes:
        sample_period_s: load-cell sample period, also the control period [s].
        delay_samples: whole sample periods between a sample and the moment
            its command reaches the amplifier, beyond the zero-order hold.
        lowpass_cutoff_hz: cut-off of the controller's first-order low-pass
            on the measured force; 0 = off [Hz].
        driver_slew_v_per_s: the HV driver's limit on the rate of change of
            V_sig, applied once per sample period; 0 = none [V/s].
        driver_v_sig_limit_v: the HV driver's clamp of V_sig (its
            ``v_sig_limit_v``, (v_kv_max_v − C11)/C10 = 6.76 V by default); 0 =
            none, the amplifier's 0–10 V input range alone (the loop the default
            gains and the paper staircase were judged in) [V].
    """

    sample_period_s: float = 1e-3
    delay_samples: int = 1
    lowpass_cutoff_hz: float = 3.0
    driver_slew_v_per_s: float = 20.0
    driver_v_sig_limit_v: float = 0.0

    def __post_init__(self) -> None:
        require_positive('sample_period_s', self.sample_period_s)
        if isinstance(self.delay_samples, bool) or not isinstance(self.delay_samples, int) \
                or self.delay_samples < 0:
            raise ValueError(f'delay_samples must be an integer >= 0, got {self.delay_samples!r}')
        require_non_negative('lowpass_cutoff_hz', self.lowpass_cutoff_hz)
        require_non_negative('driver_slew_v_per_s', self.driver_slew_v_per_s)
        require_non_negative('driver_v_sig_limit_v', self.driver_v_sig_limit_v)

    @classmethod
    def with_driver_defaults(cls, **changes: Any) -> LoopElements:
        """The default loop with the HV driver's default clamp too (``hv_amplifier``'s
        ``v_kv_max_v`` 7450 V, C10 1071, C11 210 V through Eq. 12: 6.760 V)."""
        return cls(**{'driver_v_sig_limit_v': (7450.0 - 210.0) / 1071.0, **changes})


def driver_limits(limits: OutputLimits, elements: LoopElements) -> OutputLimits:
    """``limits`` tightened to the HV driver of ``elements``, as the controller node does
    from ``/hv_amplifier/status`` (:func:`deap_control.settings.limits`)."""
    max_v = limits.max_v
    if elements.driver_v_sig_limit_v > 0.0:
        max_v = max(min(max_v, elements.driver_v_sig_limit_v), limits.min_v + 1e-6)
    rate = limits.max_rate_v_per_s
    if elements.driver_slew_v_per_s > 0.0:
        rate = elements.driver_slew_v_per_s if rate <= 0.0 else min(rate, elements.driver_slew_v_per_s)
    return OutputLimits(min_v=limits.min_v, max_v=max_v, max_rate_v_per_s=rate,
                        max_dt_s=limits.max_dt_s)
