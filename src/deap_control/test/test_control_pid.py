"""The standard PID law (deap_control.laws.pid), against hand-computed numbers."""

from __future__ import annotations

import math

import pytest

from deap_control.laws import (
    ControlOutput,
    NonlinearController,
    NonlinearSettings,
    OutputLimits,
    PidController,
    PidGains,
)

H = 1e-3  # 1 kHz


def run(law: PidController, setpoint_n: float, forces_n: list[float], t0_s: float = 0.0,
        dt_s: float = H) -> list[ControlOutput]:
    return [law.update(setpoint_n, f, t0_s + k * dt_s) for k, f in enumerate(forces_n)]


def test_proportional_only_and_reverse_acting_sign():
    law = PidController(PidGains(kp=2.0), OutputLimits(min_v=-10.0, max_v=10.0))
    out = law.update(4.0, 4.25, 0.0)
    # error = measured - setpoint = +0.25 N: too much force -> raise the voltage
    assert out.error_n == pytest.approx(0.25)
    assert out.p_term_v == pytest.approx(0.5)
    assert out.command_v == pytest.approx(0.5)
    out = law.update(4.0, 3.75, H)
    assert out.error_n == pytest.approx(-0.25)
    assert out.command_v == pytest.approx(-0.5)
    assert out.controller_type == 'pid'
    assert out.gain_factor == 1.0
    assert math.isnan(out.raw_gain_factor) and math.isnan(out.thickness_estimate_m)


def test_full_pid_matches_hand_computation():
    kp, ti, td, tf = 2.0, 0.5, 0.01, 0.001
    law = PidController(PidGains(kp=kp, ti_s=ti, td_s=td, derivative_filter_s=tf))
    outs = run(law, 4.0, [4.10, 4.11, 4.12])
    # step 0: no derivative (no previous sample), no integration (no period)
    assert (outs[0].p_term_v, outs[0].i_term_v, outs[0].d_term_v) == pytest.approx((0.2, 0.0, 0.0))
    assert outs[0].command_v == pytest.approx(0.2)
    # step 1: filtered rate = (tf*0 + 0.01)/(tf + h) = 5 N/s; D = kp*td*5 = 0.1
    #         I = kp*h/ti*0.11 = 0.00044; P = 0.22
    assert outs[1].d_term_v == pytest.approx(0.1)
    assert outs[1].i_term_v == pytest.approx(0.00044)
    assert outs[1].command_v == pytest.approx(0.22 + 0.00044 + 0.1)
    # step 2: rate = (0.001*5 + 0.01)/0.002 = 7.5 N/s; D = 0.15
    #         I = 0.00044 + 0.004*0.12 = 0.00092; P = 0.24
    assert outs[2].d_term_v == pytest.approx(0.15)
    assert outs[2].i_term_v == pytest.approx(0.00092)
    assert outs[2].command_v == pytest.approx(0.39092)
    assert not any(o.saturated for o in outs)


def test_integral_uses_the_stamp_period():
    law = PidController(PidGains(kp=1.0, ti_s=0.1))
    law.update(1.0, 2.0, 10.0)           # e = 1, I = 0
    out = law.update(1.0, 2.0, 10.004)   # h = 4 ms: I = 1*0.004/0.1*1 = 0.04
    assert out.i_term_v == pytest.approx(0.04)
    out = law.update(1.0, 2.0, 10.005)   # h = 1 ms: I = 0.04 + 0.01
    assert out.i_term_v == pytest.approx(0.05)


def test_no_derivative_kick_on_setpoint_step_and_first_step():
    law = PidController(PidGains(kp=1.0, td_s=0.5), OutputLimits(min_v=-100.0, max_v=100.0))
    first = law.update(4.0, 1.0, 0.0)   # a large first error: no derivative yet
    assert first.d_term_v == 0.0
    assert first.command_v == pytest.approx(-3.0)
    out = law.update(2.0, 1.0, H)      # set point jumps by 2 N, measurement constant
    assert out.d_term_v == 0.0
    assert out.command_v == pytest.approx(-1.0)


