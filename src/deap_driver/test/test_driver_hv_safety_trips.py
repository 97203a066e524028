"""Tests of the HV amplifier safety core (deap_driver.hv_safety), no sleeping:
breakdown, oscillation, over-current, HV collapse and the board's faults.
"""

import math
import random
import re

import pytest
from hv_safety_helpers import armed_core, drive

from deap_driver.hv_safety import HV_COLLAPSE_OUTPUT_SETTLE_S, FaultCode, HvSafety, HvSafetySettings


def test_breakdown_force_step_latches_within_the_window():
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=2.0)
    assert core.output_v == pytest.approx(3.0)
    fault, t = None, 0.5
    while fault is None and t < 0.52:                  # the force steps by 1.3 N and stays
        t = round(t + 0.001, 9)
        fault = core.force_sample(3.3, t)
    assert fault.code is FaultCode.BREAKDOWN and 'stepped by' in fault.reason
    assert t <= 0.5 + 0.005                            # within breakdown_window_s (5 ms)
    assert core.output_v == 0.0 and core.zero_time_s == t


def test_short_spike_is_not_a_breakdown():
    # one sample 0.6 N off (a spread the detector of the spread called a breakdown)
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=2.0)
    assert core.force_sample(2.6, 0.501) is None
    for k in range(2, 60):
        assert core.force_sample(2.0, 0.5 + 0.001 * k) is None
    assert core.fault is None


def test_fastest_slew_limited_force_change_is_not_a_breakdown():
    # 10 N/s: about the fastest the film's force changes at the default 20 V/s slew
    # (dF/dV below 0.5 N/kV, 21 kV/s): the two windows' means differ by 0.15 N.
    core = armed_core(force_n=0.0)
    for k in range(1, 301):
        t = 0.001 * k
        core.command(1.0, t)
        assert core.force_sample(0.01 * k, t) is None
        core.update(t)
    assert core.fault is None


def ring(core, t0, t1, amplitude_n, frequency_hz=40.0, mean_n=3.0, v_sig_v=3.0, dt=0.001,
         noise_n=0.0, seed=0):
    """Feed a ring of the force with commands and updates every dt; return the first fault."""
    rng = random.Random(seed)
    for k in range(1, round((t1 - t0) / dt) + 1):
        t = t0 + k * dt
        force = mean_n + amplitude_n * math.sin(2 * math.pi * frequency_hz * t)
        fault = core.force_sample(force + rng.gauss(0.0, noise_n), t)
        core.command(v_sig_v, t)
        core.update(t)
        if fault is not None:
            return fault, t
    return None, t1


def test_a_ring_is_not_a_breakdown_but_an_oscillation_that_ramps_down():
    # 0.4 N amplitude at 40 Hz: a 10 ms spread of 0.8 N, no step of the mean
    core = armed_core(force_n=3.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=3.0)
    fault, t = ring(core, 0.5, 5.0, 0.4)
    assert fault.code is FaultCode.OSCILLATION
    assert re.search(r'0\.(3[6-9]|4[0-4])\d N amplitude at (39|40|41)\.\d Hz', fault.reason), fault.reason
    assert 1.0 <= t - 0.5 <= 1.6                         # persistence 1 s (+ the RMS's rise)
    assert core.output_v >= 3.0 - 0.02 and core.amplifier_enabled   # ramps (one update), no step
    outputs, start = [], core.output_v
    while core.output_v > 0.0:
        t = round(t + 0.001, 9)
        core.force_sample(3.0, t)
        outputs.append(core.update(t))
    assert all(a - b <= core.settings.slew_rate_v_per_s * 0.001 + 1e-12
               for a, b in zip([start] + outputs, outputs))
    assert core.zero_time_s == t and not core.amplifier_enabled
    assert core.fault.code is FaultCode.OSCILLATION


