"""Exceptions of the film model."""

from __future__ import annotations


class PullInError(ValueError):
    """The film has no stable equilibrium thickness: it is past pull-in.

    Raised where the Maxwell pressure (Eq. 1) grows faster with thinning than
    the film's elastic resistance (Eq. 5 or Eq. 9), so that the coupled
    equations have no root below the pre-stretched thickness. Physically the
    film collapses (electromechanical instability) and breaks down; the model
    never returns a thickness for such a state.

    Attributes:
        voltage_v: the voltage that was asked for [V].
        critical_voltage_v: the pull-in voltage of the same film, where known
            (NaN otherwise) [V].
    """

    def __init__(self, message: str, voltage_v: float, critical_voltage_v: float = float('nan')) -> None:
        super().__init__(message)
        self.voltage_v = voltage_v
        self.critical_voltage_v = critical_voltage_v
