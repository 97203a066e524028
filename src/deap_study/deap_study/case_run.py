"""One case of a study run: the offline closed loop, the reference step metrics, the faults that would latch.

:func:`run_case` builds the case's law as the controller node does (its values; the study's
nominal film, ``spec.film``, as its film model; its limits tightened to the HV driver's clamp
and slew: :func:`deap_study.cases.build_law`), runs :func:`deap_sim.closed_loop.simulate` on the case's
plant and loop over the spec's profile with the case's load-cell noise seed, and returns one
row (:data:`ROW_COLUMNS`, with the varied names after ``seed``: :func:`row_columns`).

* **Metrics** are the analysis module's (:func:`deap_analysis.metrics.step_metrics`: the
  noise-aware band, settling, steady error, oscillation, ring growth) on the force the bench
  records, the load cell's raw force (``raw_force_n``, what ``/load_cell/wrench`` carries),
  for every step of the profile (its times known, no detection), each with the step before
  it as ``previous_start_s``. A step the run did not finish (the film broke down) has no
  metrics and counts as not settled.
* **Reach**: ``levels_out_of_reach`` counts the levels the steps go to that the case's film
  cannot hold at all (:mod:`deap_study.reach`): a film far from the nominal cannot, whatever
  the law, and the metrics of those steps are the bench's limit.
* **Faults** are the HV driver's own (:class:`deap_driver.hv_safety.HvSafety` with its
  default settings), fed the raw force sample by sample as the driver receives it, armed
  from the first sample: its force-step detector (``BREAKDOWN``) and its oscillation
  detector (``OSCILLATION``). The simulated run stops when the plant's film breaks down, so
  the force step the driver would see after it is not in the samples: a breakdown of the
  plant with no earlier fault is ``BREAKDOWN`` at the breakdown's time (the driver latches
  it from the force step or the collapse of the monitored HV). The simulation does not
  model what the driver does after a fault (the output ramped or stepped to 0): the
  metrics are those of the loop left running.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from deap_analysis.metrics import StepMetrics, step_metrics
from deap_analysis.steps import Step
from deap_driver.hv_faults import FaultCode
from deap_driver.hv_safety import HvSafety, HvSafetySettings
from deap_sim.closed_loop import ClosedLoopRun, Staircase, simulate

from .cases import Case, build_law, case_loop, case_plant, case_values
from .reach import levels_out_of_reach
from .spec import StudySpec


class CaseError(RuntimeError):
    """A case that could not run (it names the case; the cause is chained)."""


#: Worst first: a step's :attr:`~deap_analysis.metrics.StepMetrics.stability` and the row's.
STABILITY_ORDER = ('growing', 'sustained', 'undecided', 'stable')

ROW_COLUMNS: dict[str, str] = {
    # inputs
    'case_id': 'the case (deap_study.cases.expand order, from 0)',
    'law': 'the law\'s label',
    'controller_type': 'the law (pid, nonlinear, ...)',
    'grid_index': 'the grid point in the spec\'s full grid (row-major, the first axis slowest)',
    'draw': 'the Monte-Carlo draw, from 0',
    'seed': 'the load-cell noise seed',
    # (here: one column per varied name, row_columns(spec), with the value applied; NaN where the law
    # ignores it; ints for integer names)
    # metrics over the profile's steps, on the raw load-cell force
    'steps': 'steps of the profile (levels - 1)',
    'settled_steps': 'steps that ran to their end and settled in the noise-aware band',
    'overshoot_pct_max': 'largest overshoot over the finished steps [% of the step]; NaN if none finished',
    'overshoot_pct_mean': 'mean overshoot over the finished steps [%]; NaN if none finished',
    'settling_time_s_max': 'largest settling time [s]; inf if a step did not settle or finish',
    'settling_time_s_mean': 'mean settling time [s]; inf if a step did not settle or finish',
    'steady_state_error_n_max': 'largest |steady-state error| over the finished steps [N]; NaN if none',
    'oscillation_amplitude_n_max': 'largest oscillation amplitude over the finished steps [N] (0: none)',
    'ring_growth_per_s_max': 'largest ring growth rate over the finished steps [1/s]; NaN where no ring',
    'stability': 'worst step verdict: growing > sustained > undecided > stable (undecided if none finished)',
    'hv_peak_v': 'highest high voltage across the film [V]',
    # faults
    'fault': 'the first fault the HV driver would have latched: \'\', BREAKDOWN, OSCILLATION, ...',
    'fault_time_s': 'when it would have latched [s]; NaN without a fault',
    'fault_reason': 'the driver\'s reason, \'\' without a fault',
    'breakdown': 'the plant\'s film broke down',
    'levels_out_of_reach': 'the levels the steps go to that the case\'s film cannot hold below the driver\'s '
                           'clamp and breakdown, whatever the law (deap_study.reach); 0: none',
    'stable': 'no fault, every step settled, and no growing or sustained ring',
    # cost
    'sim_wall_s': 'wall time of the case: law, simulation, metrics, faults [s] (differs between reruns)',
}
"""The columns of a row, in order, with what each holds; the varied names come after ``seed``."""

FINISHED_TOLERANCE_S = 1e-6
"""A step whose end the run's last sample misses by more than this did not finish [s]."""