@pytest.mark.parametrize('tf_s', [0.0, 0.004])
def test_derivative_filter_on_a_ramp(tf_s: float):
    kp, td, slope = 1.5, 0.2, 3.0     # measurement ramps at 3 N/s
    law = PidController(PidGains(kp=kp, td_s=td, derivative_filter_s=tf_s),
                        OutputLimits(min_v=-100.0, max_v=100.0))
    outs = run(law, 0.0, [slope * H * k for k in range(30)])
    # backward Euler: r_k = a r_{k-1} + (1-a) slope with a = tf/(tf+h) -> r_k = slope (1 - a^k)
    a = tf_s / (tf_s + H)
    for k in (1, 2, 5, 29):
        assert outs[k].d_term_v == pytest.approx(kp * td * slope * (1.0 - a ** k))
    if tf_s > 0.0:
        assert outs[1].d_term_v == pytest.approx(kp * td * slope * 0.2)  # a = 0.8
    else:
        assert outs[1].d_term_v == pytest.approx(kp * td * slope)


def test_back_calculation_anti_windup():
    kp, ti = 1.0, 0.1                       # Tt = ti = 0.1 s (td = 0)
    law = PidController(PidGains(kp=kp, ti_s=ti), OutputLimits(min_v=0.0, max_v=10.0))
    assert law.gains.effective_tracking_time_s == pytest.approx(0.1)
    outs = run(law, 0.0, [20.0] * 3000)     # e = 20 N: P alone asks for 20 V
    assert all(o.saturated and o.command_v == 10.0 for o in outs)
    # fixed point of I <- (I + b)(1 - a) + a (10 - P), b = kp h/ti e = 0.2, a = h/Tt = 0.01
    # I* = b (1 - a)/a + 10 - P = 19.8 + 10 - 20 = 9.8
    assert outs[-1].i_term_v == pytest.approx(9.8, abs=1e-6)
    # the error reverses: the output leaves the limit at once (no wound-up integral)
    out = law.update(0.0, -1.0, 3000 * H)
    assert not out.saturated
    assert out.command_v == pytest.approx(-1.0 + 9.8 - 0.01)


def test_saturation_at_zero_volts_unwinds_too():
    law = PidController(PidGains(kp=1.0, ti_s=0.05, tracking_time_s=0.02))
    outs = run(law, 5.0, [1.0] * 2000)      # far too little force: wants < 0 V
    assert outs[-1].command_v == 0.0 and outs[-1].saturated
    # I* = b(1-a)/a + 0 - P with b = h/0.05*(-4) = -0.08, a = h/0.02 = 0.05, P = -4
    assert outs[-1].i_term_v == pytest.approx(-0.08 * 0.95 / 0.05 + 4.0, abs=1e-6)


def test_rate_limit():
    law = PidController(PidGains(kp=10.0), OutputLimits(max_rate_v_per_s=100.0))
    outs = run(law, 0.0, [0.0] + [0.5] * 7)  # then P asks 5 V; 100 V/s allows 0.1 V per ms
    assert outs[0].command_v == 0.0
    for k in range(1, 8):
        assert outs[k].command_v == pytest.approx(0.1 * k)
        assert outs[k].saturated


def test_output_clamped_to_range_without_integral():
    law = PidController(PidGains(kp=100.0), OutputLimits(min_v=0.0, max_v=10.0))
    assert law.update(0.0, 1.0, 0.0).command_v == 10.0
    assert law.update(0.0, -1.0, H).command_v == 0.0


def test_duplicate_and_backward_stamps_hold_the_output():
    law = PidController(PidGains(kp=1.0, ti_s=0.1))
    law.update(0.0, 1.0, 1.0)
    held = law.update(0.0, 1.0, 1.001)
    assert law.update(0.0, 5.0, 1.001) is held      # duplicate stamp
    assert law.update(0.0, 5.0, 0.5) is held        # stamp going back
    # nothing was integrated by the refused samples
    out = law.update(0.0, 1.0, 1.002)
    assert out.i_term_v == pytest.approx(2 * 1.0 * 0.001 / 0.1)


