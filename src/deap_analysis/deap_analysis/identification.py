"""Identify the film model from a recorded open-loop voltage ramp (the paper's Secs. 4, 5.2).

A lab fits the model to what it measured. From a bag with ``/load_cell/wrench`` and
``/hv_amplifier/voltage`` (and ``/hv_amplifier/command`` for the amplifier) of a ramp
up to (or towards) breakdown, :func:`identify` fits what the controllers use:

* **the amplifier** (Eq. 12), V_kv = C₁₀ V_sig + C₁₁: least squares of the monitored
  high voltage against the command held at the monitor's times less a delay d (the
  amplifier's lag and the graph's transport; the d in 0–200 ms that fits best), over
  the samples between the offset and the saturation, before the breakdown;
* **the film** (Eqs. 1, 9, 13 and the creep of :mod:`deap_model.viscoelastic`):

      F(t) = F_mech − ∫ K(t − s) dF_es(s),   F_es = c V² / z(V),   c = layers · x₀ · ε_r ε₀,

  with the thickness z(V) the stable root of Eqs. 1 + 9 about the pre-stretched
  thickness z_p = z₀ / (λ_x λ_y) (from the base parameter file's geometry; ε_r enters
  its pressure term too) and the creep kernel K(t) = 1 + κ (1 − Σ (g_i/Σg) e^{−t/τ_i})
  (the Prony series of the relaxation, as the plant uses it). Fitted by
  ``scipy.optimize.least_squares`` on 10 ms means of the force: the pre-tension F_mech,
  the electrostatic coefficient c (so x₀ ε = c / layers) and the creep fraction κ; with
  ``fit_prony`` also the Prony weights' shape g_i / Σg (the time constants τ_i come from
  the base file: a ramp of a minute cannot tell a 90 s time constant from a 60 s one).
  Σg itself, the depth of the *stress* relaxation, leaves no trace on a ramp at fixed
  stretch: it is kept from the base file, and the fitted shape sets the g_i.

The result is a :class:`~deap_model.Parameters` of the base file with C₁₀, C₁₁,
ε_r (for c, the electrode width kept), the Ogden moduli scaled by one factor (for
F_mech: the Ogden stress is linear in μ), κ and the g_i replaced, written in the
``config/plant.yaml`` format that the plant and the controller's ``film_params_file``
read (:func:`write_plant_yaml`). Errors are reported on the force samples as recorded
(the paper's Sec. 5.2 numbers include the load cell's noise) and on the 10 ms means.

Bad input raises :class:`IdentificationError` with a message for the user: no force or
voltage, a ramp that never rises, a fit that does not converge or does not explain the
data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from deap_model import (
    VACUUM_PERMITTIVITY_F_PER_M,
    Parameters,
    PronyKernel,
    hereditary_response,
    parameter_specs,
    prestretched_film,
    static_force_n,
)
from deap_model.thickness_solver import stable_thickness_ratio

from .loader import RunData, sample_and_hold

#: Bin width of the force means the film is fitted on [s].
BIN_S = 0.01
#: Smallest rise of the high voltage that counts as a ramp [V].
MIN_RAMP_V = 1000.0


class IdentificationError(ValueError):
    """The bag cannot be identified; the message says why, for the user."""


@dataclass(frozen=True)
class RampRecord:
    """The samples of a ramp that the fit uses (times in s from the start of the bag).

    Attributes:
        force_t_s, force_n: the load cell's force as recorded, up to the breakdown.
        monitor_t_s, voltage_v: the HV monitor, up to the breakdown.
        command_v: the amplifier command held at the monitor's times (NaN without one).
        end_s: the end of the usable ramp (the highest voltage before the breakdown).
        command_t_s, command_samples_v: the command as recorded (empty without one).
    """

    force_t_s: np.ndarray
    force_n: np.ndarray
    monitor_t_s: np.ndarray
    voltage_v: np.ndarray
    command_v: np.ndarray
    end_s: float
    command_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    command_samples_v: np.ndarray = field(default_factory=lambda: np.empty(0))


def ramp_record(run: RunData) -> RampRecord:
    """The usable ramp of ``run``: up to its highest monitored voltage (the breakdown ends a ramp).

    Raises:
        IdentificationError: no force, no HV monitor, or a voltage that never rises by
            :data:`MIN_RAMP_V`.
    """
    missing = [topic for topic, sig in (('/load_cell/wrench', run.force), ('/hv_amplifier/voltage', run.hv_voltage))
               if len(sig) < 20]
    if missing:
        raise IdentificationError(f'{run.path}: no {" and no ".join(missing)} samples (need a ramp with both '
                                  'topics recorded)')
    v = np.asarray(run.hv_voltage['voltage_v'], dtype=float)
    tv = run.hv_voltage.t_s
    ok = np.isfinite(v)
    v, tv = v[ok], tv[ok]
    k_max = int(np.argmax(v))
    end = float(tv[k_max])
    bd = run.actuator.columns.get('breakdown')
    if bd is not None and np.any(bd):
        end = min(end, float(run.actuator.t_s[int(np.argmax(bd))]))
    rise = float(v[:k_max + 1].max() - v[:max(1, k_max // 20)].min()) if k_max > 0 else 0.0
    if rise < MIN_RAMP_V:
        raise IdentificationError(f'{run.path}: the high voltage never rises (by {rise:.0f} V, need '
                                  f'{MIN_RAMP_V:.0f} V): not an open-loop voltage ramp')
    keep_v = tv <= end
    tf = run.force.t_s
    f = np.asarray(run.force['force_n'], dtype=float)
    keep_f = (tf <= end) & np.isfinite(f) & (tf >= tv[0])
    if keep_f.sum() < 100:
        raise IdentificationError(f'{run.path}: only {int(keep_f.sum())} force samples during the ramp')
    command = (sample_and_hold(tv[keep_v], run.command.t_s, run.command['command_v'])
               if len(run.command) else np.full(int(keep_v.sum()), np.nan))
    return RampRecord(force_t_s=tf[keep_f], force_n=f[keep_f], monitor_t_s=tv[keep_v], voltage_v=v[keep_v],
                      command_v=command, end_s=end,
                      command_t_s=run.command.t_s if len(run.command) else np.empty(0),
                      command_samples_v=(np.asarray(run.command['command_v'], dtype=float) if len(run.command)
                                         else np.empty(0)))


# --------------------------------------------------------------------------- amplifier (Eq. 12)
@dataclass(frozen=True)
class AmplifierFit:
    """Eq. 12 fitted: V_kv(t) = C₁₀ V_sig(t − d) + C₁₁, with d the lag of the monitor behind the command."""

    gain_c10: float
    offset_c11_v: float
    rms_error_v: float
    max_error_v: float
    samples: int
    delay_s: float = 0.0


def fit_amplifier_delayed(record: RampRecord, max_output_v: float, max_delay_s: float = 0.2,
                          step_s: float = 1e-3) -> AmplifierFit:
    """:func:`fit_amplifier` with the command shifted by the delay d in [0, ``max_delay_s``] that fits best.

    On a ramp the amplifier's lag (and the graph's transport) shows as the monitor
    trailing the command by d; unshifted, it would bias C₁₁ by C₁₀ · slope · d.
    """
    if not len(record.command_t_s):
        return fit_amplifier(record.command_v, record.voltage_v, max_output_v)
    best: AmplifierFit | None = None
    for d in np.arange(0.0, max_delay_s + step_s / 2, step_s):
        u = sample_and_hold(record.monitor_t_s - d, record.command_t_s, record.command_samples_v)
        fit = fit_amplifier(u, record.voltage_v, max_output_v)
        if best is None or fit.rms_error_v < best.rms_error_v:
            best = AmplifierFit(fit.gain_c10, fit.offset_c11_v, fit.rms_error_v, fit.max_error_v, fit.samples,
                                float(d))
    assert best is not None
    return best


def fit_amplifier(command_v: np.ndarray, voltage_v: np.ndarray, max_output_v: float) -> AmplifierFit:
    """Least squares of Eq. 12 over the samples above 0 V and below 99 % of ``max_output_v``.

    Raises:
        IdentificationError: fewer than 10 such samples, or a command that does not vary.
    """
    u = np.asarray(command_v, dtype=float)
    v = np.asarray(voltage_v, dtype=float)
    # u = 0 with the amplifier on holds V at C11 (Eq. 12): those samples pin the offset and, with
    # the start of the ramp, the delay (on the ramp alone a delay and the offset trade off)
    sel = np.isfinite(u) & np.isfinite(v) & (v > 0.0) & (v < 0.99 * max_output_v) & (u >= 0.0)
    if sel.sum() < 10 or np.ptp(u[sel]) <= 0:
        raise IdentificationError('the amplifier cannot be fitted: the command (/hv_amplifier/command) does not '
                                  'vary over the ramp, or was not recorded')
    a = np.column_stack([u[sel], np.ones(int(sel.sum()))])
    (c10, c11), *_ = np.linalg.lstsq(a, v[sel], rcond=None)
    err = v[sel] - (c10 * u[sel] + c11)
    if not c10 > 0:
        raise IdentificationError(f'the amplifier fit gives a gain C10 = {c10:.4g} <= 0')
    return AmplifierFit(float(c10), float(c11), float(np.sqrt(np.mean(err ** 2))), float(np.max(np.abs(err))),
                        int(sel.sum()))


# --------------------------------------------------------------------------- film
@dataclass(frozen=True)
class FilmFit:
    """The film model fitted to a ramp (module docstring).

    Attributes:
        pretension_force_n: F_mech [N].
        electrostatic_coefficient_f: c = layers x₀ ε_r ε₀ of Eq. 13 [F].
        relative_permittivity: ε_r for the base file's electrode width and layers [-].
        creep_fraction: κ [-].
        prony_weights: g_i (Σg from the base file) [-].
        prony_tau_s: τ_i (from the base file) [s].
        rms_error_n, max_error_n: fit error on the force samples as recorded [N].
        binned_rms_error_n, binned_max_error_n: the same on the 10 ms means [N].
        max_error_rel: ``max_error_n`` over the measured force there [-].
        samples: force samples compared.
    """

    pretension_force_n: float
    electrostatic_coefficient_f: float
    relative_permittivity: float
    creep_fraction: float
    prony_weights: tuple[float, ...]
    prony_tau_s: tuple[float, ...]
    rms_error_n: float
    max_error_n: float
    binned_rms_error_n: float
    binned_max_error_n: float
    max_error_rel: float
    samples: int


def _binned(t_s: np.ndarray, y: np.ndarray, t0: float, t1: float, width: float) -> tuple[np.ndarray, np.ndarray]:
    edges = np.arange(t0, t1 + width, width)
    idx = np.digitize(t_s, edges) - 1
    ok = (idx >= 0) & (idx < len(edges) - 1)
    sums = np.bincount(idx[ok], weights=y[ok], minlength=len(edges) - 1)
    counts = np.bincount(idx[ok], minlength=len(edges) - 1)
    centres = edges[:-1] + width / 2
    have = counts > 0
    means = np.full(len(centres), np.nan)
    means[have] = sums[have] / counts[have]
    # fill empty bins by interpolation (a lost sample or two)
    means[~have] = np.interp(centres[~have], centres[have], means[have])
    return centres, means


class _FilmModel:
    """F(t) for a parameter vector on a uniform grid (module docstring)."""

    def __init__(self, base: Parameters, voltage_v: np.ndarray, dt_s: float, fit_prony: bool) -> None:
        self.base = base
        self.v = voltage_v
        self.dt = dt_s
        self.fit_prony = fit_prony
        film = prestretched_film(base)
        self.zp = film.thickness_m
        self.k_per_eps = film.pressure_coefficient_per_v2 / base.relative_permittivity
        self.layers_x0_eps0 = base.layers * base.electrode_width_m * VACUUM_PERMITTIVITY_F_PER_M
        self.weights = np.array([base.prony_g1, base.prony_g2, base.prony_g3])
        self.taus = (base.prony_tau1_s, base.prony_tau2_s, base.prony_tau3_s)
        self.grid = np.linspace(0.0, max(float(np.max(voltage_v)), 1.0), 48)

    def thickness_m(self, c_f: float) -> np.ndarray:
        eps_r = c_f / self.layers_x0_eps0
        k = self.k_per_eps * eps_r
        u = np.array([stable_thickness_ratio(k * v * v) for v in self.grid])
        return self.zp * np.interp(self.v, self.grid, u)

    def shape(self, x: np.ndarray) -> np.ndarray:
        if not self.fit_prony:
            return self.weights / self.weights.sum()
        w = np.exp(np.r_[0.0, x[3:5]])
        return w / w.sum()

    def force_n(self, x: np.ndarray) -> np.ndarray:
        f_mech, c_f, kappa = x[0], x[1] * 1e-12, x[2]
        f_es = c_f * self.v ** 2 / self.thickness_m(c_f)
        r = self.shape(x)
        kernel = PronyKernel(1.0 + kappa, tuple(-kappa * r), self.taus)
        return f_mech - hereditary_response(kernel, f_es, self.dt, initial_input=float(f_es[0]))


def fit_film(record: RampRecord, base: Parameters, *, fit_prony: bool = False) -> FilmFit:
    """Fit F_mech, c, κ (and the Prony shape) to ``record`` (module docstring).

    Raises:
        IdentificationError: the fit did not converge, or it does not explain the data
            (residual far above the load cell's noise).
    """
    t0, t1 = float(record.monitor_t_s[0]), record.end_s
    centres, f_bin = _binned(record.force_t_s, record.force_n, t0, t1, BIN_S)
    v_bin = np.interp(centres, record.monitor_t_s, record.voltage_v)
    model = _FilmModel(base, v_bin, BIN_S, fit_prony)
    film = prestretched_film(base)
    c0 = film.electrostatic_coefficient
    x0 = [float(np.median(f_bin[:max(5, len(f_bin) // 50)])), c0 * 1e12, base.electrostatic_creep_fraction]
    lower, upper = [0.0, 1e-6, 0.0], [np.inf, 1e3, 1.0]
    if fit_prony:
        w = model.weights
        x0 += list(np.log(w[1:] / w[0]))
        lower += [-8.0, -8.0]
        upper += [8.0, 8.0]
    x0 = np.clip(x0, np.array(lower) + 1e-9, np.array(upper) - 1e-9)

    def residual(x: np.ndarray) -> np.ndarray:
        return model.force_n(x) - f_bin

    try:
        result = least_squares(residual, x0, bounds=(lower, upper), x_scale='jac', method='trf', max_nfev=400)
    except (ValueError, ArithmeticError) as exc:
        raise IdentificationError(f'the film model could not be evaluated on this ramp: {exc}') from None
    if not result.success or not np.all(np.isfinite(result.x)):
        raise IdentificationError(f'the film fit did not converge ({result.message})')
    fitted = model.force_n(result.x)
    binned_err = f_bin - fitted
    drop = float(np.percentile(f_bin, 99.5) - np.percentile(f_bin, 0.5))  # what the force does
    noise = float(np.std(np.diff(record.force_n)) / math.sqrt(2.0))
    binned_rms = float(np.sqrt(np.mean(binned_err ** 2)))
    expected = noise / math.sqrt(max(1.0, BIN_S * len(record.force_n) / max(t1 - t0, 1e-9)))
    if drop < 10 * expected:
        raise IdentificationError(f'the force hardly changes over the ramp ({drop * 1e3:.2f} mN against '
                                  f'{expected * 1e3:.2f} mN of noise per 10 ms): nothing to fit')
    if binned_rms > max(5.0 * expected, 0.02 * drop):
        raise IdentificationError(f'the film model does not fit this ramp: RMS residual {binned_rms * 1e3:.2f} mN '
                                  f'on 10 ms means, against {expected * 1e3:.2f} mN of noise')
    # errors on the samples as recorded
    on_samples = np.interp(record.force_t_s, centres, fitted)
    inside = (record.force_t_s >= centres[0]) & (record.force_t_s <= centres[-1])
    err = record.force_n[inside] - on_samples[inside]
    k = int(np.argmax(np.abs(err)))
    c_f = float(result.x[1]) * 1e-12
    r = model.shape(result.x)
    total = float(model.weights.sum())
    return FilmFit(
        pretension_force_n=float(result.x[0]), electrostatic_coefficient_f=c_f,
        relative_permittivity=c_f / model.layers_x0_eps0, creep_fraction=float(result.x[2]),
        prony_weights=tuple(float(total * ri) for ri in r), prony_tau_s=model.taus,
        rms_error_n=float(np.sqrt(np.mean(err ** 2))), max_error_n=float(abs(err[k])),
        binned_rms_error_n=binned_rms, binned_max_error_n=float(np.max(np.abs(binned_err))),
        max_error_rel=float(abs(err[k]) / abs(record.force_n[inside][k])), samples=int(inside.sum()))


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found: the fits and the parameter set they make."""

    amplifier: AmplifierFit | None
    film: FilmFit
    params: Parameters
    base: Parameters

    def summary_lines(self) -> list[str]:
        """Human-readable lines: each identified quantity and the fit errors."""
        p, f = self.params, self.film
        lines = []
        if self.amplifier is not None:
            a = self.amplifier
            lines.append(f'amplifier (Eq. 12): C10 = {a.gain_c10:.2f} V/V, C11 = {a.offset_c11_v:.1f} V '
                         f'(monitor {a.delay_s * 1e3:.0f} ms behind the command; RMS error {a.rms_error_v:.2f} V '
                         f'over {a.samples} samples)')
        else:
            lines.append('amplifier (Eq. 12): no /hv_amplifier/command recorded; C10, C11 kept from the base file')
        lines += [
            f'pre-tension F_mech = {f.pretension_force_n:.4f} N (Ogden moduli scaled to '
            f'mu1 = {p.ogden_mu1_pa:.5g} Pa, mu2 = {p.ogden_mu2_pa:.5g} Pa)',
            f'electrostatic coefficient (Eq. 13) layers*x0*eps = {f.electrostatic_coefficient_f:.5g} F, '
            f'x0*eps = {f.electrostatic_coefficient_f / p.layers:.5g} F (eps_r = {f.relative_permittivity:.4f} '
            f'for x0 = {p.electrode_width_m:g} m); z(V) by Eq. 9 from z_p = '
            f'{prestretched_film(p).thickness_m * 1e6:.3f} um',
            f'creep fraction kappa = {f.creep_fraction:.4f}; Prony g = '
            + ', '.join(f'{g:.4f}' for g in f.prony_weights) + ' at tau = '
            + ', '.join(f'{t:g}' for t in f.prony_tau_s) + ' s',
            f'fit error on {f.samples} force samples: max {f.max_error_n * 1e3:.2f} mN '
            f'({f.max_error_rel:.2%} of the force there), RMS {f.rms_error_n * 1e3:.2f} mN; '
            f'on 10 ms means: max {f.binned_max_error_n * 1e3:.2f} mN, RMS {f.binned_rms_error_n * 1e3:.2f} mN',
        ]
        return lines


def identified_parameters(base: Parameters, film: FilmFit, amplifier: AmplifierFit | None) -> Parameters:
    """``base`` with the identified values (module docstring)."""
    scale = film.pretension_force_n / prestretched_film(base).pretension_force_n
    changes: dict[str, float] = {
        'ogden_mu1_pa': base.ogden_mu1_pa * scale, 'ogden_mu2_pa': base.ogden_mu2_pa * scale,
        'relative_permittivity': film.relative_permittivity, 'electrostatic_creep_fraction': film.creep_fraction,
        'prony_g1': film.prony_weights[0], 'prony_g2': film.prony_weights[1], 'prony_g3': film.prony_weights[2],
    }
    if amplifier is not None:
        changes['amplifier_gain_c10'] = amplifier.gain_c10
        changes['amplifier_offset_c11_v'] = amplifier.offset_c11_v
    try:
        return base.replace(**changes)
    except ValueError as exc:
        raise IdentificationError(f'the identified values are not a valid parameter set: {exc}') from None


def identify(run: RunData, base: Parameters, *, fit_prony: bool = False) -> Identification:
    """Fit the amplifier and the film to the ramp in ``run`` (module docstring).

    Raises:
        IdentificationError: with a message for the user.
    """
    record = ramp_record(run)
    amplifier = None
    if np.isfinite(record.command_v).any():
        amplifier = fit_amplifier_delayed(record, base.amplifier_max_output_v)
    film = fit_film(record, base, fit_prony=fit_prony)
    params = identified_parameters(base, film, amplifier)
    return Identification(amplifier=amplifier, film=film, params=params, base=base)


def quasi_static_error(a: Parameters, b: Parameters, voltages_v: np.ndarray) -> float:
    """Largest |F_a(V) − F_b(V)| / F_b(V) of the static force (no creep) over ``voltages_v`` [-]."""
    worst = 0.0
    for v in np.asarray(voltages_v, dtype=float):
        fb = static_force_n(float(v), b)
        worst = max(worst, abs(static_force_n(float(v), a) - fb) / abs(fb))
    return worst


def _yaml_float(value: float) -> str:
    """``repr`` of a float as YAML 1.1 reads it back as a float (``9e-07`` would be a string)."""
    text = repr(float(value))
    mantissa, e, exponent = text.partition('e')
    return f'{mantissa}.0e{exponent}' if e and '.' not in mantissa else text


def write_plant_yaml(path: Path | str, params: Parameters, comment_lines: list[str] | None = None,
                     node_name: str = 'plant') -> Path:
    """Write ``params`` as a ROS 2 parameter file (``plant: ros__parameters: ...``, plant.yaml format)."""
    path = Path(path)
    lines = [f'# {c}' for c in (comment_lines or [])]
    lines += [f'{node_name}:', '  ros__parameters:']
    for spec in parameter_specs():
        value = getattr(params, spec.name)
        lines.append(f'    # {spec.description} [{spec.unit}]')
        lines.append(f'    {spec.name}: {value!r}' if spec.type == 'int' else f'    {spec.name}: {_yaml_float(value)}')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


__all__ = ['AmplifierFit', 'FilmFit', 'Identification', 'IdentificationError', 'RampRecord', 'fit_amplifier',
           'fit_film', 'identified_parameters', 'identify', 'quasi_static_error', 'ramp_record',
           'write_plant_yaml']
