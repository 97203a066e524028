"""Parameters of the simulated bench: one documented default set and its ROS form.

The default set describes the paper's double-layer VHB 4905 actuator,
pre-stretched 400 % in x and 360 % in y (Sec. 5.2), its amplifier (Eq. 12)
and load cell (Eq. 14). Each field carries its unit, a description, its
source and its valid range as dataclass metadata (:func:`parameter_specs`),
so the plant node can build its ``ParameterDescriptor``\\ s from the same
table that validates them here.

Where the paper is silent (film width, electrode width, the Ogden and Prony
constants, amplifier dynamics, ADC) the values are chosen, and marked so, to
reproduce the paper's observations together:

* at 0 V the load cell reads the pre-tension, F_mech = n σ_y(λ_x, λ_y) · w · z_p
  = 4.60 N (Ogden, Eq. 20, at the pre-stretch, carried by the whole film
  width w = 100 mm, two layers of z_p = 0.5 mm / 23 = 21.7 µm);
* the electrodes (10 mm wide) subtract the Eq. 13 force, 1.88 N at 7 kV, so
  the open-loop ramp of Fig. 7 reads about 2.7 N at 7 kV;
* the field reaches the breakdown field (≈ 345 MV/m) at about 7.5 kV;
* so set points from about 2.5 N to 4.6 N are reachable below breakdown;
* the load cell senses the film's force through a lightly damped mechanical
  mode (40 Hz, ζ = 0.02) of the clamp on the load cell and its mount
  (:mod:`.clamp_mode`); it changes no static result.

``to_dict``/``from_dict`` use the field names as flat ROS parameter names
with plain ``float``/``int`` values; ``config/plant.yaml`` holds the same
defaults under ``plant: ros__parameters:``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

_TYPES = {'float': float, 'int': int}


def _p(default: float | int, unit: str, description: str, source: str, *, minimum: float | None = None,
       maximum: float | None = None, exclusive_minimum: bool = False):
    return field(default=default, metadata={
        'unit': unit, 'description': description, 'source': source, 'minimum': minimum,
        'maximum': maximum, 'exclusive_minimum': exclusive_minimum})


@dataclass(frozen=True)
class ParameterSpec:
    """Description of one field of :class:`Parameters` (for ROS parameter descriptors).

    Attributes:
        name: the field and ROS parameter name.
        type: ``'float'`` or ``'int'``.
        default: the default value.
        unit: SI unit, ``'-'`` for dimensionless.
        description: what it is.
        source: where the default comes from.
        minimum, maximum: valid range (None: unbounded on that side).
        exclusive_minimum: True when the value must be strictly above ``minimum``.
    """

    name: str
    type: str
    default: float | int
    unit: str
    description: str
    source: str
    minimum: float | None
    maximum: float | None
    exclusive_minimum: bool


@dataclass(frozen=True)
class Parameters:
    """All physical parameters of the plant (SI units; see each field's metadata).

    Construct with keyword arguments to override defaults; invalid values
    raise ``ValueError`` naming the field. Each range is the physically
    plausible one (docs/physics.md, "Parameter ranges", gives the reason of
    each): a value of the right sign but an absurd magnitude (a 1e-320 m film,
    a 1e-320 V/N load cell) would make a field, a force or a time step
    infinite, and is refused like a negative one.
    """

    # ---------------------------------------------------------------- film and geometry
    layers: int = _p(2, '-', 'number of film layers in parallel (each sees the full voltage)',
                     'paper Sec. 5.2 (double-layer actuator)', minimum=1, maximum=20)
    film_thickness_m: float = _p(0.5e-3, 'm', 'thickness z0 of one unstretched layer',
                                 '3M VHB 4905 datasheet (0.5 mm)', minimum=1e-6, maximum=0.01)
    prestretch_x: float = _p(5.0, '-', 'pre-stretch lambda_x along the clamps (1 = none)',
                             'paper Sec. 5.2 (400 % engineering pre-strain)', minimum=1.0, maximum=20.0)
    prestretch_y: float = _p(4.6, '-', 'pre-stretch lambda_y along the load cell axis (1 = none)',
                             'paper Sec. 5.2 (360 % engineering pre-strain)', minimum=1.0, maximum=20.0)
    film_width_m: float = _p(0.100, 'm', 'width of the pre-stretched film along x (carries the pre-tension)',
                             'chosen (the paper gives none): 20 mm unstretched x 5', minimum=1e-3,
                             maximum=2.0)
    electrode_width_m: float = _p(0.010, 'm', 'width x0 of the electrodes along x in the stretched film (Eq. 13)',
                                  'chosen (the paper gives none) for ~2.7 N at 7 kV', minimum=1e-4,
                                  maximum=2.0)
    relative_permittivity: float = _p(4.7, '-', 'relative permittivity epsilon_r of VHB (Eqs. 1, 13)',
                                      'Kofod et al. 2003, J. Intell. Mater. Syst. Struct. 14:787 (4.7)',
                                      minimum=1.0, maximum=100.0)
    # ---------------------------------------------------------------- hyperelasticity (relaxed)
    ogden_mu1_pa: float = _p(39.4e3, 'Pa', 'Ogden mu1 of Eq. 20 (relaxed, long-term response)',
                             'chosen: G0 = 40 kPa, 4.6 N pre-tension; VHB range of e.g. Wissler & Mazza 2007',
                             minimum=0.0, maximum=1e8)
    ogden_alpha1: float = _p(2.0, '-', 'Ogden alpha1 of Eq. 20', 'chosen (neo-Hookean-like term)',
                             minimum=0.0, maximum=20.0, exclusive_minimum=True)
    ogden_mu2_pa: float = _p(0.5e3, 'Pa', 'Ogden mu2 of Eq. 20 (relaxed, long-term response)',
                             'chosen (strain stiffening toward rupture, Fig. 6)', minimum=0.0, maximum=1e8)
    ogden_alpha2: float = _p(4.0, '-', 'Ogden alpha2 of Eq. 20', 'chosen (strain stiffening, Fig. 6)',
                             minimum=0.0, maximum=20.0, exclusive_minimum=True)
    bulk_to_shear_ratio: float = _p(1.0e5, '-', 'bulk modulus K over the small-strain shear modulus G0',
                                    'docs/architecture.md physics notes (VHB: K ~ 1e5 G)', minimum=1.0, maximum=1e9)
    electrode_spread_modulus_pa: float = _p(
        0.0, 'Pa', 'in-plane stiffness M_s against which the electroded strip spreads into the passive film: the '
        'Maxwell pressure thins it by a further P/M_s beyond Eq. 9 (0 = fully confined, Eq. 9 alone)',
        'chosen: off (the paper models the strip as fully confined, Eq. 9); see film.py', minimum=0.0, maximum=1e12)
    rupture_stretch: float = _p(11.0, '-', 'uniaxial stretch at rupture in the Sec. 5.1 test',
                                'paper Fig. 5 (engineering strains up to 1000 %)', minimum=1.0, maximum=100.0,
                                exclusive_minimum=True)
    # ---------------------------------------------------------------- viscoelasticity
    prony_g1: float = _p(0.30, '-', 'Prony weight g1 of the relaxation function G(t)',
                         'chosen; VHB relaxes to ~40 % within minutes (Wissler & Mazza 2007, Hossain et al. 2012)',
                         minimum=0.0, maximum=1.0)
    prony_tau1_s: float = _p(1.5, 's', 'Prony time constant tau1', 'chosen (Fig. 5: fast part of the decay)',
                             minimum=1e-3, maximum=1e6)
    prony_g2: float = _p(0.20, '-', 'Prony weight g2', 'chosen', minimum=0.0, maximum=1.0)
    prony_tau2_s: float = _p(15.0, 's', 'Prony time constant tau2', 'chosen', minimum=1e-3, maximum=1e6)
    prony_g3: float = _p(0.10, '-', 'Prony weight g3', 'chosen', minimum=0.0, maximum=1.0)
    prony_tau3_s: float = _p(90.0, 's', 'Prony time constant tau3', 'chosen (Fig. 5: 3 min dwell nearly relaxed)',
                             minimum=1e-3, maximum=1e6)
    electrostatic_creep_fraction: float = _p(
        0.04, '-', 'long-term growth kappa of the force drop at constant voltage (F_es -> (1+kappa) F_es)',
        'chosen (Figs. 10-11: slow drift of the controller output)', minimum=0.0, maximum=1.0)
    film_drive_tau_s: float = _p(
        0.0, 's', 'time constant of the film force following the Maxwell stress (electromechanical drive lag; 0 = '
        'instantaneous)', 'chosen: the electroded strip spreads against the passive film through VHB\'s fast '
        'viscous branch (tens of ms); see plant.py', minimum=0.0, maximum=10.0)
    # ---------------------------------------------------------------- dielectric breakdown
    breakdown_field_unstretched_v_per_m: float = _p(
        18.0e6, 'V/m', 'breakdown field E_B0 of the unstretched film', 'Kofod 2001, as quoted in the paper Sec. 2',
        minimum=1e6, maximum=1e9)
    breakdown_stretch_exponent: float = _p(
        0.942, '-', 'exponent k of E_B = E_B0 (lambda_x lambda_y)^k',
        'chosen: breakdown at ~7.5 kV (paper Sec. 5.2); power-law form after Huang et al. 2012',
        minimum=0.0, maximum=5.0)
    breakdown_residual_force_fraction: float = _p(
        0.25, '-', 'fraction of the mechanical pre-tension left after breakdown (the film tears)',
        'chosen', minimum=0.0, maximum=1.0)
    # ---------------------------------------------------------------- HV amplifier (Eq. 12)
    amplifier_gain_c10: float = _p(1071.0, 'V/V', 'C10 of Eq. 12', 'paper Sec. 4 (C10 ~ 1071)',
                                   minimum=1.0, maximum=1e6)
    amplifier_offset_c11_v: float = _p(210.0, 'V', 'C11 of Eq. 12', 'paper Sec. 4 (C11 ~ 210 V)',
                                       minimum=-1e5, maximum=1e5)
    amplifier_max_output_v: float = _p(10_000.0, 'V', 'saturation of the amplifier output',
                                       'paper (10 kV source)', minimum=1.0, maximum=1e6)
    amplifier_tau_s: float = _p(0.01, 's', 'first-order time constant of the amplifier output',
                                'chosen (typical compact 10 kV DC-DC module)', minimum=0.0, maximum=10.0)
    amplifier_slew_v_per_s: float = _p(20_000.0, 'V/s', 'slew-rate limit of the amplifier output',
                                       'chosen (current-limited module charging the film)', minimum=1.0,
                                       maximum=1e9)
    # ---------------------------------------------------------------- load cell (Eq. 14) and ADC
    load_cell_sensitivity_v_per_n: float = _p(3.0e-3 / 22.24, 'V/N', 'C2 of Eq. 14 (bridge output per newton)',
                                              'paper Sec. 4 (3 mV / 22.24 N)', minimum=1e-9, maximum=1.0)
    load_cell_capacity_n: float = _p(22.24, 'N', 'rated capacity (full scale) of the load cell',
                                     'paper Sec. 4 (22.24 N = 5 lbf)', minimum=1e-3, maximum=1e5)
    load_cell_noise_rms_v: float = _p(9.0e-7, 'V', 'rms noise of the bridge signal',
                                      'paper Sec. 4 (0.03 % of the 3 mV full scale)', minimum=0.0, maximum=1.0)
    load_cell_offset_v: float = _p(0.0, 'V', 'bridge output at zero force', 'chosen (ideal, tared cell)',
                                   minimum=-1.0, maximum=1.0)
    adc_bits: int = _p(24, 'bit', 'resolution of the bridge ADC', 'assumed: 24-bit bridge ADC (HX711 class)',
                       minimum=2, maximum=32)
    adc_range_v: float = _p(0.01953125, 'V', 'ADC input range +/- adc_range_v',
                            'assumed: gain 128 with a 5 V reference (+/-19.53 mV)', minimum=1e-6, maximum=10.0)

    # ---------------------------------------------------------------- clamp on the load cell (mechanical mode)
    clamp_mode_frequency_hz: float = _p(
        40.0, 'Hz', 'natural frequency of the moving clamp on the load cell and its mount (0 = rigid)',
        'chosen (the paper describes no structure): ~50 g clamp, rod and load-cell end on a 3.2 kN/m '
        'compliant mount; see clamp_mode.py', minimum=0.0, maximum=1e4)
    clamp_mode_damping_ratio: float = _p(
        0.02, '-', 'damping ratio zeta of the clamp mode',
        'chosen: bolted/printed structure (0.01-0.05) with the VHB film share (~0.01); see clamp_mode.py',
        minimum=0.0, maximum=10.0)

    def __post_init__(self) -> None:
        for spec in parameter_specs():
            value = getattr(self, spec.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{spec.name} must be a number, got {value!r}')
            if spec.type == 'int' and (isinstance(value, float) and not value.is_integer()):
                raise ValueError(f'{spec.name} must be an integer, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'{spec.name} must be finite, got {value!r}')
            if spec.minimum is not None:
                if spec.exclusive_minimum and not value > spec.minimum:
                    raise ValueError(f'{spec.name} must be > {spec.minimum} {spec.unit}, got {value!r}')
                if not value >= spec.minimum:
                    raise ValueError(f'{spec.name} must be >= {spec.minimum} {spec.unit}, got {value!r}')
            if spec.maximum is not None and not value <= spec.maximum:
                raise ValueError(f'{spec.name} must be <= {spec.maximum} {spec.unit}, got {value!r}')
            object.__setattr__(self, spec.name, _TYPES[spec.type](value))
        if self.electrode_width_m > self.film_width_m:
            raise ValueError(f'electrode_width_m ({self.electrode_width_m}) must not exceed film_width_m '
                             f'({self.film_width_m})')
        if not self.prony_g1 + self.prony_g2 + self.prony_g3 < 1.0:
            raise ValueError('prony_g1 + prony_g2 + prony_g3 must be < 1 (a positive long-term modulus), got '
                             f'{self.prony_g1 + self.prony_g2 + self.prony_g3!r}')
        if self.ogden_mu1_pa * self.ogden_alpha1 + self.ogden_mu2_pa * self.ogden_alpha2 <= 0.0:
            raise ValueError('ogden_mu1_pa and ogden_mu2_pa must not both be 0 (positive shear modulus)')
        if self.amplifier_offset_c11_v >= self.amplifier_max_output_v:
            raise ValueError(f'amplifier_offset_c11_v ({self.amplifier_offset_c11_v}) must be below '
                             f'amplifier_max_output_v ({self.amplifier_max_output_v})')

    # ------------------------------------------------------------------ conversions
    def to_dict(self) -> dict[str, float | int]:
        """Flat ``{ros_parameter_name: value}`` with plain ``float``/``int`` values."""
        return {spec.name: getattr(self, spec.name) for spec in parameter_specs()}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, ignore_unknown: bool = False) -> Parameters:
        """Build from a flat mapping (missing names keep their defaults).

        Args:
            values: ``{name: value}``; names as in :meth:`to_dict`.
            ignore_unknown: skip names that are not fields (e.g. a node's own
                parameters in the same YAML); otherwise they raise ``ValueError``.
        """
        specs = {spec.name: spec for spec in parameter_specs()}
        kwargs: dict[str, float | int] = {}
        for name, value in values.items():
            if name not in specs:
                if ignore_unknown:
                    continue
                raise ValueError(f'unknown parameter {name!r}')
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{name} must be a number, got {value!r}')
            kwargs[name] = value
        return cls(**kwargs)

    def replace(self, **changes: float | int) -> Parameters:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def parameter_specs() -> tuple[ParameterSpec, ...]:
    """Name, type, default, unit, description, source and range of every parameter, in field order."""
    return _SPECS


def _build_specs() -> tuple[ParameterSpec, ...]:
    specs = []
    for f in dataclasses.fields(Parameters):
        m = f.metadata
        specs.append(ParameterSpec(
            name=f.name, type='int' if f.type in ('int', int) else 'float', default=f.default, unit=m['unit'],
            description=m['description'], source=m['source'], minimum=m['minimum'], maximum=m['maximum'],
            exclusive_minimum=m['exclusive_minimum']))
    return tuple(specs)


_SPECS: tuple[ParameterSpec, ...] = ()
_SPECS = _build_specs()

DEFAULT_PARAMETERS = Parameters()
"""The documented default set (module docstring)."""


def load_parameters_yaml(path: str | Path, node_name: str = 'plant') -> Parameters:
    """Read a ROS 2 parameter file (``node: ros__parameters: {...}``) into :class:`Parameters`.

    Names in the file that are not fields (the node's own settings) are ignored.
    """
    import yaml

    with open(path, encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    try:
        values = document[node_name]['ros__parameters']
    except (KeyError, TypeError):
        raise ValueError(f'{path}: no {node_name}: ros__parameters: section') from None
    return Parameters.from_dict(values, ignore_unknown=True)
