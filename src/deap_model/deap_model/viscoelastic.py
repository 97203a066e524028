"""Viscoelasticity of VHB: Prony-series kernels and their recursive (O(1)) update.

Quasi-linear viscoelasticity (QLV, Fung): the response y(t) to an input
history x(t) (the instantaneous elastic force or stress) is the hereditary
integral

    y(t) = ∫ K(t - s) dx(s),      K(t) = c_∞ + Σ_i c_i exp(-t/τ_i).

* Stress relaxation (the "soft decrease of the measured force" after each
  stretch step, Fig. 5): K = G, the normalised relaxation function,
  G(0) = 1, G(∞) = g_∞ = 1 - Σ g_i, c_i = g_i >= 0.
* Electrostatic creep of the clamped film (the slow drift at constant voltage
  that the controller compensates, Figs. 10–11): the Maxwell stress spreads
  the electroded film against the passive film around it; that resisting
  stress relaxes with the same time constants, so the force drop grows from
  F_es to (1 + κ) F_es: K(0) = 1, K(∞) = 1 + κ, c_∞ = 1 + κ, c_i = -κ g_i/Σg.

For piecewise-constant input between samples the recursion

    h_i ← exp(-Δt/τ_i) h_i + c_i (x_n - x_{n-1}),    y_n = c_∞ x_n + Σ_i h_i

is exact and costs O(1) per sample; :func:`hereditary_response` runs the same
recursion over a whole array with ``scipy.signal.lfilter``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from deap_common.checks import require_finite, require_non_negative, require_positive


@dataclass(frozen=True)
class PronySeries:
    """Normalised relaxation function G(t) = g_∞ + Σ g_i exp(-t/τ_i), G(0) = 1.

    Attributes:
        weights: g_i, each >= 0, with Σ g_i < 1 [-].
        tau_s: τ_i, each > 0 [s].
    """

    weights: tuple[float, ...]
    tau_s: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.tau_s):
            raise ValueError(f'weights and tau_s must have the same length, got {len(self.weights)} '
                             f'and {len(self.tau_s)}')
        for i, (g, tau) in enumerate(zip(self.weights, self.tau_s)):
            require_non_negative(f'weights[{i}]', g)
            require_positive(f'tau_s[{i}]', tau)
        if not sum(self.weights) < 1.0:
            raise ValueError(f'sum of weights must be < 1 (g_inf > 0), got {sum(self.weights)!r}')

    @property
    def g_inf(self) -> float:
        """Long-term fraction G(∞) = 1 - Σ g_i [-]."""
        return 1.0 - sum(self.weights)

    def relaxation(self, t_s: ArrayLike):
        """G(t) for t >= 0 [-]."""
        t = np.asarray(t_s, dtype=float)
        if np.any(t < 0.0) or not np.all(np.isfinite(t)):
            raise ValueError('t_s must be finite and >= 0')
        result = np.full(t.shape, self.g_inf)
        for g, tau in zip(self.weights, self.tau_s):
            result = result + g * np.exp(-t / tau)
        return float(result) if result.ndim == 0 else result

    def relaxation_kernel(self) -> PronyKernel:
        """K = G: stress relaxation (Fig. 5)."""
        return PronyKernel(self.g_inf, tuple(self.weights), tuple(self.tau_s))

    def creep_kernel(self, creep_fraction: float) -> PronyKernel:
        """K(t) = 1 + κ (1 - Σ (g_i/Σg) exp(-t/τ_i)): a load that creeps by κ (Figs. 10–11)."""
        kappa = require_non_negative('creep_fraction', creep_fraction)
        total = sum(self.weights)
        if total == 0.0 or kappa == 0.0:
            return PronyKernel(1.0, tuple(0.0 for _ in self.weights), tuple(self.tau_s))
        return PronyKernel(1.0 + kappa, tuple(-kappa * g / total for g in self.weights), tuple(self.tau_s))


@dataclass(frozen=True)
class PronyKernel:
    """K(t) = c_∞ + Σ c_i exp(-t/τ_i), the kernel of the hereditary integral (module docstring)."""

    c_inf: float
    coefficients: tuple[float, ...]
    tau_s: tuple[float, ...]

    def __post_init__(self) -> None:
        require_finite('c_inf', self.c_inf)
        if len(self.coefficients) != len(self.tau_s):
            raise ValueError('coefficients and tau_s must have the same length')
        for i, (c, tau) in enumerate(zip(self.coefficients, self.tau_s)):
            require_finite(f'coefficients[{i}]', c)
            require_positive(f'tau_s[{i}]', tau)

    @property
    def instantaneous(self) -> float:
        """K(0) [-]."""
        return self.c_inf + sum(self.coefficients)

    def __call__(self, t_s: ArrayLike):
        """K(t) [-]."""
        t = np.asarray(t_s, dtype=float)
        result = np.full(t.shape, self.c_inf)
        for c, tau in zip(self.coefficients, self.tau_s):
            result = result + c * np.exp(-t / tau)
        return float(result) if result.ndim == 0 else result


class HereditaryFilter:
    """Recursive, O(1)-per-sample hereditary integral y = ∫ K(t-s) dx(s) (module docstring).

    The filter starts *relaxed* at ``initial_input``: the input has held that
    value forever, so the output is c_∞ · initial_input.
    """

    __slots__ = ('_kernel', '_h', '_decay', '_dt', '_x', '_y')

    def __init__(self, kernel: PronyKernel, initial_input: float = 0.0) -> None:
        self._kernel = kernel
        self._dt = math.nan
        self._decay: list[float] = []
        self.reset(initial_input)

    @property
    def kernel(self) -> PronyKernel:
        return self._kernel

    @property
    def output(self) -> float:
        """The last output y."""
        return self._y

    @property
    def internal_states(self) -> tuple[float, ...]:
        """h_i, the not-yet-relaxed parts of the response."""
        return tuple(self._h)

    def reset(self, initial_input: float = 0.0) -> None:
        """Forget the history; relaxed at ``initial_input``."""
        x = require_finite('initial_input', initial_input)
        self._h = [0.0] * len(self._kernel.coefficients)
        self._x = x
        self._y = self._kernel.c_inf * x

    def step(self, x: float, dt_s: float) -> float:
        """Advance by ``dt_s`` with the input stepping to ``x`` at the start of the interval.

        Note the convention: the jump x - x_prev enters at full weight and the
        previous internal states decay over dt_s.
        """
        if dt_s != self._dt:
            require_positive('dt_s', dt_s)
            self._dt = dt_s
            self._decay = [math.exp(-dt_s / tau) for tau in self._kernel.tau_s]
        if x != x or x in (math.inf, -math.inf):
            raise ValueError(f'x must be finite, got {x!r}')
        dx = x - self._x
        h = self._h
        y = self._kernel.c_inf * x
        for i, (decay, c) in enumerate(zip(self._decay, self._kernel.coefficients)):
            hi = decay * h[i] + c * dx
            h[i] = hi
            y += hi
        self._x = x
        self._y = y
        return y


def hereditary_response(kernel: PronyKernel, x: ArrayLike, dt_s: float, initial_input: float | None = None
                        ) -> NDArray[np.float64]:
    """The :class:`HereditaryFilter` recursion over a whole uniformly sampled input (vectorised).

    Args:
        kernel: K(t).
        x: input samples x_n at t_n = n·dt_s.
        dt_s: sample interval [s], > 0.
        initial_input: the value held before the first sample (relaxed);
            default x[0].

    Returns:
        y_n, same length as x.
    """
    dt = require_positive('dt_s', dt_s)
    samples = np.asarray(x, dtype=float).ravel()
    if samples.size == 0:
        return samples.copy()
    if not np.all(np.isfinite(samples)):
        raise ValueError('x must be finite')
    x0 = float(samples[0]) if initial_input is None else require_finite('initial_input', initial_input)
    dx = np.diff(samples, prepend=x0)
    y = kernel.c_inf * samples
    for c, tau in zip(kernel.coefficients, kernel.tau_s):
        y = y + lfilter([c], [1.0, -math.exp(-dt / tau)], dx)
    return y
