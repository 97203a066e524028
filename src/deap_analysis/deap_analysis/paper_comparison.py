"""The paper's numbers beside ours: the quantities, their precise definitions, the table.

The paper (Secs. 5.1-5.3) reports:

* Sec. 5.1: the Ogden fit (Eq. 20) has "a maximum error of 3.7 % of the
  mechanical stress";
* Sec. 5.2: over the open-loop voltage ramp, "the mean square error obtained is
  only 10.5 mN" (a mean *square* error in mN is a root-mean-square error, so we
  compare the RMS error) and "the maximum absolute error ... is 26.7 mN,
  approximately 1 % of the experimental value", breakdown "at approximately
  7.5 kV";
* Sec. 5.3: the standard PID "presents an oscillatory behavior with significant
  overshoot for smaller force set points ... it is not possible to reach
  desired forces below 3100 mN", while the nonlinear controller "achieves a
  consistent step response independently of the desired force level" (no
  number).

For the last two we define (on :class:`~deap_analysis.StepMetrics`, whose
module documents rise, overshoot, settling):

* a step is **reached without oscillation** when it settles -- stays inside
  the settling band (1 % of the step) from some time on until the next step --
  does not oscillate on the way: the force crosses that band about the set
  point fewer than three times (``oscillation_amplitude_n`` is 0) -- and its
  ring neither grows nor is sustained (``StepMetrics.stability``: the ring's
  growth rate σ over the hold, :func:`deap_analysis.spectrum.ring_growth`).
  Overshoot alone does not count against it: the paper separates "oscillatory
  behavior" from "significant overshoot", and reports the overshoot in its own row;
* a step is **held without oscillation** when it settles and its hold was
  long enough to call its ring stable
  (``stability == 'stable'``: at least 20 s, which resolves a ring growing ×e
  in 10 s; the clamp mode's ring under the default PID grows that slowly at
  3.5 N);
* the **lowest set point without oscillation** is the lowest target of a
  descending staircase down to which every step is held without oscillation
  (:func:`lowest_setpoint_n` with ``require_hold``; None if the first step
  already fails). On steps shorter than 20 s only the growth that shows in
  them counts (``require_hold=False``): an upper bound of the stable range,
  not a verdict of stability;
* **consistency** of a controller across a staircase: the largest overshoot and
  the spread (max - min) of the settling times over its steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from deap_analysis import OpenLoopError, StepMetrics
from deap_analysis.metrics import MIN_STABILITY_HOLD_S

#: Sec. 5.1: maximum relative stress error of the Ogden fit [-].
PAPER_OGDEN_MAX_ERROR = 0.037
#: Sec. 5.2: mean square (RMS) error of the force model over the ramp [N].
PAPER_OPEN_LOOP_RMS_ERROR_N = 0.0105
#: Sec. 5.2: maximum absolute error of the force model [N] ...
PAPER_OPEN_LOOP_MAX_ABS_ERROR_N = 0.0267
#: ... "approximately 1 % of the experimental value" [-].
PAPER_OPEN_LOOP_MAX_REL_ERROR = 0.01
#: Sec. 5.2: breakdown voltage of the ramp [V].
PAPER_BREAKDOWN_V = 7500.0
#: Sec. 5.3: the PID cannot reach set points below this [N].
PAPER_PID_LOWEST_SETPOINT_N = 3.1
def reached_without_oscillation(step: StepMetrics) -> bool:
    """Settled within the step, with no oscillation about the set point and no ring that grows
    or persists (module docstring)."""
    return step.settled and step.oscillation_amplitude_n == 0.0 and not step.oscillation_grows_or_persists


def held_without_oscillation(step: StepMetrics) -> bool:
    """Settled, on a hold long enough to call its ring stable (module docstring).

    On such a hold the ring's growth decides: a ring that decays over it is no oscillation of
    the loop, so the band crossings of :func:`reached_without_oscillation` (which a ring that
    noise drives through the damped clamp mode passes over 20 s) are not counted.
    """
    return step.settled and step.stability == 'stable'


def lowest_setpoint_n(steps: Sequence[StepMetrics], *, require_no_oscillation: bool = True,
                      require_hold: bool = False) -> float | None:
    """Lowest target of a descending staircase down to which every step passes.

    A step passes when :func:`reached_without_oscillation` (with ``require_hold``,
    :func:`held_without_oscillation`); with ``require_no_oscillation=False`` when it
    merely settles (an oscillation that dies out before the next step allowed).
    Steps are taken from the highest target down; None if the first one fails or
    there are none.
    """
    lowest = None
    for step in sorted(steps, key=lambda s: -s.to_n):
        if not require_no_oscillation:
            ok = step.settled
        else:
            ok = held_without_oscillation(step) if require_hold else reached_without_oscillation(step)
        if not ok:
            break
        lowest = step.to_n
    return lowest


def _stability_text(steps: Sequence[StepMetrics]) -> str:
    """Per level: the ring's σ [1/s] and verdict, highest set point first."""
    parts = []
    for s in sorted(steps, key=lambda s: -s.to_n):
        sigma = '—' if not math.isfinite(s.ring_growth_per_s) else f'σ {s.ring_growth_per_s:+.2f}/s'
        parts.append(f'{s.to_n:.2f} N: {s.stability} ({sigma})')
    return '; '.join(parts)


