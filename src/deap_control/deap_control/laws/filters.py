"""Signal filters of the controller, pure Python floats (one call per load-cell sample).

:class:`FirstOrderLowPass` is the controller-side low-pass on the measured
force. The load-cell driver publishes the raw calibrated force (the HV
driver's breakdown detector and the recorder need the unfiltered signal);
the controller smooths it before the law sees it, because the simulated
cell's 6.7 mN rms noise would otherwise swamp the ±3 mN settling band of a
0.3 N step (see :class:`deap_sim.closed_loop.LoopElements`).
"""

from __future__ import annotations

import math

from deap_common.checks import require_finite, require_non_negative


class FirstOrderLowPass:
    """First-order low-pass y' = (x − y)·2π f_c, exact for input held between samples.

    Each sample advances the output by

        y ← y + α (x − y),      α = 1 − exp(−2π f_c Δt),

    with Δt taken from the sample stamps, so irregular sampling is handled
    exactly (for a zero-order-held input). The first sample after
    construction or :meth:`reset` initialises the output to that sample.
    A cut-off of 0 Hz disables the filter: the output is the input.

    Args:
        cutoff_hz: cut-off frequency f_c [Hz], >= 0 (0 = off).
    """

    __slots__ = ('_cutoff_hz', '_omega', '_output', '_stamp_s')

    def __init__(self, cutoff_hz: float) -> None:
        self._cutoff_hz = 0.0
        self._omega = 0.0
        self.cutoff_hz = cutoff_hz
        self._output: float | None = None
        self._stamp_s = 0.0

    @property
    def cutoff_hz(self) -> float:
        """The cut-off f_c [Hz]; 0 = off."""
        return self._cutoff_hz

    @cutoff_hz.setter
    def cutoff_hz(self, value: float) -> None:
        """Change the cut-off live; the filter state is kept (no jump of the output)."""
        self._cutoff_hz = require_non_negative('cutoff_hz', value)
        self._omega = 2.0 * math.pi * self._cutoff_hz

    @property
    def output(self) -> float | None:
        """The last output, None before the first sample."""
        return self._output

    def reset(self) -> None:
        """Forget the state; the next sample initialises the output."""
        self._output = None

    def update(self, value: float, stamp_s: float) -> float:
        """Filter one sample taken at ``stamp_s`` [s]; return the new output.

        A stamp that does not advance (a duplicate or an out-of-order sample)
        leaves the output unchanged and is returned as it is.

        Raises:
            ValueError: ``value`` or ``stamp_s`` is not a finite number; the
                state is left unchanged.
        """
        value = require_finite('value', value)
        stamp_s = require_finite('stamp_s', stamp_s)
        output = self._output
        if output is None or self._omega == 0.0:
            self._output = value
            self._stamp_s = stamp_s
            return value
        dt_s = stamp_s - self._stamp_s
        if not dt_s > 0.0:
            return output
        output += -math.expm1(-self._omega * dt_s) * (value - output)
        self._output = output
        self._stamp_s = stamp_s
        return output