def test_breakdown_during_the_oscillation_ramp_steps_to_zero():
    core = armed_core(force_n=3.0)
    drive(core, 0.0, 0.5, 0.001, 3.0, force_n=3.0)
    fault, t = ring(core, 0.5, 5.0, 0.4)
    assert fault.code is FaultCode.OSCILLATION and core.output_v > 0.0
    fault = None
    while fault is None:
        t = round(t + 0.001, 9)
        fault = core.force_sample(4.5, t)
    assert fault.code is FaultCode.BREAKDOWN and core.fault is fault
    assert core.output_v == 0.0 and not core.amplifier_enabled


def test_noise_and_set_point_steps_are_no_oscillation():
    # the load cell's noise (0.015 N RMS) and a 0.3 N step of the force every 2.5 s
    core = armed_core(force_n=4.0)
    rng = random.Random(3)
    for k in range(1, 20001):
        t = 0.001 * k
        level = 4.0 - 0.3 * (k // 2500)
        assert core.force_sample(level + rng.gauss(0.0, 0.015), t) is None
        core.command(3.0, t)
        core.update(t)
    assert core.fault is None


def test_small_ring_holds():
    core = armed_core(force_n=3.0)
    fault, _t = ring(core, 0.0, 10.0, 0.1, noise_n=0.015)    # 0.071 N RMS, below 0.1 N
    assert fault is None


def test_force_jump_while_disarmed_at_zero_is_ignored():
    core = HvSafety(now_s=0.0)
    core.force_sample(0.0, 0.0)
    assert core.force_sample(5.0, 0.001) is None
    assert core.fault is None


def test_force_jump_during_disarm_ramp_is_a_breakdown():
    core = armed_core(force_n=2.0)
    drive(core, 0.0, 0.5, 0.01, 3.0, force_n=2.0)
    core.disarm(0.5)
    assert core.force_sample(3.0, 0.505).code is FaultCode.BREAKDOWN


def test_nonfinite_force_neither_feeds_nor_refreshes():
    core = armed_core()
    assert core.force_sample(math.nan, 0.1) is None
    assert not core.sensor_fresh(0.21)         # the 0.0 s sample is the last one


@pytest.mark.parametrize('kwargs', [{'over_current': True}, {'current_a': 3.0e-4}])
def test_over_current_latches(kwargs):
    core = armed_core()
    drive(core, 0.0, 0.2, 0.01, 1.0)
    fault = core.monitor(0.2, **kwargs)
    assert fault.code is FaultCode.OVER_CURRENT
    assert core.output_v == 0.0


@pytest.mark.parametrize('current_a', [math.nan, math.inf, -math.inf, -3.0e-4, -2.0e-6])
def test_a_current_that_is_not_one_is_a_monitor_fault(current_a):
    core = HvSafety(now_s=0.0)                        # armed or not
    fault = core.monitor(0.0, current_a=current_a)
    assert fault.code is FaultCode.MONITOR_INVALID and 'current monitor' in fault.reason
    ok, reason = core.arm(0.0)
    assert not ok and 'MONITOR_INVALID' in reason


def test_current_below_limit_is_fine():
    core = armed_core()
    assert core.monitor(0.0, current_a=1.0e-4) is None
    assert core.monitor(0.0, current_a=-0.5e-6) is None     # a monitor's offset
    assert core.fault is None


def test_hv_collapse_with_the_output_held_is_a_breakdown():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 5.0)
    assert core.monitor(0.50, hv_v=5500.0) is None
    assert core.monitor(0.51, hv_v=5480.0) is None
    fault = core.monitor(0.52, hv_v=300.0)
    assert fault.code is FaultCode.BREAKDOWN and 'collapsed' in fault.reason
    assert core.output_v == 0.0


def test_hv_falling_with_the_output_is_no_collapse():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 5.0)
    core.monitor(0.5, hv_v=5500.0)
    core.disarm(0.5)
    t, hv = 0.5, 5500.0
    while core.output_v > 0.0:
        t = round(t + 0.01, 9)
        core.force_sample(1.0, t)
        core.update(t)
        hv = core.output_kv_v
        assert core.monitor(t, hv_v=hv) is None
    assert core.fault is None


