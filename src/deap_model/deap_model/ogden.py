"""Hyperelasticity of VHB 4905: the four-parameter Ogden model (Eq. 20) and its fit.

Eq. 20 is the uniaxial Cauchy (true) stress of an incompressible Ogden solid
with strain energy W = Σ_p μ_p/α_p (λ₁^α_p + λ₂^α_p + λ₃^α_p - 3):

    σ = μ₁ (λ^α₁ - λ^(-α₁/2)) + μ₂ (λ^α₂ - λ^(-α₂/2)).

The engineering (nominal) stress of Fig. 6 is σ/λ. The same W gives the
biaxial state of the pre-stretched bench film (σ_z = 0, λ_z = 1/(λ_x λ_y)):
σ_x = Σ μ_p (λ_x^α_p - λ_z^α_p), σ_y = Σ μ_p (λ_y^α_p - λ_z^α_p), and the
incremental (tangent) moduli about that state, used for E_x, E_y, E_z of
Eqs. 7–9 (:meth:`OgdenModel.tangent_moduli_pa`).

In this project the Ogden parameters describe the *relaxed* (long-term,
quasi-static) response; the viscoelastic overshoot after a fast stretch is
added by :mod:`.viscoelastic`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from deap_common.checks import require_finite, require_in_range, require_positive


def ogden_stress_pa(stretch: ArrayLike, mu1_pa: float, alpha1: float, mu2_pa: float, alpha2: float):
    """Eq. 20: uniaxial Cauchy stress of the four-parameter Ogden model [Pa].

    Args:
        stretch: λ (1 = unstretched), a float or an array; must be > 0.
        mu1_pa, alpha1, mu2_pa, alpha2: material parameters μ₁, α₁, μ₂, α₂.

    Returns:
        σ [Pa], a float for a float input, else an array.
    """
    lam = np.asarray(stretch, dtype=float)
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise ValueError(f'stretch must be finite and > 0, got {stretch!r}')
    sigma = (mu1_pa * (lam ** alpha1 - lam ** (-0.5 * alpha1))
             + mu2_pa * (lam ** alpha2 - lam ** (-0.5 * alpha2)))
    return float(sigma) if sigma.ndim == 0 else sigma


@dataclass(frozen=True)
class OgdenModel:
    """Parameters of Eq. 20 and the stresses and moduli they imply.

    Attributes:
        mu1_pa: μ₁ [Pa].
        alpha1: α₁ [-].
        mu2_pa: μ₂ [Pa].
        alpha2: α₂ [-].
    """

    mu1_pa: float
    alpha1: float
    mu2_pa: float
    alpha2: float

    def __post_init__(self) -> None:
        for name in ('mu1_pa', 'alpha1', 'mu2_pa', 'alpha2'):
            require_finite(name, getattr(self, name))
        if self.shear_modulus_pa <= 0.0:
            raise ValueError('mu1_pa*alpha1 + mu2_pa*alpha2 must be > 0 (positive shear modulus), '
                             f'got {self.mu1_pa}*{self.alpha1} + {self.mu2_pa}*{self.alpha2}')

    @property
    def shear_modulus_pa(self) -> float:
        """Small-strain shear modulus G₀ = (μ₁α₁ + μ₂α₂)/2 [Pa]."""
        return 0.5 * (self.mu1_pa * self.alpha1 + self.mu2_pa * self.alpha2)

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.mu1_pa, self.alpha1, self.mu2_pa, self.alpha2)

    def stress_pa(self, stretch: ArrayLike):
        """Uniaxial Cauchy stress, Eq. 20 [Pa]."""
        return ogden_stress_pa(stretch, *self.as_tuple())

    def nominal_stress_pa(self, stretch: ArrayLike):
        """Uniaxial engineering (nominal) stress, Eq. 20 divided by λ [Pa] (the stress of Fig. 6)."""
        lam = np.asarray(stretch, dtype=float)
        result = np.asarray(self.stress_pa(lam)) / lam
        return float(result) if result.ndim == 0 else result

    def _a(self, stretch: float) -> float:
        return (self.mu1_pa * self.alpha1 * stretch ** self.alpha1
                + self.mu2_pa * self.alpha2 * stretch ** self.alpha2)

    def biaxial_stress_pa(self, stretch_x: float, stretch_y: float) -> tuple[float, float]:
        """Cauchy stresses (σ_x, σ_y) of a membrane stretched by λ_x, λ_y with σ_z = 0 [Pa]."""
        lx = require_positive('stretch_x', stretch_x)
        ly = require_positive('stretch_y', stretch_y)
        lz = 1.0 / (lx * ly)
        sx = sy = 0.0
        for mu, alpha in ((self.mu1_pa, self.alpha1), (self.mu2_pa, self.alpha2)):
            sx += mu * (lx ** alpha - lz ** alpha)
            sy += mu * (ly ** alpha - lz ** alpha)
        return sx, sy

    def tangent_moduli_pa(self, stretch_x: float, stretch_y: float) -> tuple[float, float, float]:
        """Tangent Young's moduli (E_x, E_y, E_z) about the state λ_x, λ_y, λ_z = 1/(λ_x λ_y) [Pa].

        For a separable W the true-stress increment under coaxial logarithmic
        strain increments dε_i is dσ_i = a_i dε_i - dp with
        a_i = Σ_p μ_p α_p λ_i^α_p and Σ dε_i = 0 (incompressible). A uniaxial
        stress increment along i (the other two stress increments zero) then
        gives E_i = a_i + 1 / (1/a_j + 1/a_k). At λ = 1 this is 3 G₀, the
        small-strain Young's modulus.
        """
        lx = require_positive('stretch_x', stretch_x)
        ly = require_positive('stretch_y', stretch_y)
        ax, ay, az = self._a(lx), self._a(ly), self._a(1.0 / (lx * ly))
        return (ax + 1.0 / (1.0 / ay + 1.0 / az),
                ay + 1.0 / (1.0 / ax + 1.0 / az),
                az + 1.0 / (1.0 / ax + 1.0 / ay))


@dataclass(frozen=True)
class OgdenFit:
    """Result of :func:`fit_ogden`.

    Attributes:
        model: the fitted parameters (α₁ <= α₂).
        max_relative_error: max |σ_fit - σ| / |σ| over the points whose |σ| is
            at least ``min_stress_fraction`` of the largest (the paper's
            "maximum error of 3.7 % of the mechanical stress") [-].
        rms_error_pa: root-mean-square residual [Pa].
        nominal: True when the fit was to engineering stress (Eq. 20 / λ).
    """

    model: OgdenModel
    max_relative_error: float
    rms_error_pa: float
    nominal: bool


_DEFAULT_STARTS: tuple[tuple[float, float, float, float], ...] = (
    (1.0, 2.0, 0.01, 4.0),
    (1.0, 1.0, 0.1, 3.0),
    (1.0, 1.5, 0.001, 5.0),
    (0.5, 0.5, 0.5, 2.5),
)


def fit_ogden(stretch: ArrayLike, stress_pa: ArrayLike, *, nominal: bool = True,
              initial: OgdenModel | None = None, min_stress_fraction: float = 0.05,
              max_alpha: float = 12.0) -> OgdenFit:
    """Least-squares fit of Eq. 20 to stress–stretch data (the paper's Sec. 5.1 and Fig. 6).

    Minimises the mean square stress error (scipy.optimize.least_squares,
    trust-region reflective, μ_p >= 0, 0 < α_p <= ``max_alpha``) from a few
    starting points scaled to the data and keeps the best.

    Args:
        stretch: λ of each point (> 0); engineering strain is λ - 1.
        stress_pa: measured stress [Pa]; engineering stress when ``nominal``.
        nominal: fit Eq. 20 / λ (engineering stress) instead of Eq. 20 (true stress).
        initial: an extra starting point.
        min_stress_fraction: points below this fraction of the largest |stress|
            are left out of ``max_relative_error`` (a relative error is
            meaningless near zero stress); they still count in the fit.
        max_alpha: upper bound of α₁ and α₂.
    """
    lam = np.asarray(stretch, dtype=float).ravel()
    sigma = np.asarray(stress_pa, dtype=float).ravel()
    if lam.size != sigma.size:
        raise ValueError(f'stretch and stress_pa must have the same length, got {lam.size} and {sigma.size}')
    if lam.size < 4:
        raise ValueError(f'stretch must hold at least 4 points for 4 parameters, got {lam.size}')
    if not np.all(np.isfinite(lam)) or np.any(lam <= 0.0):
        raise ValueError('stretch must be finite and > 0')
    if not np.all(np.isfinite(sigma)):
        raise ValueError('stress_pa must be finite')
    require_in_range('min_stress_fraction', min_stress_fraction, 0.0, 1.0)
    require_positive('max_alpha', max_alpha)
    scale = float(np.max(np.abs(sigma)))
    if scale == 0.0:
        raise ValueError('stress_pa is all zero')

    def predict(x: NDArray[np.float64]) -> NDArray[np.float64]:
        s = x[0] * (lam ** x[1] - lam ** (-0.5 * x[1])) + x[2] * (lam ** x[3] - lam ** (-0.5 * x[3]))
        return s / lam if nominal else s

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return (predict(x) - sigma) / scale

    # μ in units of the data's scale so that all four unknowns are of order 1.
    lam_max = float(np.max(lam))
    starts = []
    for mu1, a1, mu2, a2 in _DEFAULT_STARTS:
        unit = scale / max(lam_max ** a2, 1.0) * 10.0
        starts.append(np.array([mu1 * scale / max(lam_max ** a1, 1.0), a1, mu2 * unit, a2]))
    if initial is not None:
        starts.insert(0, np.array(initial.as_tuple(), dtype=float))
    lower = np.array([0.0, 1e-3, 0.0, 1e-3])
    upper = np.array([np.inf, max_alpha, np.inf, max_alpha])
    best = None
    for x0 in starts:
        x0 = np.clip(x0, lower + 1e-9, np.where(np.isinf(upper), x0 + 1.0, upper - 1e-9))
        result = least_squares(residual, x0, bounds=(lower, upper), x_scale='jac', method='trf',
                               xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
        if best is None or result.cost < best.cost:
            best = result
    x = best.x
    if x[1] > x[3]:
        x = np.array([x[2], x[3], x[0], x[1]])
    model = OgdenModel(float(x[0]), float(x[1]), float(x[2]), float(x[3]))
    fitted = predict(x)
    mask = np.abs(sigma) >= min_stress_fraction * scale
    max_rel = float(np.max(np.abs(fitted[mask] - sigma[mask]) / np.abs(sigma[mask])))
    rms = float(math.sqrt(np.mean((fitted - sigma) ** 2)))
    return OgdenFit(model=model, max_relative_error=max_rel, rms_error_pa=rms, nominal=nominal)
