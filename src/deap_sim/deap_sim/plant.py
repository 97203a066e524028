"""The simulated world between the DAC and the ADC, stepped at a fixed rate.

One :meth:`Plant.step` takes the amplifier input V_sig [V] and the amplifier's
enable line and returns the load cell's bridge signal [V], through:

1. the HV amplifier (Eq. 12, saturation 0–10 kV, first-order lag, slew limit,
   enable; :class:`.HighVoltageAmplifier`);
2. the clamped film: thickness z from Eqs. 1 + 9 by Newton's method
   warm-started at the last z (until the correction is below 1e-13 of z, at
   most four iterations; the bracketed solver only if
   Newton leaves the stable branch), the Eq. 13 force F_es, the drive lag
   (below), its viscoelastic creep (:class:`.HereditaryFilter`, creep kernel),
   and the measured force F = F_mech - F_es,creep;
3. dielectric breakdown when V/z reaches E_B(z₀/z) (or pull-in): latched, the
   electrodes are shorted (voltage 0, over-current), F_es = 0 and the force
   falls to ``breakdown_residual_force_fraction`` × F_mech until :meth:`reset`;
4. the clamp mode (:class:`.ClampMode`): the load cell senses the film's
   force through the clamp and the load cell's mount, a lightly damped
   second-order path (40 Hz, ζ = 0.02 by default, DC gain 1);
5. the load cell (Eq. 14 + noise + 24-bit quantisation; :class:`.LoadCell`)
   on the sensed force.

The drive lag (``film_drive_tau_s``, default 0: off). The Maxwell stress acts
at once, but the force it takes off the clamp does not: the electroded strip
must spread in the plane against the passive film around it, and VHB's fast
viscous branch (relaxation times of tens of milliseconds, far below the Prony
terms of seconds) resists the motion. To first order the force drop follows
F_es with a lag, τ_d dF̃/dt = F_es − F̃ (exact zero-order-hold step), DC gain 1,
so no static result changes. It is the loop's slowest lag after the controller's
own filter and turns the PID's slow closed-loop poles into a complex pair whose
frequency rises and damping falls as dF/dV grows with the voltage: the
oscillation of the paper's Fig. 8 (``deap_control.loop_model``).

Which force is which: :attr:`PlantState.force_n` is the *film's* force
F = F_mech − F_es,creep (the ground truth a controller regulates, the force
of the ``static_*`` helpers); :attr:`PlantState.load_cell_force_n` is the
force the load cell senses (before noise), equal to it at rest.

The pre-tension F_mech is the relaxed Ogden value: the film is assumed
pre-stretched long before the run. One step is pure float arithmetic (about
3 µs in CPython 3.11, see ``bench/plant_speed.py``).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from deap_common.checks import require_positive
from deap_model.amplifier import HighVoltageAmplifier
from deap_model.clamp_mode import ClampMode
from deap_model.electrostatics import VACUUM_PERMITTIVITY_F_PER_M
from deap_model.film import prestretched_film
from deap_model.load_cell import LoadCell
from deap_model.parameters import DEFAULT_PARAMETERS, Parameters
from deap_model.thickness_solver import PULL_IN_COEFFICIENT, stable_thickness_ratio
from deap_model.viscoelastic import HereditaryFilter


@dataclass(frozen=True)
class PlantState:
    """Ground truth of the plant after a step (fields as in ``deap_msgs/ActuatorState``, plus a few).

    Attributes:
        time_s: simulated time since construction or reset [s].
        voltage_v: high voltage across the film, V_kv [V].
        force_n: the film's force along y, F_mech − F_es,creep: the ground truth the
            controller is meant to regulate [N].
        load_cell_force_n: the force the load cell senses, the film's force through
            the clamp mode (:mod:`.clamp_mode`), before sensor noise; equal to
            ``force_n`` at rest [N].
        electrostatic_force_n: Eq. 13 force of the electrodes, summed over layers
            (instantaneous, without creep) [N].
        thickness_m: thickness z of one layer [m].
        stretch_x, stretch_y: in-plane stretches (the clamped pre-stretch) [-].
        electric_field_v_per_m: V/z [V/m].
        maxwell_pressure_pa: Eq. 1 [Pa].
        breakdown: the film has broken down (latched until reset).
        over_current: the amplifier saw the breakdown short (latched until reset).
        amplifier_enabled: the enable input of the last step.
        load_cell_v: the bridge signal returned by the last step [V].
    """

    time_s: float
    voltage_v: float
    force_n: float
    load_cell_force_n: float
    electrostatic_force_n: float
    thickness_m: float
    stretch_x: float
    stretch_y: float
    electric_field_v_per_m: float
    maxwell_pressure_pa: float
    breakdown: bool
    over_current: bool
    amplifier_enabled: bool
    load_cell_v: float


class Plant:
    """HV amplifier + clamped double-layer film + load cell (module docstring).

    Args:
        params: the physical parameters.
        seed: seed of the load-cell noise (``random.Random``); None for an
            unseeded generator.
        dt_s: the default step [s] (1 ms, 1 kHz).
    """

    def __init__(self, params: Parameters = DEFAULT_PARAMETERS, *, seed: int | None = 0, dt_s: float = 1e-3) -> None:
        if not isinstance(params, Parameters):
            raise ValueError(f'params must be a Parameters, got {type(params).__name__}')
        self._params = params
        self._seed = seed
        self._dt = require_positive('dt_s', dt_s)
        film = prestretched_film(params)
        self._film = film
        self._zp = film.thickness_m
        self._k_thin = film.pressure_coefficient_per_v2
        self._c_es = film.electrostatic_coefficient
        self._eps = params.relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M
        self._eb_p = film.breakdown_field_v_per_m
        self._eb_k = params.breakdown_stretch_exponent
        self._f_mech = film.pretension_force_n
        self._f_residual = params.breakdown_residual_force_fraction * film.pretension_force_n
        self._amplifier = HighVoltageAmplifier(params.amplifier_gain_c10, params.amplifier_offset_c11_v,
                                               params.amplifier_max_output_v, params.amplifier_tau_s,
                                               params.amplifier_slew_v_per_s)
        self._creep = HereditaryFilter(film.prony.creep_kernel(params.electrostatic_creep_fraction))
        self._drive_tau = params.film_drive_tau_s
        self._drive_dt = math.nan
        self._drive_gain = 1.0
        self._mode = ClampMode(params.clamp_mode_frequency_hz, params.clamp_mode_damping_ratio,
                               film.pretension_force_n)
        self._load_cell = LoadCell(params.load_cell_sensitivity_v_per_n, params.load_cell_noise_rms_v,
                                   params.load_cell_offset_v, params.adc_bits, params.adc_range_v,
                                   random.Random(seed))
        self.reset()

    # ------------------------------------------------------------------ properties
    @property
    def params(self) -> Parameters:
        return self._params

    @property
    def dt_s(self) -> float:
        """The default step [s]."""
        return self._dt

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def breakdown(self) -> bool:
        return self._broken

    @property
    def breakdown_event_voltage_v(self) -> float:
        """The voltage at which the film broke down (NaN while intact) [V]."""
        return self._v_at_breakdown

    @property
    def state(self) -> PlantState:
        """Ground truth after the last step."""
        v, z = self._v, self._z
        field = v / z
        return PlantState(
            time_s=self._t, voltage_v=v, force_n=self._force, load_cell_force_n=self._mode.force_n,
            electrostatic_force_n=self._f_es, thickness_m=z,
            stretch_x=self._params.prestretch_x, stretch_y=self._params.prestretch_y,
            electric_field_v_per_m=field, maxwell_pressure_pa=self._eps * field * field,
            breakdown=self._broken, over_current=self._over_current, amplifier_enabled=self._enabled,
            load_cell_v=self._bridge)

    # ------------------------------------------------------------------ operation
    def reset(self, seed: int | None = None) -> None:
        """Back to the state at construction: 0 V, intact relaxed film, noise re-seeded.

        Args:
            seed: a new noise seed; None re-uses the construction seed.
        """
        if seed is not None:
            self._seed = seed
        self._load_cell.rng.seed(self._seed)
        self._amplifier.reset()
        self._creep.reset(0.0)
        self._mode.reset(self._f_mech)
        self._t = 0.0
        self._v = 0.0
        self._u = 1.0
        self._z = self._zp
        self._f_es = 0.0
        self._f_drive = 0.0
        self._force = self._f_mech
        self._broken = False
        self._over_current = False
        self._enabled = False
        self._v_at_breakdown = math.nan
        self._bridge = self._params.load_cell_sensitivity_v_per_n * self._f_mech + self._params.load_cell_offset_v

    def step(self, v_sig_v: float, enabled: bool, dt_s: float | None = None) -> float:
        """Advance the world by one step with V_sig held at ``v_sig_v``.

        Args:
            v_sig_v: amplifier input V_sig [V] (saturates beyond 0–10 kV output).
            enabled: the amplifier's enable line; False drives the output to 0 V.
            dt_s: step [s], > 0; None uses the construction default.

        Returns:
            The load-cell bridge signal [V] (Eq. 14 with noise and quantisation).
        """
        dt = self._dt if dt_s is None else dt_s
        if not dt > 0.0 or dt == math.inf:
            raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
        if v_sig_v != v_sig_v or v_sig_v in (math.inf, -math.inf):
            raise ValueError(f'v_sig_v must be finite, got {v_sig_v!r}')
        self._t += dt
        self._enabled = bool(enabled)
        if self._broken:
            self._amplifier.collapse()
            return self._read(dt)
        v = self._amplifier.step(v_sig_v, enabled, dt)
        a = self._k_thin * v * v
        if a >= PULL_IN_COEFFICIENT:
            return self._break_down(v, dt)
        u = self._u
        if a > 0.0:
            for _ in range(4):  # Newton on g(u) = ln u + a/u², warm-started, to a relative 1e-13
                inv = 1.0 / u
                inv2 = inv * inv
                slope = inv - 2.0 * a * inv2 * inv
                if slope <= 0.0:
                    u = stable_thickness_ratio(a, voltage_v=v)
                    break
                correction = (math.log(u) + a * inv2) / slope
                u -= correction
                if abs(correction) < 1e-13 * u:
                    break
        else:
            u = 1.0
        z = self._zp * u
        if v >= self._eb_p * u ** -self._eb_k * z:
            return self._break_down(v, dt)
        self._u = u
        self._z = z
        self._v = v
        f_es = self._c_es * v * v / z
        self._f_es = f_es
        if self._drive_tau > 0.0:
            if dt != self._drive_dt:
                self._drive_dt = dt
                self._drive_gain = 1.0 - math.exp(-dt / self._drive_tau)
            self._f_drive += (f_es - self._f_drive) * self._drive_gain
            f_es = self._f_drive
        self._force = self._f_mech - self._creep.step(f_es, dt)
        return self._read(dt)

    def _read(self, dt: float) -> float:
        self._bridge = self._load_cell.read_v(self._mode.step(self._force, dt))
        return self._bridge

    def _break_down(self, v: float, dt: float) -> float:
        self._broken = True
        self._over_current = True
        self._v_at_breakdown = v
        self._amplifier.collapse()
        self._creep.reset(0.0)
        self._v = 0.0
        self._u = 1.0
        self._z = self._zp
        self._f_es = 0.0
        self._f_drive = 0.0
        self._force = self._f_residual
        return self._read(dt)
