"""The control laws side by side on the same staircase, offline, with their targets.

Each law of the entry-point group (by default the project's four: ``pid``,
``nonlinear``, ``feedforward``, ``creep_compensated``) runs with its default
parameters (``config/force_controller.yaml``) through
:func:`deap_sim.closed_loop.simulate` on the paper's staircase
4.3 → 2.5 N (:data:`~deap_sim.closed_loop.PAPER_STAIRCASE`), then holds
the last level, 2.5 N, for a minute. Per level (the film's force, the plant's
ground truth):

* overshoot [% of the 0.3 N step] and settling time (1 % band of the step,
  3 mN; :func:`~deap_sim.closed_loop.step_metrics`), and the spread of
  the settling times over the levels (max/min);
* IAE, ∫|F − F*| dt over the level [N s];
* over the last 60 % of the level, the command's mean [V] and RMS drift
  (RMS of the command about that mean) [V], and the same RMS drift of the
  law's integral term: the command must drift while the film creeps
  (Figs. 10–11), whichever law holds the force; what creep compensation
  changes is which part of the law does it.

On the one-minute hold, the drift of the integral term from 1 s after the
step to the end (end minus start and peak to peak), against which the
``creep_compensated`` target is set.

Run ``scripts/in-env python bench/four_laws.py`` to print the tables.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from deap_control import settings
from deap_control.laws.registry import LawRegistry
from deap_model import DEFAULT_PARAMETERS, Parameters
from deap_sim.closed_loop import PAPER_STAIRCASE, ClosedLoopRun, Staircase, simulate, step_metrics

LAW_NAMES = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
"""The laws of the table, in its order."""

HOLD_S = 60.0
"""How long the last level is held for the integral-drift figure [s]."""

HOLD_START_S = 1.0
"""The hold's drift is measured from this long after its step (settled) [s]."""

LATE_FRACTION = 0.6
"""The command figures use the last 60 % of each level."""


@dataclass(frozen=True)
class LevelFigures:
    """One level of the staircase for one law (module docstring for the definitions)."""

    setpoint_n: float
    overshoot_pct: float
    settling_time_s: float
    iae_n_s: float
    command_mean_v: float
    command_rms_drift_v: float
    i_term_rms_drift_v: float
    completed: bool


@dataclass(frozen=True)
class HoldFigures:
    """The one-minute hold of the last level.

    Attributes:
        setpoint_n: the level held [N].
        duration_s: the window the drift is taken over [s].
        i_term_drift_v: integral term at the end minus at the start [V].
        i_term_peak_to_peak_v: its peak to peak over the window [V].
        command_drift_v: the command at the end minus at the start [V].
        force_rms_error_n: RMS of F − F* over the window [N].
    """

    setpoint_n: float
    duration_s: float
    i_term_drift_v: float
    i_term_peak_to_peak_v: float
    command_drift_v: float
    force_rms_error_n: float


@dataclass(frozen=True)
class LawFigures:
    """A law's figures on the staircase and on the hold (None where the film broke down)."""

    name: str
    levels: tuple[LevelFigures, ...]
    hold: HoldFigures | None
    breakdown_time_s: float

    @property
    def settling_spread(self) -> float:
        """Largest over smallest settling time of the levels; inf if one never settles."""
        times = [lv.settling_time_s for lv in self.levels]
        if not times or not all(math.isfinite(t) and lv.completed for t, lv in zip(times, self.levels)):
            return math.inf
        return max(times) / min(times)

    @property
    def mean_settling_time_s(self) -> float:
        """Mean settling time over the levels; inf if one never settles [s]."""
        times = [lv.settling_time_s for lv in self.levels]
        return float(np.mean(times)) if all(math.isfinite(t) for t in times) else math.inf

    @property
    def max_overshoot_pct(self) -> float:
        return max(lv.overshoot_pct for lv in self.levels)


def hold_profile(profile: Staircase = PAPER_STAIRCASE, hold_s: float = HOLD_S) -> Staircase:
    """``profile`` with its last level held ``HOLD_START_S + hold_s`` longer, at least."""
    extra = math.ceil((HOLD_START_S + hold_s) / profile.dwell_s)
    return Staircase(profile.levels_n + (profile.levels_n[-1],) * extra, profile.dwell_s,
                     profile.lead_in_s)


