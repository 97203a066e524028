"""The physics of the simulated DEAP bench: pure numpy/scipy, no ROS.

Modules (each function's docstring cites the paper's equation):

* :mod:`.electrostatics` — Eq. 1 Maxwell pressure, Eq. 13 force.
* :mod:`.mechanics` — Eqs. 2–6 (rectangular actuator), Eqs. 7–9 (clamped film).
* :mod:`.thickness_solver` — the stable root of the coupled thickness equations; pull-in.
* :mod:`.ogden` — Eq. 20 and its least-squares fit.
* :mod:`.viscoelastic` — Prony series, recursive hereditary integrals.
* :mod:`.stretch_test` — the Sec. 5.1 test (Figs. 5–6).
* :mod:`.amplifier` — Eq. 12 with saturation, dynamics and enable.
* :mod:`.load_cell` — Eq. 14 with noise and ADC quantisation.
* :mod:`.clamp_mode` — the clamp's mechanical mode between film and load cell.
* :mod:`.breakdown` — stretch-dependent breakdown field.
* :mod:`.parameters` — :class:`Parameters`, the documented default set.
* :mod:`.film` — quantities derived from the parameters (pre-tension, ν, E_z).
* :mod:`.static` — instantaneous equilibrium helpers for tests and controllers.
"""

from .amplifier import HighVoltageAmplifier, amplifier_input_for_output_v, amplifier_output_v
from .breakdown import breakdown_field_v_per_m, is_breakdown
from .clamp_mode import ClampMode, clamp_mode_transition
from .electrostatics import VACUUM_PERMITTIVITY_F_PER_M, capacitive_force_n, electric_field_v_per_m, maxwell_pressure_pa
from .errors import PullInError
from .film import PrestretchedFilm, ogden_model, prestretched_film, prony_series
from .load_cell import LoadCell, load_cell_signal_v, quantise_v
from .mechanics import (
                             RectangularActuatorState,
                             force_control_strain_z,
                             force_control_stresses_pa,
                             force_control_thickness_m,
                             pull_in_voltage_v,
                             rectangular_actuator,
                             rectangular_force_y_n,
                             rectangular_strain_y,
                             rectangular_strain_z,
)
from .ogden import OgdenFit, OgdenModel, fit_ogden, ogden_stress_pa
from .parameters import DEFAULT_PARAMETERS, Parameters, ParameterSpec, load_parameters_yaml, parameter_specs
from .static import (
                             breakdown_voltage_v,
                             electrostatic_force_n,
                             lowest_reachable_force_n,
                             pretension_force_n,
                             reachable_force_range_n,
                             static_force_n,
                             thickness_for_electrostatic_force_m,
                             thickness_m,
                             v_sig_for_voltage,
                             voltage_for_electrostatic_force_v,
                             voltage_for_force_v,
)
from .stretch_test import StretchTestResult, simulate_stretch_test
from .viscoelastic import HereditaryFilter, PronyKernel, PronySeries, hereditary_response

__all__ = [
    'ClampMode', 'DEFAULT_PARAMETERS', 'HereditaryFilter', 'HighVoltageAmplifier', 'LoadCell', 'OgdenFit', 'OgdenModel',
    'ParameterSpec', 'Parameters', 'PrestretchedFilm', 'PronyKernel', 'PronySeries',
    'PullInError', 'RectangularActuatorState', 'StretchTestResult', 'VACUUM_PERMITTIVITY_F_PER_M',
    'amplifier_input_for_output_v', 'amplifier_output_v', 'breakdown_field_v_per_m', 'breakdown_voltage_v',
    'capacitive_force_n', 'clamp_mode_transition', 'electric_field_v_per_m', 'electrostatic_force_n', 'fit_ogden',
    'force_control_strain_z', 'force_control_stresses_pa', 'force_control_thickness_m', 'hereditary_response',
    'is_breakdown', 'load_cell_signal_v', 'load_parameters_yaml', 'lowest_reachable_force_n',
    'maxwell_pressure_pa', 'ogden_model', 'ogden_stress_pa', 'parameter_specs', 'prestretched_film',
    'pretension_force_n', 'prony_series', 'pull_in_voltage_v', 'quantise_v', 'reachable_force_range_n',
    'rectangular_actuator', 'rectangular_force_y_n', 'rectangular_strain_y', 'rectangular_strain_z',
    'simulate_stretch_test', 'static_force_n', 'thickness_for_electrostatic_force_m', 'thickness_m',
    'v_sig_for_voltage', 'voltage_for_electrostatic_force_v', 'voltage_for_force_v',
]
