"""The closed loop linearised at a set point: the paper's "model for the closed loop" (Sec. 5.3, Fig. 8).

About an operating point (set point F₀, voltage V₀ with F(V₀) = F₀) the bench is a
chain of linear elements, written here as polynomials in s (numpy, highest power
first). Around the loop, from the command V_sig to the force the law receives:

* the amplifier (Eq. 12): C₁₀ / (τ_a s + 1), its first-order lag; its slew limit is
  not linear and is not in the model: it bounds a sinusoid of the high voltage at
  frequency f to an amplitude slew / (2πf) (:attr:`LoopPoint.slew_amplitude_v`);
* the film: the static gain dF/dV at V₀ from the model (Eqs. 1, 9, 13; by a central
  difference of :func:`deap_model.static_force_n`, so the thinning of Eq. 9 is in
  it), -2 c V₀ / z for the constant-thickness film; the creep is far slower than the
  loop and is left out;
* the clamp mode (:mod:`deap_model.clamp_mode`), ω_n² / (s² + 2ζω_n s + ω_n²),
  if the parameters keep one;
* the electrostatic drive lag of the film (:attr:`~deap_model.Parameters.film_drive_tau_s`)
  if the parameters have one, 1 / (τ_d s + 1);
* the controller's measurement low-pass 1 / (τ_f s + 1), τ_f = 1 / (2π f_c);
* the transport delay, ``delay_samples + 1`` sample periods plus half a period for the
  zero-order hold, as a second-order Padé approximant;
* the PID of Eq. 11 in standard form with its filtered derivative,
  k_p (1 + 1/(T_i s) + T_d s / (T_f s + 1)) (the derivative acts on the measurement,
  which moves the zeros of the set-point response, not the poles).

The loop is reverse acting (a higher voltage lowers the force; the law's error is
measured minus set point), so with G = -dF/dV_sig > 0 the characteristic equation is
1 + C(s) G P(s) = 0 and its roots are the closed-loop poles. Since G ∝ V₀ rises as
the set point falls, a PID tuned at 4.0 N meets a loop gain up to twice as high at
2.5 N: :func:`pole_sweep` gives the poles against the set point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deap_model import DEFAULT_PARAMETERS, Parameters, static_force_n, voltage_for_force_v

from .laws.pid_core import PidGains
from .loop_elements import LoopElements


def _zeta(p: complex) -> float:
    return -p.real / abs(p) if abs(p) > 0 else math.nan


def _mul(*polys: np.ndarray) -> np.ndarray:
    out = np.array([1.0])
    for p in polys:
        out = np.polymul(out, p)
    return out


def plant_gain_n_per_v(setpoint_n: float, params: Parameters = DEFAULT_PARAMETERS) -> tuple[float, float]:
    """(V₀, dF/dV_sig) at the static operating point of ``setpoint_n``: [V], [N per volt of V_sig].

    dF/dV_sig = C₁₀ dF/dV_kv, the film's slope by a central difference of the static
    force (Eqs. 1, 9, 13), negative (the force falls as the voltage rises).
    """
    v0 = voltage_for_force_v(setpoint_n, params)
    dv = max(1.0, 1e-4 * v0)
    lo = max(0.0, v0 - dv)
    slope = (static_force_n(v0 + dv, params) - static_force_n(lo, params)) / (v0 + dv - lo)
    return v0, slope * params.amplifier_gain_c10


@dataclass(frozen=True)
class LoopPoint:
    """The linearised loop at one set point.

    Attributes:
        setpoint_n: F₀ [N].
        voltage_v: V₀ [V].
        plant_gain_n_per_v: dF/dV_sig at V₀ [N/V], < 0.
        poles: the closed-loop poles [rad/s], complex.
        dominant: the oscillatory pole with the largest real part (NaN if none) [rad/s].
        slew_amplitude_v: the largest high-voltage amplitude the amplifier's slew limit
            allows at the dominant pole's frequency [V].
        slow: the least damped oscillatory pole below half the clamp mode's frequency
            (below 20 Hz without a mode): the loop's own ring, the one of Fig. 8 (NaN if
            none) [rad/s].
        clamp: the oscillatory pole nearest the clamp mode's open-loop pole (NaN without a
            mode) [rad/s].
    """

    setpoint_n: float
    voltage_v: float
    plant_gain_n_per_v: float
    poles: np.ndarray
    dominant: complex
    slew_amplitude_v: float
    slow: complex = complex(math.nan, math.nan)
    clamp: complex = complex(math.nan, math.nan)

    @property
    def frequency_hz(self) -> float:
        """Damped frequency of the dominant pole, |Im| / 2π [Hz]."""
        return abs(self.dominant.imag) / (2 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """ζ = -Re / |p| of the dominant pole (< 0: the loop is unstable) [-]."""
        return -self.dominant.real / abs(self.dominant) if abs(self.dominant) > 0 else math.nan

    @property
    def slow_frequency_hz(self) -> float:
        """Damped frequency of the slow pole pair, |Im| / 2π [Hz]."""
        return abs(self.slow.imag) / (2 * math.pi)

    @property
    def slow_damping_ratio(self) -> float:
        """ζ of the slow pole pair [-]."""
        return _zeta(self.slow)

    @property
    def clamp_damping_ratio(self) -> float:
        """ζ of the clamp mode's closed-loop pole pair [-]."""
        return _zeta(self.clamp)

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))