def test_long_gap_resynchronises_bumplessly():
    law = PidController(PidGains(kp=2.0, ti_s=0.1, td_s=0.01), OutputLimits(max_dt_s=0.05))
    outs = run(law, 1.0, [2.0, 2.1, 2.2])
    last = outs[-1].command_v
    assert 0.0 < last < 10.0
    out = law.update(1.0, 3.0, 1.0)   # ~1 s without samples, and a different force
    assert out.command_v == pytest.approx(last)      # continues from the last command
    assert out.d_term_v == 0.0                        # no derivative across the gap
    assert out.p_term_v == pytest.approx(4.0)
    assert out.i_term_v == pytest.approx(last - 4.0)  # integral re-initialised
    nxt = law.update(1.0, 3.0, 1.001)                 # then a normal step
    assert nxt.command_v == pytest.approx(last + 2.0 * 0.001 / 0.1 * 2.0)


def test_bumpless_gain_change():
    law = PidController(PidGains(kp=1.0, ti_s=0.2))
    outs = run(law, 1.0, [1.5] * 50)
    last = outs[-1].command_v
    law.set_gains(PidGains(kp=3.0, ti_s=0.05))
    out = law.update(1.0, 1.5, 50 * H)
    # only the new integral increment, no jump of (3 - 1) * 0.5 = 1 V
    assert out.command_v == pytest.approx(last + 3.0 * H / 0.05 * 0.5)
    assert out.p_term_v == pytest.approx(1.5)


def test_reset_forgets_state_and_reset_with_command_is_bumpless():
    law = PidController(PidGains(kp=1.0, ti_s=0.1))
    run(law, 0.0, [2.0] * 20)
    law.reset()
    assert law.last_output is None
    out = law.update(0.0, 2.0, 5.0)
    assert out.i_term_v == 0.0 and out.command_v == pytest.approx(2.0)
    law.reset(command_v=7.25)
    out = law.update(0.0, 2.0, 6.0)
    assert out.command_v == pytest.approx(7.25)
    assert out.i_term_v == pytest.approx(5.25)
    law.reset(command_v=12.0)        # clamped to the range
    assert law.update(0.0, 2.0, 7.0).command_v == 10.0


def test_switch_pid_to_nonlinear_and_back_is_bumpless():
    gains = PidGains(kp=1.0, ti_s=0.1)
    pid = PidController(gains)
    outs = run(pid, 3.0, [3.4] * 30)
    nonlinear = NonlinearController(gains, NonlinearSettings(mechanical_force_n=5.0,
                                                             calibration_force_n=4.0), 2.0e-5)
    nonlinear.reset(command_v=outs[-1].command_v)
    out = nonlinear.update(3.0, 3.4, 30 * H)
    assert out.command_v == pytest.approx(outs[-1].command_v)
    out = nonlinear.update(3.0, 3.4, 31 * H)
    pid.reset(command_v=out.command_v)
    assert pid.update(3.0, 3.4, 32 * H).command_v == pytest.approx(out.command_v)


@pytest.mark.parametrize('name', ['kp', 'ti_s', 'td_s', 'derivative_filter_s', 'tracking_time_s'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -1.0])
def test_gain_validation_names_the_argument(name: str, bad: float):
    kwargs = {'kp': 1.0, name: bad}
    with pytest.raises(ValueError, match=name):
        PidGains(**kwargs)


def test_limit_validation():
    with pytest.raises(ValueError, match='min_v'):
        OutputLimits(min_v=5.0, max_v=1.0)
    with pytest.raises(ValueError, match='max_v'):
        OutputLimits(max_v=math.nan)
    with pytest.raises(ValueError, match='max_rate_v_per_s'):
        OutputLimits(max_rate_v_per_s=-1.0)
    with pytest.raises(ValueError, match='max_dt_s'):
        OutputLimits(max_dt_s=0.0)
    with pytest.raises(ValueError, match='gains'):
        PidController({'kp': 1.0})  # type: ignore[arg-type]


@pytest.mark.parametrize('args, name', [
    ((math.nan, 1.0, 0.0), 'setpoint_n'),
    ((1.0, math.inf, 0.0), 'measured_force_n'),
    ((1.0, 1.0, math.nan), 'stamp_s'),
])
def test_non_finite_inputs_are_refused_without_changing_state(args, name):
    law = PidController(PidGains(kp=1.0, ti_s=0.1))
    first = law.update(0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match=name):
        law.update(*args)
    assert law.last_output is first
