"""The paper's Sec. 5.1 in simulation: a stretch test and the Ogden fit (Figs. 5-6), pure, no ROS.

:func:`run_stretch_fit` simulates the test of Sec. 5.1 with
:func:`deap_model.simulate_stretch_test` (an unstretched sample, the edge
distance growing 1 mm every 3 minutes until rupture, viscoelastic accommodation
after each increment, load-cell noise and quantisation), takes the nearly
relaxed point at the end of each dwell, and fits the four-parameter Ogden model
of Eq. 20 to those points by least squares (:func:`deap_model.fit_ogden`,
engineering stress). The paper finds "a maximum error of 3.7 % of the
mechanical stress between the curves"; :attr:`StretchFit.max_relative_error`
is the same quantity (points below 5 % of the largest stress left out, where a
relative error means nothing). :func:`figure_stretch_fit` draws Figs. 5 and 6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from deap_model import (
    DEFAULT_PARAMETERS,
    OgdenFit,
    Parameters,
    StretchTestResult,
    fit_ogden,
    ogden_model,
    simulate_stretch_test,
)


@dataclass(frozen=True)
class StretchFit:
    """A simulated stretch test, the points fitted and the fit."""

    test: StretchTestResult
    stretch: NDArray[np.float64]  #: λ of the fitted points [-]
    stress_pa: NDArray[np.float64]  #: their engineering stress [Pa]
    fit: OgdenFit
    truth_params: Parameters  #: the material the test was simulated with

    @property
    def max_relative_error(self) -> float:
        """Largest |fit - data| / data of the stress (the paper's 3.7 %) [-]."""
        return self.fit.max_relative_error

    def fitted_stress_pa(self, stretch: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Engineering stress of the fitted Eq. 20 at ``stretch`` [Pa]."""
        return np.asarray(self.fit.model.nominal_stress_pa(stretch), dtype=float)


def run_stretch_fit(params: Parameters = DEFAULT_PARAMETERS, *, seed: int = 0) -> StretchFit:
    """Simulate the Sec. 5.1 test with ``params`` and fit Eq. 20 to its relaxed points."""
    test = simulate_stretch_test(params, seed=seed)
    stretch, stress = test.relaxed_points()
    fit = fit_ogden(stretch, stress, nominal=True)
    return StretchFit(test=test, stretch=np.asarray(stretch, dtype=float),
                      stress_pa=np.asarray(stress, dtype=float), fit=fit, truth_params=params)


def figure_stretch_fit(result: StretchFit) -> Figure:
    """Fig. 5 (force against time) beside Fig. 6 (stress against strain, data and fit)."""
    fig = Figure(figsize=(12, 4.8), layout='constrained')
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    test = result.test
    keep = slice(None, None, max(1, len(test.time_s) // 20000))  # enough points for a PNG
    left.plot(test.time_s[keep] / 60.0, test.force_n[keep], lw=0.6, label='load cell')
    left.plot(test.time_s[test.dwell_end_index] / 60.0, test.force_n[test.dwell_end_index], 'o',
              ms=3, color='C3', label='end of each dwell (fitted)')
    left.set_xlabel('time [min]')
    left.set_ylabel('force [N]')
    left.set_title('Stretch test, 1 mm every 3 min (Fig. 5)')
    left.grid(True, alpha=0.3)
    left.legend(loc='upper left', fontsize='small')

    strain_pct = (result.stretch - 1.0) * 100.0
    grid = np.linspace(1.0, float(np.max(result.stretch)), 400)
    truth = ogden_model(result.truth_params).nominal_stress_pa(grid)
    right.plot(strain_pct, result.stress_pa * 1e-3, 'o', ms=4, label='simulated test (relaxed points)')
    right.plot((grid - 1.0) * 100.0, result.fitted_stress_pa(grid) * 1e-3, lw=1.5, color='k',
               label=f'Ogden fit, Eq. 20 (max error {result.max_relative_error:.2%})')
    right.plot((grid - 1.0) * 100.0, np.asarray(truth) * 1e-3, lw=1.0, ls='--', color='C2',
               label='material of the simulation')
    right.set_xlabel('engineering strain [%]')
    right.set_ylabel('engineering stress [kPa]')
    right.set_title('Stress against strain (Fig. 6)')
    right.grid(True, alpha=0.3)
    right.legend(loc='upper left', fontsize='small')
    return fig


__all__ = ['StretchFit', 'figure_stretch_fit', 'run_stretch_fit']