def law_figures(name: str, run: ClosedLoopRun, profile: Staircase, hold_s: float | None) -> LawFigures:
    """The figures of a run of ``profile``, or of :func:`hold_profile` of it with ``hold_s``."""
    metrics = step_metrics(run, profile)
    t, force, command, i_term = run.time_s, run.force_n, run.command_v, run.i_term_v
    rows = []
    for i, m in enumerate(metrics):
        t0 = profile.step_times_s[i]
        t1 = t0 + profile.dwell_s
        level = (t > t0) & (t <= t1 + 1e-9)
        late = (t > t0 + (1.0 - LATE_FRACTION) * profile.dwell_s) & (t <= t1 + 1e-9)
        if m.completed and late.any():
            iae = float(np.sum(np.abs(force[level] - m.setpoint_n)) * (t[1] - t[0]))
            mean = float(np.mean(command[late]))
            rms = float(np.sqrt(np.mean((command[late] - mean) ** 2)))
            i_rms = float(np.std(i_term[late])) if i_term.size else math.nan
        else:
            iae = mean = rms = i_rms = math.nan
        rows.append(LevelFigures(m.setpoint_n, m.overshoot_pct, m.settling_time_s, iae, mean, rms,
                                 i_rms, m.completed))
    hold = None
    if hold_s is not None and math.isnan(run.breakdown_time_s):
        start = profile.step_times_s[-1] + HOLD_START_S
        window = (t >= start) & (t <= start + hold_s + 1e-9)
        i_w, c_w = i_term[window], command[window]
        hold = HoldFigures(setpoint_n=profile.levels_n[-1], duration_s=float(t[window][-1] - t[window][0]),
                           i_term_drift_v=float(i_w[-1] - i_w[0]), i_term_peak_to_peak_v=float(np.ptp(i_w)),
                           command_drift_v=float(c_w[-1] - c_w[0]),
                           force_rms_error_n=float(np.sqrt(np.mean((force[window] - profile.levels_n[-1]) ** 2))))
    return LawFigures(name, tuple(rows), hold, run.breakdown_time_s)


def compare_laws(names: Sequence[str] = LAW_NAMES, *, params: Parameters = DEFAULT_PARAMETERS,
                 seed: int | None = 0, values: Mapping[str, Any] | None = None,
                 profile: Staircase = PAPER_STAIRCASE, hold_s: float | None = HOLD_S,
                 registry: LawRegistry | None = None) -> list[LawFigures]:
    """Run each law on ``profile`` plus the hold, on the plant ``params``; return their figures.

    Args:
        names: laws of ``registry`` (default: the installed ones).
        values: the controller's parameter values (default: every declared default).
        hold_s: length of the hold of the last level; None = no hold.
    """
    registry = settings.LAWS if registry is None else registry
    values = {spec.name: spec.default for spec in settings.controller_params(registry)} \
        if values is None else dict(values)
    run_profile = hold_profile(profile, hold_s) if hold_s is not None else profile
    figures = []
    for name in names:
        law = settings.build_law({**values, 'controller_type': name}, registry=registry)
        run = simulate(law, run_profile, params=params, seed=seed)
        figures.append(law_figures(name, run, profile, hold_s))
    return figures