def test_hv_collapse_below_the_watched_level_is_ignored():
    core = armed_core()
    drive(core, 0.0, 0.5, 0.001, 0.7)
    assert core.monitor(0.50, hv_v=900.0) is None
    assert core.monitor(0.51, hv_v=100.0) is None


def test_board_faults_map_to_codes():
    a = armed_core()
    assert a.board_fault('OC', '900 uA', 0.0).code is FaultCode.OVER_CURRENT
    b = armed_core()
    fault = b.board_fault('WD', 'no V', 0.0)
    assert fault.code is FaultCode.BACKEND and 'WD' in fault.reason


def test_first_cause_stays_latched():
    core = armed_core()
    core.command(math.nan, 0.1)
    assert core.monitor(0.2, over_current=True) is None
    assert core.fault.code is FaultCode.INVALID_COMMAND and core.fault_time_s == 0.1


def test_raise_fault_from_node_and_none_code_refused():
    core = armed_core()
    assert core.raise_fault(FaultCode.BACKEND, 'port lost', 0.0).code is FaultCode.BACKEND
    with pytest.raises(ValueError):
        core.raise_fault(FaultCode.NONE, 'x', 0.0)


def test_fault_codes_are_stable_integers():
    assert [c.value for c in FaultCode] == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert FaultCode.DRIVER_STALL == 8
    assert FaultCode.OSCILLATION == 9 and FaultCode.MONITOR_INVALID == 10


def test_late_monitor_readings_after_the_outputs_own_fall_are_no_collapse():
    """A starved plant: the load cell was silent for 0.16 s, the controller commanded 0 and
    the output ramped to 0 at the slew limit while the plant sent no monitor reading; the
    readings that came after lagged the output -- 1215 V (what the amplifier was given
    during the ramp), then 216 V 61 ms later (its 210 V offset at 0 V) -- with the output 0
    at both. The amplifier was following the driver's own fall: no BREAKDOWN."""
    s = HvSafetySettings()                       # the defaults: 20 V/s
    core = HvSafety(s, now_s=0.0)
    core.force_sample(3.5, 0.0)
    assert core.arm(0.0)[0]
    t, v_hold = 0.0, 2.43                        # ~2810 V through Eq. 12
    while t < 1.0:                               # ramp up and hold, monitors every 10 ms
        t = round(t + 0.005, 9)
        core.command(v_hold, t)
        core.force_sample(3.5, t)
        core.update(t)
        if round(t * 1000) % 10 == 0:
            assert core.monitor(t, hv_v=s.v_kv_of(core.output_v)) is None
    while core.output_v > 0.0 or t < 1.3:        # the controller commands 0; no monitor reading
        t = round(t + 0.005, 9)
        core.command(0.0, t)
        core.force_sample(3.5, t)
        core.update(t)
    assert core.output_v == 0.0
    assert core.monitor(t, hv_v=1215.0) is None  # late: the first reading after a gap, not compared
    t = round(t + 0.061, 9)
    core.force_sample(3.5, t)
    core.update(t)
    assert core.monitor(t, hv_v=216.0) is None, core.fault.reason
    assert core.fault is None


def test_hv_collapse_after_the_output_settled_again_is_a_breakdown():
    """The output fell and rose again: once HV_COLLAPSE_OUTPUT_SETTLE_S has passed, an HV
    collapse with the output held latches BREAKDOWN again."""
    core = armed_core()
    t = 0.0
    for target, until in ((5.0, 0.6), (1.0, 1.1), (5.0, 1.6)):   # 10 V/s: each reached
        drive(core, t, until, 0.001, target)
        t = until
    assert core.output_v == pytest.approx(5.0)
    t = 1.6 + HV_COLLAPSE_OUTPUT_SETTLE_S
    drive(core, 1.6, t, 0.001, 5.0)
    assert core.monitor(t, hv_v=5500.0) is None
    assert core.monitor(t + 0.01, hv_v=5480.0) is None
    fault = core.monitor(t + 0.02, hv_v=300.0)
    assert fault is not None and fault.code is FaultCode.BREAKDOWN
