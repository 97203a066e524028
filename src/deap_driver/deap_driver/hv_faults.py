"""The faults of the HV safety core (:mod:`.hv_safety`): their codes, a latched fault, the coarse state."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum


class FaultCode(IntEnum):
    """Why the output was forced to zero. The integer is stable (diagnostics, bags)."""

    NONE = 0
    INVALID_COMMAND = 1
    COMMAND_TIMEOUT = 2
    SENSOR_STALE = 3
    BREAKDOWN = 4
    OVER_CURRENT = 5
    BACKEND = 6
    EXTERNAL = 7
    DRIVER_STALL = 8
    OSCILLATION = 9
    MONITOR_INVALID = 10


#: Faults after which the output ramps down at the slew limit instead of stepping to 0: the
#: film is intact and the amplifier works, so the orderly way down is the gentle one.
RAMPED_FAULTS = frozenset({FaultCode.OSCILLATION})


@dataclass(frozen=True)
class Fault:
    """A latched fault: code, human-readable reason, time it was latched [s]."""

    code: FaultCode
    reason: str
    time_s: float


class HvState(str, Enum):
    """Coarse state for diagnostics. FAULT wins over the arm flag."""

    DISARMED = 'disarmed'
    ARMED = 'armed'
    FAULT = 'fault'
