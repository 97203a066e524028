"""Stable root of the thickness equations shared by Eqs. 5 and 9.

With z = z₀·u, Eq. 1 (P = ε_r ε₀ V²/z²) in Eq. 5 or Eq. 9 (ε_z = ln u) gives

    g(u) = ln u + a / u² + b / u = 0,        u = z / z₀ > 0,

where a >= 0 collects the Maxwell-pressure term and b the load term
(b = 0 in Eq. 9). g → +∞ for u → 0⁺ (when a > 0) and for u → ∞, and g has a
single minimum at u* = (b + √(b² + 8a)) / 2, so there are two roots or none.
The larger root, on the branch where g rises (u > u*), is the stable
equilibrium: a small extra thinning there raises the elastic restoring term
faster than the pressure. The smaller root is unstable. With no root the film
is past pull-in (for b = 0: a > 1/(2e), u* = e^{-1/2}, the classical
electromechanical instability).
"""

from __future__ import annotations

import math

from scipy.optimize import brentq

from .errors import PullInError

PULL_IN_COEFFICIENT: float = 1.0 / (2.0 * math.e)
"""Largest a for which g(u) = ln u + a/u² has a root (Eq. 9 with b = 0)."""


def _g(u: float, a: float, b: float) -> float:
    return math.log(u) + a / (u * u) + b / u


def stable_thickness_ratio(a: float, b: float = 0.0, *, voltage_v: float = float('nan')) -> float:
    """The stable root u = z/z₀ of ln u + a/u² + b/u = 0 (module docstring).

    Args:
        a: pressure coefficient, >= 0.
        b: load coefficient (any sign; b > 0 thins the film).
        voltage_v: only used in the error message and in the raised exception.

    Raises:
        PullInError: when no root exists (past pull-in).
    """
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f'coefficients must be finite, got a={a!r}, b={b!r}')
    if a < 0.0:
        raise ValueError(f'a must be >= 0, got {a!r}')
    if a == 0.0 and b == 0.0:
        return 1.0
    if a == 0.0 and b < 0.0:
        lower = 0.0  # g rises monotonically from -inf
    else:
        lower = 0.5 * (b + math.sqrt(b * b + 8.0 * a))
        if _g(lower, a, b) > 0.0:
            raise PullInError(
                f'no stable film thickness at voltage_v={voltage_v!r}: the film is past pull-in '
                f'(a={a:.6g}, b={b:.6g})', voltage_v)
    upper = max(1.0, 2.0 * lower)
    while _g(upper, a, b) < 0.0:
        upper *= 2.0
    if lower == 0.0:
        lower = upper
        while _g(lower, a, b) > 0.0:
            lower *= 0.5
    if _g(lower, a, b) == 0.0:
        return lower
    return brentq(_g, lower, upper, args=(a, b), xtol=1e-15, rtol=4.0 * 2.220446049250313e-16, maxiter=200)
