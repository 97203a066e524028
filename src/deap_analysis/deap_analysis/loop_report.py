"""Two sections of the report: the open loop against the identified film, and the closed
loop's poles against the set point beside the oscillation the graph showed.

* :func:`identified_open_loop`: :func:`~deap_analysis.identification.identify` on the
  demo's ramp bag, so the open-loop section gives the error against the model fitted to the
  run (the paper's ≈ 1 % is that kind of number) beside the error against the textbook static
  model of the parameter file.
* :func:`pid_pole_sweep`, :func:`figure_poles`, :func:`poles_markdown`: the linearised loop of
  :mod:`deap_control.loop_model` with the standard PID's default gains at each set point of the
  staircase (the paper's "model for the closed loop"), plotted with the oscillation frequencies
  that the step metrics found on the recorded run.
* :func:`staircase_metrics`: those step metrics on an offline run of a known staircase
  (the Fig. 8 tests, ``bench/fig8_routes.py``).
* :func:`pid_hold_steps`, :func:`hold_stability_markdown`: the standard PID on the staircase's
  levels, each held long enough (≥ 20 s) to tell a growing ring from a steady one, offline
  (:func:`deap_sim.closed_loop.simulate`), judged on the force at the load cell: the basis
  of the report's "lowest set point without oscillation".

No ROS: bags and models only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from deap_analysis import RunData, StepMetrics, step_metrics
from deap_analysis.identification import Identification, IdentificationError, identify
from deap_analysis.metrics import SUSTAINED_ENVELOPE_VARIATION
from deap_analysis.plots import _new_figure, save_png
from deap_analysis.steps import Step
from deap_control import settings
from deap_control.laws.pid import gains_from_params
from deap_control.loop_model import LoopPoint, pole_sweep
from deap_model import Parameters
from deap_sim.closed_loop import LoopElements, Staircase, simulate


def staircase_metrics(time_s: np.ndarray, force_n: np.ndarray, profile: Staircase) -> dict[float, StepMetrics]:
    """The analysis module's metrics of every step of ``profile`` that ran to its end, by set point.

    For an offline run (:func:`deap_sim.closed_loop.simulate`), whose steps are
    known and need no detection: ``force_n`` is the run's measured (``raw_force_n``)
    or true (``force_n``) force, and a run cut short by breakdown has no metrics for
    the steps it did not finish.
    """
    out = {}
    starts = profile.step_times_s
    for i, t0 in enumerate(starts):
        t1 = t0 + profile.dwell_s
        if len(time_s) == 0 or time_s[-1] < t1 - 1e-6:
            break
        step = Step(index=i, t_start_s=t0, t_end_s=t1, from_n=profile.levels_n[i], to_n=profile.levels_n[i + 1])
        out[step.to_n] = step_metrics(time_s, force_n, step, previous_start_s=starts[i - 1] if i else None)
    return out


#: How long :func:`pid_hold_steps` holds each level [s] (≥ ``MIN_STABILITY_HOLD_S``).
PID_HOLD_S = 25.0
#: Transport delay of the offline loop the hold basis uses [samples beyond the hold]: 0, the
#: composed graph's (each command reaches the amplifier before the next physics step); its PID
#: ring at 3.4 N grows on the graph as offline with 0, and not with the offline default of 1.
GRAPH_DELAY_SAMPLES = 0


def pid_hold_steps(params: Parameters, levels_n: Sequence[float], *, hold_s: float = PID_HOLD_S,
                   delay_samples: int = GRAPH_DELAY_SAMPLES, seed: int = 0,
                   values: Mapping[str, Any] | None = None) -> list[StepMetrics]:
    """The default PID on the staircase ``levels_n`` with each level held ``hold_s``, offline.

    The run (:func:`deap_sim.closed_loop.simulate`, plant ``params``, load-cell noise
    ``seed``, the controller's defaults or ``values``, ``delay_samples`` of transport delay)
    is analysed on the force the load cell senses (``load_cell_force_n``, where the clamp
    mode rings); each step's :attr:`~deap_analysis.StepMetrics.stability` is then
    judged on a hold of ``hold_s`` less the rise. Steps the run did not finish (breakdown)
    are left out.
    """
    from deap_control import settings
    values = default_controller_values() if values is None else dict(values)
    profile = Staircase(levels_n=tuple(float(f) for f in levels_n), dwell_s=hold_s, lead_in_s=5.0)
    law = settings.build_law({**values, 'controller_type': 'pid'})
    elements = LoopElements(delay_samples=delay_samples,
                            lowpass_cutoff_hz=float(values.get('measurement_lowpass_hz', 3.0)))
    run = simulate(law, profile, params=params, elements=elements, seed=seed)
    return list(staircase_metrics(run.time_s, run.load_cell_force_n, profile).values())


def hold_stability_markdown(steps: Sequence[StepMetrics], check: Sequence[StepMetrics] = (),
                            check_label: str = '') -> str:
    """One row per held level: the ring's frequency, σ ± its error, ζ, amplitude, the verdict
    (and, if given, the verdict of ``check``, the same levels another way).

    ζ is left out (—) for a ring that the noise drives through a damped mode (steady, its
    envelope varying like a Rayleigh variable): the trend of a stationary envelope is 0
    whatever the mode's damping, so it would not be the mode's ζ.
    """
    by_target = {round(s.to_n, 3): s for s in check}
    head = '| set point [N] | hold [s] | ring [Hz] | σ [1/s] | ζ | ring amplitude [mN] | stability |'
    rule = '|---|---|---|---|---|---|---|'
    if check:
        head, rule = head + f' {check_label} |', rule + '---|'
    rows = [head, rule]
    for s in sorted(steps, key=lambda s: -s.to_n):
        sigma = '—' if not math.isfinite(s.ring_growth_per_s) else \
            f'{s.ring_growth_per_s:+.3f} ± {s.ring_growth_stderr_per_s:.3f}'
        driven = s.ring_verdict == 'steady' and not s.ring_envelope_variation < SUSTAINED_ENVELOPE_VARIATION
        zeta = '—' if not math.isfinite(s.ring_damping_ratio) or driven else f'{s.ring_damping_ratio:+.5f}'
        freq = '—' if not math.isfinite(s.ring_frequency_hz) else f'{s.ring_frequency_hz:.1f}'
        verdict = s.stability + (' (grew into a limit cycle)' if s.ring_saturated else
                                 ' (a ring the noise drives: steady, Rayleigh envelope)' if driven else '')
        row = (f'| {s.to_n:.2f} | {s.hold_s:.1f} | {freq} | {sigma} | {zeta} | {s.ring_amplitude_n * 1e3:.3g} | '
               f'{verdict} |')
        if check:
            c = by_target.get(round(s.to_n, 3))
            row += f' {"—" if c is None else c.stability} |'
        rows.append(row)
    return '\n'.join(rows)


def identified_open_loop(run: RunData, params: Parameters) -> tuple[list[str], dict[str, Any]]:
    """Markdown lines and metrics of the ramp against the film identified from it (module docstring)."""
    try:
        found: Identification = identify(run, params)
    except IdentificationError as exc:
        return [f'Identification from this ramp failed: {exc}'], {'error': str(exc)}
    f = found.film
    lines = ['**Against the model identified from this ramp** (`ros2 run deap_analysis identify BAG`: Eq. 12, '
             'pre-tension, the Eq. 13 coefficient with z(V) by Eq. 9, the creep; `deap_analysis.'
             'identification`):', '',
             '| quantity | value |', '|---|---|',
             f'| RMS error [mN] (paper: 10.5) | {f.rms_error_n * 1e3:.3g} |',
             f'| max abs error [mN] (paper: 26.7) | {f.max_error_n * 1e3:.3g} |',
             f'| max abs error / force [%] (paper: ≈ 1) | {f.max_error_rel * 100:.3g} |',
             f'| on 10 ms means: RMS / max [mN] | {f.binned_rms_error_n * 1e3:.3g} / '
             f'{f.binned_max_error_n * 1e3:.3g} |',
             '', 'Identified: ' + '; '.join(found.summary_lines()[:-1]) + '.']
    metrics = {'rms_error_n': f.rms_error_n, 'max_abs_error_n': f.max_error_n, 'max_abs_error_rel': f.max_error_rel,
               'binned_rms_error_n': f.binned_rms_error_n, 'binned_max_error_n': f.binned_max_error_n,
               'pretension_force_n': f.pretension_force_n, 'electrostatic_coefficient_f': f.electrostatic_coefficient_f,
               'relative_permittivity': f.relative_permittivity, 'creep_fraction': f.creep_fraction,
               'amplifier_gain_c10': found.params.amplifier_gain_c10,
               'amplifier_offset_c11_v': found.params.amplifier_offset_c11_v}
    return lines, metrics


def default_controller_values() -> dict[str, Any]:
    """The force controller's declared defaults (``config/force_controller.yaml``)."""
    return {spec.name: spec.default for spec in settings.CONTROLLER_PARAMS}


def pid_pole_sweep(params: Parameters, setpoints_n: Sequence[float],
                   values: Mapping[str, Any] | None = None) -> list[LoopPoint]:
    """The standard PID's closed-loop poles at each set point (its gains from ``values``, default the config)."""
    values = default_controller_values() if values is None else values
    elements = LoopElements(lowpass_cutoff_hz=float(values.get('measurement_lowpass_hz', 3.0)))
    pid_values = {name[len('pid.'):]: value for name, value in values.items() if name.startswith('pid.')}
    return pole_sweep(gains_from_params(pid_values), setpoints_n, params, elements)


def figure_poles(points: Sequence[LoopPoint], observed: Sequence[StepMetrics] = (), max_hz: float = 60.0):
    """Poles in the s-plane per set point (left) and the dominant pair's frequency and damping
    against the set point beside the graph's oscillation (right)."""
    fig, axes = _new_figure(1, 2, width_in=11.0, height_in=4.2)
    ax_s, ax_f = axes[0]
    cmap = matplotlib.colormaps['viridis']
    forces = [p.setpoint_n for p in points]
    lo, hi = min(forces), max(forces)
    for p in points:
        near = p.poles[np.abs(p.poles) < 2 * math.pi * max_hz]
        shade = 0.0 if hi == lo else (p.setpoint_n - lo) / (hi - lo)
        color = cmap(shade)
        ax_s.scatter(near.real, near.imag / (2 * math.pi), s=18, color=color, label=f'{p.setpoint_n:.1f} N')
    ax_s.axvline(0.0, color='k', lw=0.8)
    ax_s.set_xlabel('Re p [1/s]')
    ax_s.set_ylabel('Im p / 2π [Hz]')
    ax_s.set_title('closed-loop poles (standard PID, linearised)')
    ax_s.legend(fontsize=7, ncol=2)
    ax_f.plot(forces, [p.frequency_hz for p in points], 'o-', label='dominant pole: |Im p| / 2π')
    seen = [(s.to_n, s.oscillation_frequency_hz) for s in observed if s.oscillation_amplitude_n > 0]
    if seen:
        ax_f.plot(*zip(*seen), 's', ms=8, mfc='none', label='oscillation of the recorded run (spectrum)')
    ax_f.set_xlabel('set point [N]')
    ax_f.set_ylabel('frequency [Hz]')
    ax_f.invert_xaxis()
    ax_z = ax_f.twinx()
    ax_z.plot(forces, [p.damping_ratio for p in points], 'x--', color='tab:red', label='damping ratio ζ')
    ax_z.axhline(0.0, color='tab:red', lw=0.6)
    ax_z.set_ylabel('ζ of the dominant pole', color='tab:red')
    ax_f.legend(fontsize=8, loc='upper left')
    ax_f.set_title('dominant pole against the set point')
    return fig


def poles_markdown(points: Sequence[LoopPoint], observed: Sequence[StepMetrics] = ()) -> str:
    """One row per set point: V₀, dF/dV_sig, the dominant pole, and the recorded oscillation there."""
    by_target = {round(s.to_n, 3): s for s in observed}
    rows = ['| set point [N] | V₀ [kV] | dF/dV_sig [N/V] | dominant pole [Hz] | ζ | stable | recorded oscillation |',
            '|---|---|---|---|---|---|---|']
    for p in points:
        s = by_target.get(round(p.setpoint_n, 3))
        seen = ('—' if s is None else 'none' if s.oscillation_amplitude_n == 0 else
                f'{s.oscillation_amplitude_n * 1e3:.3g} mN at {s.oscillation_frequency_hz:.3g} Hz')
        rows.append(f'| {p.setpoint_n:.2f} | {p.voltage_v * 1e-3:.2f} | {p.plant_gain_n_per_v:.3f} | '
                    f'{p.frequency_hz:.3g} | {p.damping_ratio:.3f} | {"yes" if p.stable else "**no**"} | {seen} |')
    return '\n'.join(rows)


def closed_loop_model_section(params: Parameters, pid_steps: Sequence[StepMetrics], setpoints_n: Sequence[float],
                              figure_path: Path, rel: str) -> tuple[str, dict[str, Any]]:
    """The report's "closed loop explained" section and its metrics (``rel``: the figure's link)."""
    points = pid_pole_sweep(params, setpoints_n)
    save_png(figure_poles(points, pid_steps), figure_path)
    text = '\n'.join([
        '### The closed loop explained: the standard PID linearised at each set point', '',
        'The loop of `deap_control.loop_model` about the static operating point of each set point: the PID of '
        'Eq. 11 with its filtered derivative and the default gains, the plant gain dF/dV at that voltage (Eqs. 1, '
        '9, 13; it grows with V, so a PID tuned at 4.0 N meets a higher loop gain below), the amplifier lag, the '
        'film\'s drive lag and the clamp mode if the parameters have them, the controller\'s measurement low-pass '
        'and the transport delay (Padé). The dominant pole is the oscillatory pole with the largest real part; '
        'the last column is what the step metrics found on the recorded run (a spectral peak clear of the noise '
        'floor, `deap_analysis.spectrum`).', '',
        poles_markdown(points, pid_steps), '', f'![closed-loop poles]({rel})'])
    metrics = {'points': [{'setpoint_n': p.setpoint_n, 'voltage_v': p.voltage_v,
                           'plant_gain_n_per_v': p.plant_gain_n_per_v, 'dominant_frequency_hz': p.frequency_hz,
                           'dominant_damping_ratio': p.damping_ratio, 'stable': p.stable} for p in points]}
    return text, metrics


__all__ = ['GRAPH_DELAY_SAMPLES', 'PID_HOLD_S', 'closed_loop_model_section', 'default_controller_values',
           'figure_poles', 'hold_stability_markdown', 'identified_open_loop', 'pid_hold_steps', 'pid_pole_sweep',
           'poles_markdown']
