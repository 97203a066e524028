"""The paper's Fig. 8 on the offline loop: the PID tuned at 4.0 N rings more and faster at lower set points.

Sec. 5.3 and the conclusion: the standard PID, satisfactory near 4000 mN, "presents an
oscillatory behavior with significant overshoot for smaller force set points", "the
smaller the desired forces, the larger the oscillations, both in amplitude and in
frequency"; the nonlinear law does not. The mechanism (``deap_sim.plant``, the
film's drive lag ``film_drive_tau_s``; ``deap_control.loop_model``): the loop gain
dF/dV (Eq. 13) rises 1.87x from 4.0 to 2.5 N, so the PID's slow closed-loop pole pair
loses damping and gains frequency as the set point falls.

Both laws run with their defaults on :data:`PAPER_STAIRCASE` with the load cell's noise,
for 0, 1 and 2 samples of loop delay (the composed ROS graph has about 0, the
processes 0-1, the offline default is 1), and the verdicts come from the analysis
module's metrics (``deap_analysis.metrics``: overshoot, oscillation = a clear
spectral peak and at least three crossings of the settling band) of the force the
load-cell driver publishes, as on a real bench.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_analysis.loop_report import staircase_metrics
from deap_analysis.metrics import StepMetrics
from deap_control import settings
from deap_control.laws.film_model import thickness_table
from deap_control.loop_model import pole_sweep
from deap_model import DEFAULT_PARAMETERS
from deap_sim.closed_loop import PAPER_STAIRCASE, ClosedLoopRun, LoopElements, simulate
from deap_testing.shipped_laws import pid_from_config

DELAYS = (0, 1, 2)
#: The PID's defaults do not show Fig. 8 (the acceptance below): with the drive lag off the PID's ring is
#: the 40 Hz clamp mode (unstable from about 3.5 N at 0 samples of delay, 3.4 N at 1), and with
#: film_drive_tau_s = 50 ms and the PID re-tuned at 4.0 N by tune_gains the clamp mode is damped
#: at every level but no step rings (the slow pair keeps zeta >= 0.53 down to 2.5 N). Adding the
#: spreading strip (electrode_spread_modulus_pa = 28 MPa, 7.72 mm electrodes: dF/dV 2.1x at 3.1 N,
#: 3.5x at 2.5 N) and the 50 ms drive lag, the PID kp 1.7, ti_s 0.07 s overshoots 1 % at 4.0 N and
#: 9, 20, 33, 51 % down to 2.8 N, at 3.0-3.2 Hz, and breaks the film down on the step to 2.5 N;
#: these tests then pass at 0, 1 and 2 samples of delay. But the response below 3.1 N is one
#: rebound (extremes -150, +26, -5 mN at 2.8 N), not a ring, and the 3.1 N step sits on the
#: three-crossing line, so the measured and the true force disagree there
#: (test_analysis_noise). Four loop structures searched since (docs/controllers.md, "Four loop
#: structures"; bench/fig8_routes.py): with lags only the ring is gone in two cycles and the measured
#: force gives the true force's verdict at 3.1 N in 3 of 12 noisy runs; a 60 ms dead time makes a ring
#: that noise cannot decide, but its frequency does not rise and the bench has no such delay.
#: These tests state the target; drop the mark when the defaults meet it.
NOT_YET = pytest.mark.xfail(strict=True, reason="the PID defaults do not show the paper's Fig. 8 (docs/controllers.md)")

HIGH = (4.0, 3.7, 3.4)          # satisfactory: no oscillation (4.3 N is the lead-in)
LOW = (3.1, 2.8)                # Fig. 8: oscillating, more and faster as the force falls


def _law(name: str):
    values = {s.name: s.default for s in settings.CONTROLLER_PARAMS}
    values['controller_type'] = name
    return settings.build_law(values, DEFAULT_PARAMETERS, thickness_table(DEFAULT_PARAMETERS))


@pytest.fixture(scope='module')
def runs() -> dict[tuple[str, int], ClosedLoopRun]:
    return {(law, d): simulate(_law(law), PAPER_STAIRCASE, elements=LoopElements(delay_samples=d), seed=0)
            for law in ('pid', 'nonlinear') for d in DELAYS}


def metrics(run: ClosedLoopRun) -> dict[float, StepMetrics]:
    """The analysis module's metrics of every step that ran to its end, by set point."""
    return staircase_metrics(run.time_s, run.raw_force_n, PAPER_STAIRCASE)


