"""The film's viscoelastic creep (the paper's Figs. 10–11), predicted and compensated.

At a constant voltage the force drop of the clamped film keeps growing for
minutes: "after having reached a low desired force (corresponding to high
voltages), the controller output has to slowly drift to guarantee a constant
generated force". The film model holds it as a quasi-linear viscoelastic
creep of the Eq. 13 force (:mod:`deap_model.viscoelastic`): the drop the
load cell sees is

    y(t) = ∫ K(t − s) dx(s),   K(t) = 1 + κ (1 − Σ (g_i/Σg) e^(−t/τ_i)),

with x = c V²/z the instantaneous electrostatic force (Eq. 13), g_i, τ_i the
Prony series of the film's relaxation and κ its long-term creep fraction.

* :class:`CreepPredictor` runs that hereditary integral on the force a law
  applies (O(1) per sample) and so knows, before each step, the part of the
  drop the history adds, Δ = y − x.
* :class:`CreepCompensation` turns Δ into the voltage correction of the
  ``creep_compensated`` law: asked for V_q, it applies the voltage whose
  instantaneous force is c V_q²/z − Δ,

      V_kv = sign(V_q) √(max(V_q² − Δ z/c, 0)),

  so that the drop, creep included, is what V_q asked for.
"""

from __future__ import annotations

import math

from deap_common.checks import require_finite, require_non_negative, require_positive
from deap_common.params import ParamSpec
from deap_model import HereditaryFilter, Parameters, PronyKernel, prony_series

CREEP_GAIN_SPEC = ParamSpec(
    'creep_compensation_gain', 1.0, 'Fraction of the film model\'s viscoelastic creep (Prony '
    'series and creep fraction, Figs. 10-11) fed forward; 0 = none', '', min=0.0, max=2.0)
"""The tunable that scales Δ (1 = the film model's creep, 0 = none)."""


def creep_kernel(film: Parameters) -> PronyKernel:
    """The film model's creep kernel K(t) of the Eq. 13 force (module docstring)."""
    return prony_series(film).creep_kernel(film.electrostatic_creep_fraction)


class CreepPredictor:
    """The hereditary integral of the applied Eq. 13 force, and the drop its history adds.

    Call :meth:`advance` at each sample stamp (the force applied since the
    last stamp was held, zero-order), then :meth:`apply` with the force the
    new command applies until the next. :attr:`history_drop_n` is
    ``gain`` × (y − x): what the creep adds to the drop of the force applied
    now [N].

    Args:
        kernel: K(t) of the creep, K(0) = 1.
        gain: the fraction of the predicted creep reported, >= 0.
    """

    __slots__ = ('_filter', '_gain', '_x', '_stamp_s')

    def __init__(self, kernel: PronyKernel, gain: float = 1.0) -> None:
        self._filter = HereditaryFilter(kernel)
        self._gain = require_non_negative('gain', gain)
        self.reset()

    @property
    def gain(self) -> float:
        """The fraction of the predicted creep reported [-]."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = require_non_negative('gain', value)

    @property
    def kernel(self) -> PronyKernel:
        """K(t)."""
        return self._filter.kernel

    def reset(self, electrostatic_force_n: float = 0.0) -> None:
        """Forget the history: the film is relaxed at this force (held for ever) [N]."""
        self._x = require_finite('electrostatic_force_n', electrostatic_force_n)
        self._filter.reset(self._x)
        self._stamp_s: float | None = None

    def advance(self, stamp_s: float) -> None:
        """Move to ``stamp_s`` with the last applied force held (a stamp that does not advance: nothing)."""
        last = self._stamp_s
        if last is None:
            self._stamp_s = stamp_s
        elif stamp_s > last:
            self._filter.step(self._x, stamp_s - last)
            self._stamp_s = stamp_s

    def apply(self, electrostatic_force_n: float) -> None:
        """The force applied from the present stamp on [N]."""
        self._x = electrostatic_force_n

    @property
    def history_drop_n(self) -> float:
        """``gain`` × (y − x): the creep's part of the drop at the force applied now [N]."""
        return self._gain * (self._filter.output - self._x) if self._stamp_s is not None else 0.0

    @property
    def total_drop_n(self) -> float:
        """y: the predicted drop, creep included (without ``gain``) [N]."""
        return self._filter.output


class CreepCompensation:
    """The high voltage whose drop, creep included, is what a voltage V_q asks for (module docstring).

    :meth:`update` takes Δ and z once per step; :meth:`high_voltage_v` and
    its inverse :meth:`requested_high_voltage_v` then apply the correction
    Δ z/c [V²] of that step.

    Args:
        electrostatic_coefficient_f: c of Eq. 13, F_es = c V²/z [F].
    """

    __slots__ = ('_c', '_creep_v2')

    def __init__(self, electrostatic_coefficient_f: float) -> None:
        self._c = require_positive('electrostatic_coefficient_f', electrostatic_coefficient_f)
        self._creep_v2 = 0.0

    @property
    def creep_v2(self) -> float:
        """Δ z/c, the correction of V² in use [V²]."""
        return self._creep_v2

    def update(self, history_drop_n: float, thickness_m: float) -> None:
        """The correction for the drop Δ the history adds [N] at thickness z [m]."""
        self._creep_v2 = history_drop_n * thickness_m / self._c

    def high_voltage_v(self, requested_v: float) -> float:
        """V_kv = sign(V_q) √(max(V_q² − Δ z/c, 0)) for the requested V_q [V]."""
        v2 = requested_v * requested_v - self._creep_v2
        return math.copysign(math.sqrt(v2), requested_v) if v2 > 0.0 else 0.0

    def requested_high_voltage_v(self, high_voltage_v: float) -> float:
        """The V_q that :meth:`high_voltage_v` turns into ``high_voltage_v`` [V]."""
        v2 = high_voltage_v * high_voltage_v + self._creep_v2
        return math.copysign(math.sqrt(v2), high_voltage_v) if v2 > 0.0 else 0.0
