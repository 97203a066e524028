"""The moving clamp on the load cell: a mechanical mode between the film's force and the sensed force.

The film's y edge is held by a clamp bar that hangs on the load cell, and the
load cell on its mount (the bracket that fixes it to the bench frame). The
clamp, its connecting rod and the load cell's moving end are a mass m on a
spring k, the series stiffness of the load cell's beam and its mount; the
film pulls on the mass with its force F_film, the load cell reads the
spring's force F_lc = k x:

    m ẍ = F_film − k x − c ẋ        ⇒      F̈_lc + 2ζω_n Ḟ_lc + ω_n² F_lc = ω_n² F_film,

with ω_n = √(k/m) and ζ = c / (2√(k m)). The DC gain is 1, so every static
result (the ``static_*`` helpers, Fig. 7's open-loop curve, the breakdown
voltage) is unchanged; only the force the load cell *senses* rings when the
film's force changes quickly. The film's own stiffness along y (of the order
of F_mech / L_y, a few hundred N/m) is neglected against k: it would scale the
DC gain by k / (k + k_film) and the film is, as the paper says, restrained in
y.

The step is the exact zero-order-hold discretisation (the film force of the
step held over it): with the state (F_lc, Ḟ_lc) and Φ = exp(A Δt) of the
system matrix A = [[0, 1], [−ω_n², −2ζω_n]],

    x ← Φ x + (I − Φ) (F_film, 0)ᵀ,

which is stable for any Δt, ω_n and ζ >= 0 and reproduces the continuous
step response at the sample instants. Φ is computed once per Δt
(:func:`clamp_mode_transition`, ``scipy.linalg.expm``); a step is then six
float multiplications.

``frequency_hz = 0`` is a rigid path: the load cell senses the film's force.

The default numbers (:class:`~.parameters.Parameters`
``clamp_mode_frequency_hz`` = 40 Hz, ``clamp_mode_damping_ratio`` = 0.02) are
chosen; the paper does not describe the bench's structure. What they assume:

* Moving mass m ≈ 50 g: a clamp bar across the 100 mm wide film with its
  screws (≈ 20 g), the rod that ties it to the load cell (≈ 10 g) and the
  load cell's live end (≈ 20 g for a miniature 5 lbf cell).
* Stiffness k = m ω_n² ≈ 0.05 kg · (2π · 40 Hz)² ≈ 3.2 kN/m, so the clamp
  sits ≈ 1.5 mm (F_mech / k) from where it would be unloaded. A miniature
  load cell alone is far stiffer (≈ 10⁵ N/m, a few tenths of a millimetre at
  its 22 N capacity), which with 50 g would put the mode at ≈ 200 Hz, where it
  would not matter. 40 Hz therefore assumes a compliant mount, e.g. the cell
  held on a printed or acrylic bracket (a 60 mm PLA cantilever of 20 × 5 mm
  has 3EI/L³ ≈ 10 kN/m; a thinner or longer one is softer). The film's own
  stiffness along y, ≈ F_mech / L_y ≈ 100 N/m for a ≈ 46 mm stretched
  length, is ≈ 3 % of k: neglected, as the DC gain of 1 does.
* Damping ζ = 0.02: bolted or printed assemblies have ζ ≈ 0.01–0.05; the VHB
  film adds its share of the stiffness times half its loss factor,
  ≈ 0.03 · 0.4 ≈ 0.01 at tens of hertz.

What the mode does on the bench: the load cell rings at 40 Hz after a fast
change of the film's force, and a controller with derivative action, tuned
fast at one set point, can destabilise it where the plant gain dF/dV is
higher (Sec. 5.3, Fig. 8; see ``deap_sim.closed_loop``). A breakdown
still shows as a jump of more than 0.5 N within 10 ms (the HV driver's
detector): the sensed force follows a step of the film's force within
≈ 1/(4 f_n) ≈ 6 ms.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from deap_common.checks import require_finite, require_non_negative, require_positive


def clamp_mode_transition(frequency_hz: float, damping_ratio: float, dt_s: float
                          ) -> tuple[float, float, float, float]:
    """Φ = exp(A Δt) of the clamp mode (module docstring), row-major (Φ₀₀, Φ₀₁, Φ₁₀, Φ₁₁).

    Args:
        frequency_hz: undamped natural frequency f_n = ω_n / 2π [Hz], > 0.
        damping_ratio: ζ [-], >= 0.
        dt_s: step [s], > 0.
    """
    f = require_positive('frequency_hz', frequency_hz)
    zeta = require_non_negative('damping_ratio', damping_ratio)
    dt = require_positive('dt_s', dt_s)
    omega = 2.0 * math.pi * f
    phi = expm(np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]]) * dt)
    return float(phi[0, 0]), float(phi[0, 1]), float(phi[1, 0]), float(phi[1, 1])


class ClampMode:
    """The second-order force path from the film to the load cell (module docstring).

    Args:
        frequency_hz: natural frequency f_n [Hz], >= 0; 0 = rigid (no mode).
        damping_ratio: ζ [-], >= 0.
        force_n: the force at rest (both film and load cell) [N].
    """

    __slots__ = ('frequency_hz', 'damping_ratio', '_force', '_rate', '_dt', '_phi')

    def __init__(self, frequency_hz: float, damping_ratio: float, force_n: float = 0.0) -> None:
        self.frequency_hz = require_non_negative('frequency_hz', frequency_hz)
        self.damping_ratio = require_non_negative('damping_ratio', damping_ratio)
        self._dt = math.nan
        self._phi = (1.0, 0.0, 0.0, 1.0)
        self.reset(force_n)

    @property
    def force_n(self) -> float:
        """The force the load cell senses, F_lc [N]."""
        return self._force

    @property
    def rate_n_per_s(self) -> float:
        """dF_lc/dt [N/s]."""
        return self._rate

    def reset(self, force_n: float = 0.0) -> None:
        """At rest under ``force_n``: F_lc = F_film = force_n, dF_lc/dt = 0."""
        self._force = require_finite('force_n', force_n)
        self._rate = 0.0

    def step(self, film_force_n: float, dt_s: float) -> float:
        """Advance by ``dt_s`` with the film's force held at ``film_force_n``; return F_lc [N]."""
        if self.frequency_hz == 0.0:
            self._force = film_force_n
            return film_force_n
        if dt_s != self._dt:
            self._phi = clamp_mode_transition(self.frequency_hz, self.damping_ratio, dt_s)
            self._dt = dt_s
        p00, p01, p10, p11 = self._phi
        deviation = self._force - film_force_n
        rate = self._rate
        self._force = film_force_n + p00 * deviation + p01 * rate
        self._rate = p10 * deviation + p11 * rate
        return self._force