@dataclass(frozen=True)
class Consistency:
    """How alike a controller's step responses are across a staircase."""

    steps: int
    settled_steps: int
    max_overshoot_pct: float
    settling_min_s: float
    settling_max_s: float

    @property
    def settling_spread_s(self) -> float:
        return self.settling_max_s - self.settling_min_s

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['settling_spread_s'] = self.settling_spread_s
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def consistency(steps: Sequence[StepMetrics]) -> Consistency:
    """Largest overshoot and range of settling times over ``steps`` (NaN when there are none)."""
    settling = [s.settling_time_s for s in steps if s.settled]
    overshoot = [s.overshoot_pct for s in steps if math.isfinite(s.overshoot_pct)]
    return Consistency(
        steps=len(steps), settled_steps=len(settling),
        max_overshoot_pct=max(overshoot) if overshoot else math.nan,
        settling_min_s=min(settling) if settling else math.nan,
        settling_max_s=max(settling) if settling else math.nan)


@dataclass(frozen=True)
class Row:
    """One line of the comparison table (cells already formatted)."""

    quantity: str
    paper: str
    ours: str
    difference: str


def _num(value: float | None, fmt: str, unit: str = '') -> str:
    if value is None or not math.isfinite(value):
        return '—'
    return f'{value:{fmt}}{unit}'


def _diff(ours: float | None, paper: float, fmt: str, unit: str, relative: bool = True) -> str:
    if ours is None or not math.isfinite(ours):
        return '—'
    d = ours - paper
    text = f'{d:+{fmt}}{unit}'
    if relative and paper:
        text += f' ({d / paper:+.0%})'
    return text