INPUT_COLUMNS = ('case_id', 'law', 'controller_type', 'grid_index', 'draw', 'seed')
"""The leading input columns, before the varied names."""


def row_columns(spec: StudySpec) -> tuple[str, ...]:
    """Every column of the rows of ``spec``, in order: the inputs, the varied names, the rest."""
    rest = tuple(c for c in ROW_COLUMNS if c not in INPUT_COLUMNS)
    return INPUT_COLUMNS + spec.varied_names + rest


def run_cases(cases: Sequence[Case], spec: StudySpec) -> list[dict[str, Any]]:
    """:func:`run_case` of each case, in the order given."""
    return [run_case(case, spec) for case in cases]


def simulate_case(case: Case, spec: StudySpec) -> ClosedLoopRun:
    """The offline closed loop of ``case``: its law (built on the spec's nominal film, tightened to
    the case's driver limits) against its plant and loop, with its load-cell noise seed."""
    return _simulate(case, spec)[0]


def _simulate(case: Case, spec: StudySpec) -> tuple[ClosedLoopRun, int]:
    """:func:`simulate_case`'s run, and how many of the steps' levels its film cannot hold."""
    values = case_values(case, spec)
    elements = case_loop(case, values)
    plant = case_plant(case, spec)
    law = build_law(values, elements, spec.nominal_plant)
    run = simulate(law, spec.profile, params=plant, elements=elements, seed=case.seed)
    return run, len(levels_out_of_reach(spec.profile.levels_n[1:], plant, elements.driver_v_sig_limit_v))


def run_case(case: Case, spec: StudySpec) -> dict[str, Any]:
    """The row of ``case`` (module docstring; :func:`row_columns` gives its keys in order)."""
    return run_case_and_series(case, spec)[0]


def run_case_and_series(case: Case, spec: StudySpec) -> tuple[dict[str, Any], ClosedLoopRun]:
    """:func:`run_case`'s row and the run it was measured on (the replay plots it)."""
    start = time.perf_counter()
    try:
        run, unreachable = _simulate(case, spec)
        metrics = profile_metrics(run, spec.profile)
        fault, fault_time_s, fault_reason = driver_fault(run)
    except Exception as exc:   # the case is named, so that a failed batch says which case to replay
        raise CaseError(f'case {case.case_id} ({case.law}, grid point {case.grid_index}, draw {case.draw}): '
                        f'{type(exc).__name__}: {exc}') from exc
    row: dict[str, Any] = {
        'case_id': case.case_id, 'law': case.law, 'controller_type': case.controller_type,
        'grid_index': case.grid_index, 'draw': case.draw, 'seed': case.seed}
    applied = case.values()
    for name in spec.varied_names:
        row[name] = applied.get(name, math.nan)
    breakdown = math.isfinite(run.breakdown_time_s)
    summary = summarise(metrics)
    row.update(summary)
    row['hv_peak_v'] = float(np.max(run.voltage_v)) if run.voltage_v.size else 0.0
    row.update(fault=fault, fault_time_s=float(fault_time_s), fault_reason=fault_reason, breakdown=breakdown)
    row['levels_out_of_reach'] = unreachable
    row['stable'] = (fault == '' and summary['settled_steps'] == summary['steps']
                     and summary['stability'] not in ('growing', 'sustained'))
    row['sim_wall_s'] = time.perf_counter() - start
    return row, run


