"""Offline closed-loop simulation of the bench: plant + load cell + law, no ROS.

One tick of the loop at the sample rate (1 kHz by default) is what the ROS
graph does once per load-cell sample (docs/architecture.md, "The signal chain"):

1. the plant (:class:`deap_sim.plant.Plant`: amplifier of Eq. 12 with its lag
   and slew, the film, the clamp mode between the film and the load cell,
   the load cell of Eq. 14 with noise) advances one sample period with V_sig
   held (zero-order hold);
2. the load-cell driver inverts Eq. 14, F = V_f / C_2, and publishes the raw
   force;
3. the controller smooths it with its first-order low-pass
   (:class:`~.laws.filters.FirstOrderLowPass`, ``lowpass_cutoff_hz``; the
   ``force_controller`` parameter ``measurement_lowpass_hz``) and the law
   computes the next command from (set point, filtered force, stamp);
4. the command reaches the HV driver ``delay_samples`` sample periods later
   (transport through the graph), on top of the one-period hold of step 1;
   the driver clamps it to ``driver_v_sig_limit_v`` (its V_sig limit from
   ``v_kv_max_v``, when given) and moves V_sig towards it by at most
   ``driver_slew_v_per_s`` per second (its ``slew_rate_v_per_s``).

The node's gating on the driver's ``/hv_amplifier/status`` is modelled too:
until ``live_from_s`` the amplifier is not live (its output 0) and the law is
held (it does not run); it starts at ``live_from_s`` from the applied output,
0. :func:`driver_limits` gives the law the limits the node sets from the
driver's status (its clamp and slew), with which the law's anti-windup tracks
what the driver applies.

It is used to tune the default gains (:func:`tune_gains`) and, on
:data:`PAPER_STAIRCASE`, by the tests. The step metrics here are
deliberately minimal (for tuning and tests only); the project's analysis
module in ``deap_bench`` is the reference for reported results. Metrics use
the plant's ground truth, the film's force, by default: the force the law
receives is the load cell's (through the clamp mode), noisy and low-passed.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from deap_common.checks import require_finite, require_positive
from deap_control.laws.base import ControlLaw
from deap_control.laws.filters import FirstOrderLowPass
from deap_control.laws.pid import PidGains
from deap_control.loop_elements import LoopElements
from deap_control.loop_elements import driver_limits as driver_limits  # re-exported: tests import it here
from deap_model import DEFAULT_PARAMETERS, Parameters
from deap_sim.plant import Plant, PlantState


@dataclass(frozen=True)
class Staircase:
    """A set-point profile of constant levels, like the paper's Figs. 8–9.

    ``levels_n[0]`` is held for ``lead_in_s`` (the plant starts at 0 V),
    each further level for ``dwell_s``.
    """

    levels_n: tuple[float, ...]
    dwell_s: float
    lead_in_s: float

    def __post_init__(self) -> None:
        if len(self.levels_n) < 1:
            raise ValueError('levels_n must hold at least one level')
        object.__setattr__(self, 'levels_n',
                           tuple(require_finite('levels_n', f) for f in self.levels_n))
        require_positive('dwell_s', self.dwell_s)
        require_positive('lead_in_s', self.lead_in_s)

    @property
    def step_times_s(self) -> tuple[float, ...]:
        """Times at which ``levels_n[1:]`` start [s]."""
        return tuple(self.lead_in_s + i * self.dwell_s for i in range(len(self.levels_n) - 1))

    @property
    def duration_s(self) -> float:
        """Length of the whole profile [s]."""
        return self.lead_in_s + (len(self.levels_n) - 1) * self.dwell_s

    def setpoint_n(self, time_s: float) -> float:
        """The set point at ``time_s`` [N]."""
        if time_s < self.lead_in_s:
            return self.levels_n[0]
        i = 1 + int((time_s - self.lead_in_s) // self.dwell_s)
        return self.levels_n[min(i, len(self.levels_n) - 1)]


PAPER_STAIRCASE = Staircase(levels_n=(4.3, 4.0, 3.7, 3.4, 3.1, 2.8, 2.5), dwell_s=2.5, lead_in_s=2.0)
"""Equal 0.3 N steps down from 4.3 N to 2.5 N, like the paper's Figs. 8–9, 2.5 s
per level (long enough to tell a decaying from a sustained oscillation); the
default gains in ``config/force_controller.yaml`` are judged on it."""


@dataclass(frozen=True)
class ClosedLoopRun:
    """Time series of one simulated run (one row per sample).

    Attributes:
        time_s: sample stamps [s].
        setpoint_n: set point [N].
        measured_force_n: force the law received (noisy, filtered) [N].
        force_n: the film's force (plant ground truth) [N].
        load_cell_force_n: the force the load cell senses, the film's force
            through the clamp mode, before noise [N].
        command_v: V_sig the law computed [V].
        v_sig_v: V_sig at the amplifier input, after the delay and the HV
            driver's slew limit [V].
        voltage_v: high voltage across the film [V].
        gain_factor: the law's applied gain factor [-].
        saturated: the law's command was limited.
        breakdown_time_s: when the film broke down; NaN if it did not. The
            run stops at breakdown.
        raw_force_n: the force the load-cell driver publishes (V_f / C_2: noisy,
            unfiltered; what ``/load_cell/wrench`` carries) [N]; empty when not kept.
        i_term_v: the law's integral term (``ControlOutput.i_term_v``) [V];
            empty for a run built without it.
    """

    time_s: NDArray[np.float64]
    setpoint_n: NDArray[np.float64]
    measured_force_n: NDArray[np.float64]
    force_n: NDArray[np.float64]
    load_cell_force_n: NDArray[np.float64]
    command_v: NDArray[np.float64]
    v_sig_v: NDArray[np.float64]
    voltage_v: NDArray[np.float64]
    gain_factor: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    breakdown_time_s: float
    raw_force_n: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    i_term_v: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


def simulate(law: ControlLaw, profile: Staircase, *, params: Parameters = DEFAULT_PARAMETERS,
             elements: LoopElements | None = None, seed: int | None = 0,
             live_from_s: float = 0.0) -> ClosedLoopRun:
    """Run ``law`` against the simulated bench over ``profile``.

    The plant starts relaxed at 0 V with the amplifier enabled and the HV
    driver's V_sig at 0; the law is reset with a bumpless start from 0 V. The driver's calibration is the
    ideal tared cell of the default parameters (F = V_f / C_2, no offset).
    The run stops at dielectric breakdown (``breakdown_time_s``).

    Until ``live_from_s`` the amplifier is not live: the driver's output is 0,
    the law does not run and the command is 0 (the controller node's hold);
    the law then starts from the applied output, 0. Rows before it have
    ``gain_factor`` NaN and ``i_term_v`` 0.
    """
    elements = LoopElements() if elements is None else elements
    h = elements.sample_period_s
    n = int(round(profile.duration_s / h))
    plant = Plant(params, seed=seed, dt_s=h)
    c2 = params.load_cell_sensitivity_v_per_n
    lowpass = FirstOrderLowPass(elements.lowpass_cutoff_hz)
    max_slew_step_v = elements.driver_slew_v_per_s * h if elements.driver_slew_v_per_s > 0.0 else math.inf
    clamp_v = elements.driver_v_sig_limit_v if elements.driver_v_sig_limit_v > 0.0 else math.inf
    live_from_s = require_finite('live_from_s', live_from_s)
    started = True   # the law was reset above, from 0 V
    law.reset(command_v=0.0)
    pending = deque([0.0] * elements.delay_samples)

    rows = _RunRows()
    applied_v = 0.0
    breakdown_time_s = math.nan
    setpoint_of = profile.setpoint_n
    for k in range(1, n + 1):
        pending.append(rows.command_v[-1] if rows.command_v else 0.0)
        t = k * h
        live = t > live_from_s + 1e-12
        delivered_v = pending.popleft()
        target_v = min(delivered_v, clamp_v) if live else 0.0
        applied_v = min(max(target_v, applied_v - max_slew_step_v), applied_v + max_slew_step_v)
        bridge_v = plant.step(applied_v, True)
        state = plant.state
        if state.breakdown:
            breakdown_time_s = t
            break
        raw = bridge_v / c2
        filtered = lowpass.update(raw, t)
        setpoint = setpoint_of(t)
        if not live:   # held: the law does not run, the command is 0
            started = False
            rows.add(t, setpoint, filtered, state, 0.0, applied_v, math.nan, False, raw, 0.0)
            continue
        if not started:
            law.reset(command_v=applied_v)   # bumpless start from what the driver applies
            started = True
        out = law.update(setpoint, filtered, t)
        rows.add(t, setpoint, filtered, state, out.command_v, applied_v, out.gain_factor, out.saturated, raw,
                 getattr(out, 'i_term_v', math.nan))
    return rows.run(breakdown_time_s)


class _RunRows:
    """The rows of a :class:`ClosedLoopRun` while it is simulated, one per sample."""

    def __init__(self) -> None:
        self.time_s: list[float] = []
        self.setpoint_n: list[float] = []
        self.measured_force_n: list[float] = []
        self.force_n: list[float] = []
        self.load_cell_force_n: list[float] = []
        self.command_v: list[float] = []
        self.v_sig_v: list[float] = []
        self.voltage_v: list[float] = []
        self.gain_factor: list[float] = []
        self.saturated: list[bool] = []
        self.raw_force_n: list[float] = []
        self.i_term_v: list[float] = []

    def add(self, t: float, setpoint: float, filtered: float, state: PlantState, command_v: float,
            applied_v: float, gain_factor: float, saturated: bool, raw: float, i_term_v: float) -> None:
        """One sample: the plant's ``state`` after the step, the law's output (or the hold's)."""
        self.time_s.append(t)
        self.setpoint_n.append(setpoint)
        self.measured_force_n.append(filtered)
        self.force_n.append(state.force_n)
        self.load_cell_force_n.append(state.load_cell_force_n)
        self.command_v.append(command_v)
        self.v_sig_v.append(applied_v)
        self.voltage_v.append(state.voltage_v)
        self.gain_factor.append(gain_factor)
        self.saturated.append(saturated)
        self.raw_force_n.append(raw)
        self.i_term_v.append(i_term_v)

    def run(self, breakdown_time_s: float) -> ClosedLoopRun:
        """The run of these rows."""
        return ClosedLoopRun(
            time_s=np.array(self.time_s), setpoint_n=np.array(self.setpoint_n),
            measured_force_n=np.array(self.measured_force_n), force_n=np.array(self.force_n),
            load_cell_force_n=np.array(self.load_cell_force_n), command_v=np.array(self.command_v),
            v_sig_v=np.array(self.v_sig_v), voltage_v=np.array(self.voltage_v),
            gain_factor=np.array(self.gain_factor), saturated=np.array(self.saturated, dtype=bool),
            breakdown_time_s=breakdown_time_s, raw_force_n=np.array(self.raw_force_n),
            i_term_v=np.array(self.i_term_v))


# ---------------------------------------------------------------------- step metrics
@dataclass(frozen=True)
class StepMetrics:
    """Minimal step-response figures of one staircase step (tuning and tests only).

    Attributes:
        setpoint_n: the step's target [N].
        step_n: target minus the previous level [N].
        overshoot_pct: largest excursion past the target, in % of |step_n|.
        settling_time_s: time after the step until the force stays within
            ``band`` of the target; inf if it is outside at the end of the
            dwell. A sustained oscillation that happens to pass through the
            band at the end reads as settled late: see ``oscillation_n``.
        oscillation_n: half the peak-to-peak of the force over the second
            half of the dwell (the residual oscillation amplitude) [N]. Above
            the settling band it is an oscillation that the dwell did not damp
            out.
        oscillation_growth: half peak-to-peak over the last quarter of the
            dwell divided by that over the second quarter [-]: < 1 the
            oscillation decays, about 1 it is sustained (a limit cycle), > 1 it
            grows; NaN when the second quarter is flat.
        completed: the whole dwell was simulated (no breakdown).
    """

    setpoint_n: float
    step_n: float
    overshoot_pct: float
    settling_time_s: float
    oscillation_n: float
    oscillation_growth: float
    completed: bool


def step_metrics(run: ClosedLoopRun, profile: Staircase, *, band_fraction: float = 0.01,
                 use_measured: bool = False) -> list[StepMetrics]:
    """Metrics of each step ``profile.levels_n[1:]`` of ``run``, on the true force.

    The settling band is ``band_fraction`` × |step| around the target.
    With ``use_measured`` the metrics use the force the law received instead.
    """
    y_all = run.measured_force_n if use_measured else run.force_n
    t_all = run.time_s
    results = []
    for i, t0 in enumerate(profile.step_times_s):
        initial, target = profile.levels_n[i], profile.levels_n[i + 1]
        t1 = t0 + profile.dwell_s
        step = target - initial
        mask = (t_all > t0) & (t_all <= t1 + 1e-9)
        t, y = t_all[mask], y_all[mask]
        completed = bool(t.size and t[-1] >= t1 - 1e-9)
        if not t.size:
            results.append(StepMetrics(target, step, math.nan, math.inf, math.nan, math.nan, False))
            continue
        direction = math.copysign(1.0, step)
        overshoot = max(0.0, float(np.max(direction * (y - target)))) / abs(step) * 100.0
        outside = np.abs(y - target) > band_fraction * abs(step)
        if not completed or outside[-1]:
            settling = math.inf
        elif not outside.any():
            settling = float(t[0] - t0)
        else:
            settling = float(t[np.flatnonzero(outside)[-1] + 1] - t0)
        into = (t - t0) / profile.dwell_s
        oscillation = _half_peak_to_peak(y[into > 0.5])
        early, late = _half_peak_to_peak(y[(into > 0.25) & (into <= 0.5)]), _half_peak_to_peak(y[into > 0.75])
        growth = late / early if completed and early > 0.0 else math.nan
        results.append(StepMetrics(target, step, overshoot, settling, oscillation, growth, completed))
    return results


def _half_peak_to_peak(y: NDArray[np.float64]) -> float:
    return 0.5 * float(np.ptp(y)) if y.size else math.nan


# ---------------------------------------------------------------------- tuning
TUNING_GRID: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] = (
    (0.3, 1.0, 3.0, 10.0), (0.003, 0.01, 0.03, 0.1), (0.001, 0.003, 0.01, 0.03))
"""Start grid of :func:`tune_gains`: kp [V/N], ti_s [s], td_s [s]."""


def law_factory(name: str, values: Mapping[str, Any] | None = None, *,
                film: Parameters = DEFAULT_PARAMETERS, registry: Any = None
                ) -> Callable[[PidGains], ControlLaw]:
    """Build law ``name`` of the entry-point group with given PID gains, for :func:`tune_gains`.

    Any law whose parameters include the PID gains (``kp``, ``ti_s``,
    ``td_s``, ``derivative_filter_s``, ``tracking_time_s``) can be tuned: the
    factory builds it through the law interface from ``values`` (default: the
    controller's declared defaults) with those five replaced.

    Raises:
        ValueError: the law is unknown, cannot be loaded, or has no PID gains.
    """
    from deap_control import settings
    from deap_control.laws.pid import GAIN_NAMES
    registry = settings.LAWS if registry is None else registry
    law = registry.law(name)
    own = {spec.name for spec in law.param_specs()}
    if not set(GAIN_NAMES) <= own:
        raise ValueError(f'law {name!r} has no PID gains ({", ".join(GAIN_NAMES)}) to tune')
    base = {spec.name: spec.default for spec in settings.controller_params(registry)} \
        if values is None else dict(values)
    base['controller_type'] = name
    context = settings.law_context(base, film)

    def make(gains: PidGains) -> ControlLaw:
        tuned = {**base, **{f'{name}.{g}': getattr(gains, g) for g in GAIN_NAMES}}
        return registry.build(name, tuned, context)

    return make


def tune_gains(make_law: Callable[[PidGains], ControlLaw] | str, *,
               levels_n: Sequence[float] = (4.3, 4.0, 4.3), dwell_s: float = 1.0, lead_in_s: float = 2.0,
               overshoot_target_pct: float = 0.5, derivative_n: float = 10.0,
               grid: tuple[Sequence[float], Sequence[float], Sequence[float]] = TUNING_GRID,
               restarts: int = 4, max_iterations: int = 300, simplex_step: float = 0.3,
               params: Parameters | None = None, elements: LoopElements | None = None
               ) -> tuple[PidGains, float]:
    """Tune (kp, ti_s, td_s) for a fast step with little overshoot (the paper's Sec. 4).

    The procedure behind ``config/force_controller.yaml``: simulate the steps
    ``levels_n`` (by default down and back up at 4.0 N, the calibration
    force), score a gain set by the mean 1 % settling time of those steps
    plus 0.2 s per % of overshoot above ``overshoot_target_pct``, evaluate
    every point of ``grid``, then run Nelder–Mead in log-gains from the
    ``restarts`` best points, each from a first simplex of ±``simplex_step``
    in every log-gain. The derivative filter is ``td_s/derivative_n``.
    The load cell is noise-free unless ``params`` says otherwise.

    Args:
        make_law: builds the law to tune from a gain set, or the name of a law
            of the entry-point group (:func:`law_factory` with its defaults).

    Returns:
        The best gains and their score [s].
    """
    params = DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0) if params is None else params
    if isinstance(make_law, str):
        make_law = law_factory(make_law)
    profile = Staircase(tuple(levels_n), dwell_s=dwell_s, lead_in_s=lead_in_s)

    def gains_of(log_gains: NDArray[np.float64]) -> PidGains:
        kp, ti_s, td_s = np.exp(log_gains)
        return PidGains(kp=float(kp), ti_s=float(ti_s), td_s=float(td_s),
                        derivative_filter_s=float(td_s) / derivative_n)

    def score(log_gains: NDArray[np.float64]) -> float:
        if np.any(log_gains > 7.0):       # gains above e^7 ~ 1100: outside any sensible range
            return 10.0 * dwell_s
        run = simulate(make_law(gains_of(log_gains)), profile, params=params, elements=elements)
        total = 0.0
        metrics = step_metrics(run, profile)
        for m in metrics:
            settling = m.settling_time_s if math.isfinite(m.settling_time_s) else 2.0 * dwell_s
            total += settling + 0.2 * max(0.0, m.overshoot_pct - overshoot_target_pct)
        return total / len(metrics)

    starts = sorted(((score(np.log(point)), np.log(point)) for point in itertools.product(*grid)),
                    key=lambda start: start[0])
    best = None
    for _, log_gains in starts[:restarts]:
        # the first simplex spans ±simplex_step in each log-gain (scipy's default,
        # 5 % of each coordinate, collapses for a gain of 1: log 1 = 0)
        simplex = np.vstack([log_gains, log_gains + simplex_step * np.eye(len(log_gains))])
        result = minimize(score, log_gains, method='Nelder-Mead',
                          options={'xatol': 0.01, 'fatol': 1e-4, 'maxiter': max_iterations,
                                   'initial_simplex': simplex})
        if best is None or result.fun < best.fun:
            best = result
    assert best is not None
    return gains_of(best.x), float(best.fun)