def comparison_rows(*, ogden_max_error: float | None = None, open_loop: OpenLoopError | None = None,
                    breakdown_v: float | None = None, pid_steps: Sequence[StepMetrics] | None = None,
                    nonlinear_steps: Sequence[StepMetrics] | None = None,
                    pid_hold_steps: Sequence[StepMetrics] | None = None,
                    pid_hold_basis: str = 'each level held') -> list[Row]:
    """The table of the paper's numbers and ours; a part left out (None) is not in it.

    ``pid_steps`` are the run's own steps; ``pid_hold_steps``, where given, the PID's steps
    held long enough (≥ 20 s) to call each stable, described by ``pid_hold_basis`` (e.g. the
    offline closed loop): the row "lowest set point without oscillation" is judged on them.
    """
    rows: list[Row] = []
    if ogden_max_error is not None:
        pct = ogden_max_error * 100.0
        rows.append(Row('Ogden fit (Eq. 20): max stress error (Sec. 5.1)', '3.7 %', _num(pct, '.2f', ' %'),
                        _diff(pct, PAPER_OGDEN_MAX_ERROR * 100.0, '.2f', ' pp', relative=False)))
    if open_loop is not None:
        rows.append(Row('Open loop: max absolute force error (Sec. 5.2)', '26.7 mN',
                        _num(open_loop.max_abs_error_n * 1e3, '.1f', ' mN'),
                        _diff(open_loop.max_abs_error_n * 1e3, PAPER_OPEN_LOOP_MAX_ABS_ERROR_N * 1e3, '.1f',
                              ' mN')))
        rows.append(Row('Open loop: that error relative to the force', '≈ 1 %',
                        _num(open_loop.max_abs_error_rel * 100.0, '.2f', ' %'),
                        _diff(open_loop.max_abs_error_rel * 100.0, PAPER_OPEN_LOOP_MAX_REL_ERROR * 100.0,
                              '.2f', ' pp', relative=False)))
        rows.append(Row('Open loop: at voltage', '≈ 7 kV',
                        _num(open_loop.voltage_at_max_error_v * 1e-3, '.2f', ' kV'),
                        _diff(open_loop.voltage_at_max_error_v * 1e-3, 7.0, '.2f', ' kV')))
        rows.append(Row('Open loop: "mean square error" (as RMS)', '10.5 mN',
                        _num(open_loop.rmse_n * 1e3, '.1f', ' mN'),
                        _diff(open_loop.rmse_n * 1e3, PAPER_OPEN_LOOP_RMS_ERROR_N * 1e3, '.1f', ' mN')))
    if breakdown_v is not None:
        rows.append(Row('Open loop: breakdown voltage', '≈ 7.5 kV', _num(breakdown_v * 1e-3, '.2f', ' kV'),
                        _diff(breakdown_v * 1e-3, PAPER_BREAKDOWN_V * 1e-3, '.2f', ' kV')))
    paper_mn = PAPER_PID_LOWEST_SETPOINT_N * 1e3

    def lowest_row(label: str, value: float | None, extra: str = '') -> Row:
        mn = None if value is None else value * 1e3
        return Row(label, '≈ 3100 mN', ('none of the steps' if mn is None else f'{mn:.0f} mN') + extra,
                   _diff(mn, paper_mn, '.0f', ' mN'))

    if pid_hold_steps is not None:
        rows.append(lowest_row(
            f'PID: lowest set point without oscillation (Sec. 5.3; {pid_hold_basis}: settled, and the ring at '
            'the load cell neither growing nor sustained over the hold)',
            lowest_setpoint_n(pid_hold_steps, require_hold=True), f' ({_stability_text(pid_hold_steps)})'))
    if pid_steps is not None:
        n_short = sum(1 for s in pid_steps if not s.hold_s >= MIN_STABILITY_HOLD_S)
        short = ('its steps held ≥ 20 s' if n_short == 0 else
                 f'{n_short} of its {len(pid_steps)} steps held less than 20 s: on those only a ring that grows '
                 'or persists within them counts')
        rows.append(lowest_row(
            'PID: lowest set point reached without oscillation ('
            + ('' if pid_hold_steps is not None else 'Sec. 5.3; ')
            + f'this run: settled, fewer than 3 crossings of the band; {short})',
            lowest_setpoint_n(pid_steps)))
        rows.append(lowest_row('PID: lowest set point it settles at (a decaying oscillation allowed)',
                               lowest_setpoint_n(pid_steps, require_no_oscillation=False)))
        c = consistency(pid_steps)
        rows.append(Row('PID: max overshoot; settling time range over the steps', 'oscillatory, '
                        '"significant overshoot"', _consistency_text(c), '—'))
    if nonlinear_steps is not None:
        c = consistency(nonlinear_steps)
        rows.append(Row('Nonlinear: max overshoot; settling time range over the steps (consistency)',
                        '"consistent step response" (no number)', _consistency_text(c), '—'))
    return rows


def _consistency_text(c: Consistency) -> str:
    if c.steps == 0:
        return 'no steps'
    text = f'{_num(c.max_overshoot_pct, ".2f", " %")}; '
    if c.settled_steps:
        text += (f'{c.settling_min_s:.3f}–{c.settling_max_s:.3f} s (spread {c.settling_spread_s:.3f} s)')
    else:
        text += 'no step settled'
    if c.settled_steps < c.steps:
        text += f'; {c.steps - c.settled_steps} of {c.steps} steps did not settle'
    return text


def rows_markdown(rows: Sequence[Row]) -> str:
    """The rows as a Markdown table."""
    lines = ['| quantity | paper | ours | difference (ours − paper) |', '|---|---|---|---|']
    lines += [f'| {r.quantity} | {r.paper} | {r.ours} | {r.difference} |' for r in rows]
    return '\n'.join(lines)


__all__ = ['Consistency', 'PAPER_BREAKDOWN_V', 'PAPER_OGDEN_MAX_ERROR',
           'PAPER_OPEN_LOOP_MAX_ABS_ERROR_N', 'PAPER_OPEN_LOOP_MAX_REL_ERROR', 'PAPER_OPEN_LOOP_RMS_ERROR_N',
           'PAPER_PID_LOWEST_SETPOINT_N', 'Row', 'comparison_rows', 'consistency', 'held_without_oscillation',
           'lowest_setpoint_n', 'reached_without_oscillation', 'rows_markdown']
