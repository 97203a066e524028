"""The small interfaces between the driver nodes and their I/O backends (no rclpy).

A backend is only I/O: the drivers hold calibration and safety
(`deap_driver.load_cell_logic`, `deap_driver.hv_safety`). Two backends
exist per driver: ``sim`` (wire topics to the plant node) and ``serial``
(the acquisition board, see `deap_driver.protocol`).

Both interfaces are **polled**: the node calls them from its timers, and
the calls never block for long. A backend may run its own reader thread
(the serial ones do) and hand data over through a queue.

All times are seconds on the host's monotonic clock (``time.monotonic()``)
unless a backend documents another clock. A load-cell sample's time is when
it was taken, not when it arrived: the board's ``t_us`` on the serial
backend, the plant's stamp on the ``sim`` one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple


class BackendError(RuntimeError):
    """A backend could not start (e.g. the serial port does not exist)."""


class Sample(NamedTuple):
    """One load-cell sample: when it was taken [s] and the bridge signal [V]."""

    stamp_s: float
    signal_v: float


class AmplifierMonitor(NamedTuple):
    """The amplifier's latest monitor reading."""

    stamp_s: float       #: when it was received [s]
    hv_v: float          #: measured high voltage [V]
    current_a: float     #: measured output current [A]
    over_current: bool   #: an over-current was reported since the previous read
    # (a convenience: `AmplifierBackend.take_faults` is the authoritative fault source,
    # and reports faults even before the first monitor reading)


class BoardFault(NamedTuple):
    """A fault the amplifier (board) reported; it has already zeroed its output."""

    stamp_s: float  #: when it was received [s]
    code: str       #: e.g. ``OC`` over-current, ``OV`` over-voltage, ``WD`` watchdog
    text: str

    @property
    def over_current(self) -> bool:
        return self.code == 'OC'


class LoadCellBackend(ABC):
    """Source of load-cell samples."""

    @abstractmethod
    def read_available(self) -> list[Sample]:
        """All samples received since the previous call, oldest first; never blocks."""

    @property
    @abstractmethod
    def connected(self) -> bool:
        """False while the device is away (the driver then reports stale data)."""

    def stats(self) -> dict[str, int | float | str]:
        """Counters for diagnostics (backend specific); empty by default."""
        return {}

    @property
    def board_banner(self) -> str | None:
        """What the board said it is (its ``I`` banner, e.g. ``deap-board firmware 1.1``), None
        until it has said so (a board announces itself when it starts)."""
        return None

    @abstractmethod
    def close(self) -> None:
        """Release the device. Idempotent."""


class AmplifierBackend(ABC):
    """Sink of the amplifier input V_sig, its enable line and source of its monitor."""

    @abstractmethod
    def write(self, v_sig_v: float) -> bool:
        """Set the amplifier input [V] (0-10 V). Returns False when it could not be sent."""

    @abstractmethod
    def set_enabled(self, enabled: bool) -> bool:
        """Switch the HV output on or off. Returns False when it could not be sent."""

    @abstractmethod
    def read_monitor(self) -> AmplifierMonitor | None:
        """The latest monitor reading, or ``None`` before the first one; never blocks."""

    def take_faults(self) -> list[BoardFault]:
        """Faults reported since the previous call, oldest first; none by default."""
        return []

    @property
    @abstractmethod
    def connected(self) -> bool:
        """False while the amplifier link is away."""

    def stats(self) -> dict[str, int | float | str]:
        """Counters for diagnostics (backend specific); empty by default."""
        return {}

    @property
    def board_banner(self) -> str | None:
        """What the board said it is (its ``I`` banner, e.g. ``deap-board firmware 1.1``), None
        until it has said so (a board announces itself when it starts)."""
        return None

    @abstractmethod
    def close(self) -> None:
        """Set the output to 0, disable it and release the device. Idempotent."""