def loop_polynomials(gains: PidGains, plant_gain_n_per_v: float, params: Parameters = DEFAULT_PARAMETERS,
                     elements: LoopElements | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(numerator, denominator) of the open loop C(s) G P(s), highest power first (module doc)."""
    elements = LoopElements() if elements is None else elements
    g = -plant_gain_n_per_v
    # PID: kp (Ti s (Tf s + 1) + (Tf s + 1) + Ti Td s²) / (Ti s (Tf s + 1))
    kp, ti, td, tf = gains.kp, gains.ti_s, gains.td_s, gains.derivative_filter_s
    if ti > 0:
        c_num = kp * np.polyadd(np.polyadd(_mul([ti, 0.0], [tf, 1.0]), [tf, 1.0]), [ti * td, 0.0, 0.0])
        c_den = _mul([ti, 0.0], [tf, 1.0])
    else:
        c_num = kp * np.polyadd([tf, 1.0], [td, 0.0])
        c_den = np.array([tf, 1.0])
    num, den = [c_num * g], [c_den]
    if params.amplifier_tau_s > 0:
        den.append(np.array([params.amplifier_tau_s, 1.0]))
    f_mode = params.clamp_mode_frequency_hz
    if f_mode > 0:
        w = 2 * math.pi * f_mode
        num.append(np.array([w * w]))
        den.append(np.array([1.0, 2 * params.clamp_mode_damping_ratio * w, w * w]))
    tau_d = getattr(params, 'film_drive_tau_s', 0.0)
    if tau_d > 0:
        den.append(np.array([tau_d, 1.0]))
    if elements.lowpass_cutoff_hz > 0:
        den.append(np.array([1.0 / (2 * math.pi * elements.lowpass_cutoff_hz), 1.0]))
    delay = (elements.delay_samples + 1.5) * elements.sample_period_s
    if delay > 0:
        num.append(np.array([delay ** 2 / 12, -delay / 2, 1.0]))
        den.append(np.array([delay ** 2 / 12, delay / 2, 1.0]))
    return _mul(*num), _mul(*den)


def loop_point(gains: PidGains, setpoint_n: float, params: Parameters = DEFAULT_PARAMETERS,
               elements: LoopElements | None = None) -> LoopPoint:
    """The closed-loop poles of the standard PID with ``gains`` at ``setpoint_n`` (module docstring)."""
    v0, gain = plant_gain_n_per_v(setpoint_n, params)
    num, den = loop_polynomials(gains, gain, params, elements)
    poles = np.roots(np.polyadd(den, num))
    osc = poles[np.abs(poles.imag) > 1e-6]
    dominant = complex(osc[np.argmax(osc.real)]) if len(osc) else complex(math.nan, math.nan)
    w = abs(dominant.imag)
    slew = params.amplifier_slew_v_per_s / w if w > 0 else math.inf
    nan = complex(math.nan, math.nan)
    w_mode = 2 * math.pi * params.clamp_mode_frequency_hz
    upper = osc[osc.imag > 0]
    below = upper[upper.imag < (0.5 * w_mode if w_mode > 0 else 2 * math.pi * 20.0)]
    slow = complex(min(below, key=_zeta)) if len(below) else nan
    clamp = nan
    if w_mode > 0 and len(upper):
        zm = params.clamp_mode_damping_ratio
        open_pole = complex(-zm * w_mode, w_mode * math.sqrt(max(0.0, 1 - zm * zm)))
        clamp = complex(upper[np.argmin(np.abs(upper - open_pole))])
    return LoopPoint(setpoint_n=setpoint_n, voltage_v=v0, plant_gain_n_per_v=gain, poles=poles,
                     dominant=dominant, slew_amplitude_v=slew, slow=slow, clamp=clamp)


def pole_sweep(gains: PidGains, setpoints_n: Sequence[float], params: Parameters = DEFAULT_PARAMETERS,
               elements: LoopElements | None = None) -> list[LoopPoint]:
    """:func:`loop_point` at each set point (the poles against the set point, Fig. 8 explained)."""
    return [loop_point(gains, float(f), params, elements) for f in setpoints_n]


__all__ = ['LoopPoint', 'loop_point', 'loop_polynomials', 'plant_gain_n_per_v', 'pole_sweep']