# ---------------------------------------------------------------------- presentation
def _num(value: float, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '—'
    if math.isinf(value):
        return 'never'
    return format(value, fmt)


def format_table(figures: Sequence[LawFigures], title: str = '') -> str:
    """The figures as one Markdown table: a row per law and level, then a row per law's summary."""
    out = [f'#### {title}\n'] if title else []
    out += ['| law | level [N] | overshoot [%] | settling [s] | IAE [mN s] | command mean [V] | '
            'command RMS drift [mV] | integral RMS drift [mV] |',
            '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for f in figures:
        for lv in f.levels:
            if not lv.completed:
                out.append(f'| {f.name} | {lv.setpoint_n:.1f} | film broke down at '
                           f'{f.breakdown_time_s:.3f} s | | | | | |')
                continue
            out.append(f'| {f.name} | {lv.setpoint_n:.1f} | {_num(lv.overshoot_pct, ".2f")} | '
                       f'{_num(lv.settling_time_s, ".3f")} | {_num(lv.iae_n_s * 1e3, ".2f")} | '
                       f'{_num(lv.command_mean_v, ".4f")} | {_num(lv.command_rms_drift_v * 1e3, ".2f")} | '
                       f'{_num(lv.i_term_rms_drift_v * 1e3, ".2f")} |')
    held = next((f.hold for f in figures if f.hold is not None), None)
    hold_title = f'hold of {held.setpoint_n:g} N for {held.duration_s:.0f} s: ' if held else 'hold: '
    out += ['', '| law | max overshoot [%] | mean settling [s] | settling spread max/min | '
            f'{hold_title}integral drift [mV] | integral p-p [mV] | command drift [mV] | '
            'force RMS error [mN] |', '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for f in figures:
        h = f.hold
        hold = ('| film broke down | | | |' if h is None else
                f'| {h.i_term_drift_v * 1e3:.2f} | {h.i_term_peak_to_peak_v * 1e3:.2f} | '
                f'{h.command_drift_v * 1e3:.1f} | {h.force_rms_error_n * 1e3:.3f} |')
        out.append(f'| {f.name} | {_num(f.max_overshoot_pct, ".2f")} | {_num(f.mean_settling_time_s, ".3f")} | '
                   f'{_num(f.settling_spread, ".2f")} {hold}')
    return '\n'.join(out) + '\n'


def target_verdicts(figures: Sequence[LawFigures]) -> list[tuple[str, bool, str]]:
    """The laws' targets against ``figures``: (target, met, the figures behind it).

    The feedforward law settles in at most half the nonlinear law's time, at <= 1 % overshoot,
    its settling within 1.2x over all levels; the creep-compensated law's integral drifts
    <= 0.25x the nonlinear law's over the hold.
    """
    by = {f.name: f for f in figures}
    verdicts = []
    if 'feedforward' in by and 'nonlinear' in by:
        ff, nl = by['feedforward'], by['nonlinear']
        ratio = ff.mean_settling_time_s / nl.mean_settling_time_s
        verdicts.append(('feedforward settles in <= 0.5x the nonlinear law\'s time', ratio <= 0.5,
                         f'{ff.mean_settling_time_s:.3f} s against {nl.mean_settling_time_s:.3f} s '
                         f'(x{ratio:.2f}, mean over the levels)'))
        verdicts.append(('... at <= 1 % overshoot', ff.max_overshoot_pct <= 1.0,
                         f'largest overshoot {ff.max_overshoot_pct:.2f} %'))
        verdicts.append(('... with its settling within 1.2x over all levels', ff.settling_spread <= 1.2,
                         f'max/min {ff.settling_spread:.2f}'))
    if 'creep_compensated' in by and 'nonlinear' in by:
        cc, nl = by['creep_compensated'].hold, by['nonlinear'].hold
        if cc is not None and nl is not None:
            ratio = abs(cc.i_term_drift_v) / abs(nl.i_term_drift_v)
            verdicts.append((f'creep_compensated holds {cc.setpoint_n:g} N for {cc.duration_s:.0f} s '
                             'with its integral drifting <= 0.25x the nonlinear law\'s', ratio <= 0.25,
                             f'{cc.i_term_drift_v * 1e3:+.2f} mV against {nl.i_term_drift_v * 1e3:+.2f} mV '
                             f'(x{ratio:.3f}); peak to peak {cc.i_term_peak_to_peak_v * 1e3:.2f} against '
                             f'{nl.i_term_peak_to_peak_v * 1e3:.2f} mV'))
    return verdicts


def format_verdicts(figures: Sequence[LawFigures]) -> str:
    return '\n'.join(f'- {"met" if ok else "MISSED"}: {what}: {detail}'
                     for what, ok, detail in target_verdicts(figures)) + '\n'


MISMATCHED_PLANT = DEFAULT_PARAMETERS.replace(
    relative_permittivity=DEFAULT_PARAMETERS.relative_permittivity * 1.05,
    electrostatic_creep_fraction=0.06, amplifier_offset_c11_v=230.0)
"""A plant the laws' (default) film model gets wrong, as an identification might: ε_r 5 %
higher (5 % more force per V², Eq. 13), creep fraction 0.06 instead of 0.04 (Figs. 10-11),
amplifier offset C11 230 V instead of 210 V (Eq. 12)."""

CASES: tuple[tuple[str, Parameters], ...] = (
    ('noise-free load cell', DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0)),
    ('default load-cell noise (6.7 mN rms, seed 0)', DEFAULT_PARAMETERS),
    ('load-cell noise, plant unlike the laws\' model (eps_r +5 %, creep 0.06, C11 230 V)',
     MISMATCHED_PLANT),
)
"""The cases of :func:`report_section`: (title, plant parameters)."""


def report_section(cases: Sequence[tuple[str, Parameters]] = CASES, *, hold_s: float = HOLD_S,
                   heading: str = '### The four control laws on the staircase (offline)') -> str:
    """Markdown for a report: per case, the table of :func:`format_table` and the verdicts.

    About 20 s of CPU per case (four laws, 15 s of staircase and a minute of hold each).
    """
    parts = [heading, '', 'Each law with its default parameters (config/force_controller.yaml) on the '
             'paper\'s staircase 4.3 -> 2.5 N (2.5 s per level), then 2.5 N held for '
             f'{hold_s:g} s, offline (deap_analysis.law_comparison). Film force; settling in the 1 % band '
             'of the 0.3 N step; command figures over the last 60 % of each level; the hold\'s '
             f'integral drift from {HOLD_START_S:g} s after the step.', '']
    for title, params in cases:
        figures = compare_laws(params=params, seed=0, hold_s=hold_s)
        parts += [format_table(figures, title), format_verdicts(figures)]
    return '\n'.join(parts)
