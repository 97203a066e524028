"""The simulated bench's wires as direct calls, for nodes that share one process (no rclpy).

In the composed bench (``ros2 run deap_bench bench``) the plant and the ``sim``
backends of the two drivers run in one process on one executor. There the
wires of :mod:`deap_common.wires` need no DDS: the plant hands each bridge
sample to the load cell, and the HV driver its DAC value and enable level to
the plant, by a call. Each wire of a :class:`WireBus` has one receiver; the
sender calls :meth:`Wire.send`, which calls the receiver at once, in the
sender's thread (the process's one executor thread), or does nothing while no
receiver is connected (a wire with nothing at its end).

The wire topics stay as what an oscilloscope probe is: each sender still
publishes on its wire's topic while that topic has a subscriber (a test, ``ros2
topic echo``), so the signals can be watched in both arrangements. With one
process per node there is no bus, and the wires are the topics alone.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Wire:
    """One wire: a sender's :meth:`send` calls the one receiver connected to it."""

    __slots__ = ('name', '_receiver')

    def __init__(self, name: str) -> None:
        self.name = name
        self._receiver: Callable[..., None] | None = None

    @property
    def connected(self) -> bool:
        """True while a receiver is connected."""
        return self._receiver is not None

    def connect(self, receiver: Callable[..., None]) -> None:
        """Make ``receiver`` this wire's receiver.

        Raises:
            ValueError: another receiver is connected (a wire has one end).
        """
        if self._receiver is not None and self._receiver != receiver:
            raise ValueError(f'wire {self.name} has a receiver already')
        self._receiver = receiver

    def disconnect(self, receiver: Callable[..., None]) -> None:
        """Take ``receiver`` off this wire, if it is the one connected."""
        if self._receiver == receiver:
            self._receiver = None

    def send(self, *values: Any) -> bool:
        """Hand ``values`` to the receiver now; False (and nothing done) if none is connected."""
        receiver = self._receiver
        if receiver is None:
            return False
        receiver(*values)
        return True


class WireBus:
    """The wires of one simulated bench, by name (:mod:`deap_common.wires`' names)."""

    def __init__(self) -> None:
        self._wires: dict[str, Wire] = {}

    def wire(self, name: str) -> Wire:
        """The wire ``name``, the same object for every caller."""
        wire = self._wires.get(name)
        if wire is None:
            wire = self._wires[name] = Wire(name)
        return wire


__all__ = ['Wire', 'WireBus']
