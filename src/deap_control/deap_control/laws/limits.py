"""The output limits on the command V_sig, shared by the force-control laws.

The laws run once per load-cell sample (1 kHz), so everything here is plain
Python floats; no numpy in the hot path. Their argument checks are
:mod:`deap_common.checks`.
"""

from __future__ import annotations

from dataclasses import dataclass

from deap_common.checks import require_finite, require_non_negative, require_positive

SATURATION_TOLERANCE_V = 1e-9
"""A command counts as limited (``ControlOutput.saturated``) only when the limits moved it by
more than this [V]; it absorbs the round-off of mapping a command back and forth."""


@dataclass(frozen=True)
class OutputLimits:
    """Limits on the command V_sig at the amplifier input (the paper's Fig. 3).

    ``min_v``/``max_v`` bound the command (the DAQ/amplifier input range is
    0–10 V). ``max_rate_v_per_s`` bounds how fast the command may change; 0
    disables the rate limit (a ROS parameter cannot hold None). ``max_dt_s``
    is the longest gap between two load-cell stamps still treated as one
    sample period; a longer gap re-synchronises the law
    (:class:`~.sample_clock.SampleClock`).

    The amplifier driver enforces its own absolute and slew limits whatever
    the law asks; these are the law's, and they feed its anti-windup. The
    controller node sets them to the driver's (its V_sig clamp and slew rate,
    from ``/hv_amplifier/status``; :func:`deap_control.settings.limits`), so
    the back-calculation tracks what the driver really applies.
    """

    min_v: float = 0.0
    max_v: float = 10.0
    max_rate_v_per_s: float = 0.0
    max_dt_s: float = 0.1

    def __post_init__(self) -> None:
        min_v = require_finite('min_v', self.min_v)
        max_v = require_finite('max_v', self.max_v)
        if not min_v < max_v:
            raise ValueError(f'min_v must be < max_v, got min_v={min_v:g}, max_v={max_v:g}')
        object.__setattr__(self, 'min_v', min_v)
        object.__setattr__(self, 'max_v', max_v)
        object.__setattr__(
            self, 'max_rate_v_per_s', require_non_negative('max_rate_v_per_s', self.max_rate_v_per_s))
        object.__setattr__(self, 'max_dt_s', require_positive('max_dt_s', self.max_dt_s))

    def apply(self, command_v: float, last_command_v: float | None, dt_s: float) -> float:
        """Clamp ``command_v`` to [min_v, max_v], then to the rate limit.

        The rate limit applies only when there is a previous command and a
        positive ``dt_s``; the result always lies in [min_v, max_v].
        """
        value = min(max(command_v, self.min_v), self.max_v)
        if self.max_rate_v_per_s > 0.0 and last_command_v is not None and dt_s > 0.0:
            step = self.max_rate_v_per_s * dt_s
            value = min(max(value, last_command_v - step), last_command_v + step)
            value = min(max(value, self.min_v), self.max_v)
        return value


def checked_limits(limits: OutputLimits) -> OutputLimits:
    """``limits``, or ``ValueError`` if it is not an :class:`OutputLimits`."""
    if not isinstance(limits, OutputLimits):
        raise ValueError(f'limits must be an OutputLimits, got {type(limits).__name__}')
    return limits