def tail_peak_to_peak_n(run: ClosedLoopRun, level_index: int) -> float:
    """Peak-to-peak of the sensed force (through the clamp mode) over the last 0.5 s of a level [N]."""
    t1 = PAPER_STAIRCASE.step_times_s[level_index - 1] + PAPER_STAIRCASE.dwell_s
    tail = (run.time_s > t1 - 0.5) & (run.time_s <= t1)
    return float(np.ptp(run.load_cell_force_n[tail]))


@pytest.mark.parametrize('delay', [pytest.param(0, marks=NOT_YET), pytest.param(1, marks=NOT_YET), 2])
def test_pid_is_satisfactory_at_high_force(runs, delay):
    run = runs['pid', delay]
    m = metrics(run)
    assert m[4.0].overshoot_pct < 5.0
    for f in HIGH:
        assert m[f].oscillation_amplitude_n == 0.0 and math.isnan(m[f].oscillation_frequency_hz), (f, m[f])
        assert m[f].settled, f
    # the 40 Hz clamp mode is not what moves: the sensed force is quiet at the end of each level
    for k, f in enumerate(PAPER_STAIRCASE.levels_n[:4]):
        if k:
            assert tail_peak_to_peak_n(run, k) < 0.01, f


@NOT_YET
@pytest.mark.parametrize('delay', (0, 1))
def test_pid_oscillates_more_and_faster_below_3_1_n(runs, delay):
    run = runs['pid', delay]
    m = metrics(run)
    amplitude = [m[f].oscillation_amplitude_n for f in LOW]
    frequency = [m[f].oscillation_frequency_hz for f in LOW]
    assert all(a > 0.01 for a in amplitude), amplitude          # visible: > 10 mN, > 3x the band
    assert all(b > a for a, b in zip(amplitude, amplitude[1:])), amplitude
    assert all(b > a for a, b in zip(frequency, frequency[1:])), frequency
    overshoot = [m[f].overshoot_pct for f in HIGH + LOW]
    assert all(b > a for a, b in zip(overshoot, overshoot[1:])), overshoot
    # the ring is the loop's slow pole pair (a few hertz), not the 40 Hz clamp mode
    assert all(1.0 < f < 10.0 for f in frequency), frequency
    # and the step to 2.5 N undershoots into breakdown: why the paper stops at 3100 mN
    last = PAPER_STAIRCASE.step_times_s[-1]
    assert last < run.breakdown_time_s < last + PAPER_STAIRCASE.dwell_s


@pytest.mark.parametrize('delay', DELAYS)
def test_nonlinear_law_is_well_damped_at_every_level(runs, delay):
    run = runs['nonlinear', delay]
    assert math.isnan(run.breakdown_time_s)
    m = metrics(run)
    assert sorted(m) == sorted(PAPER_STAIRCASE.levels_n[1:])
    for f, s in m.items():
        assert s.oscillation_amplitude_n == 0.0, (f, s)
        assert s.overshoot_pct < 5.0 and s.settled, (f, s)


@NOT_YET
@pytest.mark.parametrize('delay', DELAYS)
def test_the_model_loses_damping_and_gains_frequency_as_the_force_falls(delay):
    points = pole_sweep(pid_from_config().gains, PAPER_STAIRCASE.levels_n, DEFAULT_PARAMETERS,
                        LoopElements(delay_samples=delay))
    assert all(p.stable for p in points[:4])          # 4.3-3.4 N
    zeta = [p.slow_damping_ratio for p in points]
    freq = [p.slow_frequency_hz for p in points]
    assert all(b < a for a, b in zip(zeta, zeta[1:])), zeta
    assert all(b > a for a, b in zip(freq, freq[1:])), freq
    # the clamp mode is no less damped than on its own (zeta 0.02) at any level
    assert all(p.clamp_damping_ratio >= 0.02 for p in points), [p.clamp_damping_ratio for p in points]