# ---------------------------------------------------------------------- metrics
def profile_steps(profile: Staircase) -> list[Step]:
    """The steps of ``profile`` (``levels_n[1:]``) as :class:`deap_analysis.steps.Step`, times known."""
    starts = profile.step_times_s
    return [Step(index=i, t_start_s=t0, t_end_s=t0 + profile.dwell_s, from_n=profile.levels_n[i],
                 to_n=profile.levels_n[i + 1]) for i, t0 in enumerate(starts)]


def profile_metrics(run: ClosedLoopRun, profile: Staircase) -> list[StepMetrics | None]:
    """The reference metrics of each step of ``profile`` on the run's raw load-cell force; None for a
    step the run did not finish (it stopped at breakdown)."""
    t_s, force_n = run.time_s, run.raw_force_n
    end_s = float(t_s[-1]) if t_s.size >= 2 else -math.inf
    out: list[StepMetrics | None] = []
    steps = profile_steps(profile)
    for i, step in enumerate(steps):
        if end_s < step.t_end_s - FINISHED_TOLERANCE_S:
            out.append(None)
            continue
        out.append(step_metrics(t_s, force_n, step, previous_start_s=steps[i - 1].t_start_s if i else None))
    return out


def summarise(metrics: Sequence[StepMetrics | None]) -> dict[str, Any]:
    """The metric columns of a row from the steps' metrics (:data:`ROW_COLUMNS` for the rules)."""
    done = [m for m in metrics if m is not None]
    settled = [m for m in done if m.settled]
    all_settled = len(settled) == len(metrics) and bool(metrics)
    settling = [m.settling_time_s for m in settled]
    growth = [m.ring_growth_per_s for m in done if math.isfinite(m.ring_growth_per_s)]
    verdicts = [m.stability for m in done]
    return {
        'steps': len(metrics),
        'settled_steps': len(settled),
        'overshoot_pct_max': _max([m.overshoot_pct for m in done]),
        'overshoot_pct_mean': _mean([m.overshoot_pct for m in done]),
        'settling_time_s_max': float(max(settling)) if all_settled else math.inf,
        'settling_time_s_mean': float(np.mean(settling)) if all_settled else math.inf,
        'steady_state_error_n_max': _max([abs(m.steady_state_error_n) for m in done]),
        'oscillation_amplitude_n_max': _max([m.oscillation_amplitude_n for m in done]),
        'ring_growth_per_s_max': float(max(growth)) if growth else math.nan,
        'stability': min(verdicts, key=STABILITY_ORDER.index) if verdicts else 'undecided',
    }


def _max(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(max(finite)) if finite else math.nan


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


# ---------------------------------------------------------------------- faults
def driver_fault(run: ClosedLoopRun, safety_settings: HvSafetySettings | None = None) -> tuple[str, float, str]:
    """(code, time [s], reason) of the first fault the HV driver would have latched over ``run``;
    ``('', nan, '')`` without one (module docstring)."""
    t_s, force_n = run.time_s.tolist(), run.raw_force_n.tolist()
    breakdown_s = run.breakdown_time_s
    if t_s:
        safety = HvSafety(safety_settings, now_s=t_s[0])
        safety.force_sample(force_n[0], t_s[0])
        safety.arm(t_s[0])
        feed = safety.force_sample
        for t, f in zip(t_s[1:], force_n[1:]):
            fault = feed(f, t)
            if fault is not None:
                return fault.code.name, fault.time_s, fault.reason
    if math.isfinite(breakdown_s):
        peak_v = float(np.max(run.voltage_v)) if run.voltage_v.size else math.nan
        return (FaultCode.BREAKDOWN.name, float(breakdown_s),
                f'the film broke down at {breakdown_s:.3f} s (high voltage up to {peak_v:.0f} V): the driver '
                'latches it from the force step or the collapse of the monitored HV')
    return '', math.nan, ''


__all__ = ['CaseError', 'INPUT_COLUMNS', 'ROW_COLUMNS', 'STABILITY_ORDER', 'driver_fault', 'profile_metrics',
           'profile_steps', 'row_columns', 'run_case', 'run_cases', 'summarise']
