"""Anti-windup against what the HV driver really applies (pure: the laws and the settings).

The controller node gives its law the driver's V_sig clamp and slew rate (from
/hv_amplifier/status, deap_control.settings.limits), so the law's back-calculation
tracks the applied output: the integral stays bounded whatever the error, and the
output leaves the clamp as soon as the error reverses.
"""

from __future__ import annotations

import pytest

from deap_control import settings
from deap_control.laws import NonlinearController, NonlinearSettings, OutputLimits, PidController, PidGains
from deap_control.loop_elements import LoopElements, driver_limits

H = 1e-3
CLAMP_V = (7450.0 - 210.0) / 1071.0          # the driver's default V_sig limit (Eq. 12)
SLEW_V_PER_S = 20.0                          # the driver's default slew rate
DRIVER = settings.AmplifierLimits(CLAMP_V, SLEW_V_PER_S)


def node_values(**changes) -> dict:
    values = {s.name: s.default for s in settings.CONTROLLER_PARAMS}
    values.update(changes)
    return values


# ---------------------------------------------------------------- the limits the node sets
def test_the_law_limits_are_the_drivers():
    limits = settings.limits(node_values(), DRIVER)
    assert (limits.min_v, limits.max_v, limits.max_rate_v_per_s) == (0.0, CLAMP_V, SLEW_V_PER_S)
    # without a status: the node's own (the amplifier's 0-10 V input, no rate limit)
    alone = settings.limits(node_values())
    assert (alone.max_v, alone.max_rate_v_per_s) == (10.0, 0.0)
    # the node's own limits still win where they are tighter
    tight = settings.limits(node_values(command_max_v=5.0, command_rate_limit_v_per_s=5.0), DRIVER)
    assert (tight.max_v, tight.max_rate_v_per_s) == (5.0, 5.0)
    assert settings.limits(node_values(command_rate_limit_v_per_s=50.0), DRIVER).max_rate_v_per_s == 20.0
    # the law context carries them; the offline loop's helper gives the same limits
    assert settings.law_context(node_values(), amplifier=DRIVER).limits == limits
    assert driver_limits(settings.limits(node_values()), LoopElements.with_driver_defaults()) == limits
    assert driver_limits(settings.limits(node_values()), LoopElements()).max_v == 10.0


# ---------------------------------------------------------------- the laws against the driver
def _run(law, setpoint_n, force_n, steps, t0=0.0):
    return [law.update(setpoint_n, force_n, t0 + k * H) for k in range(steps)]


def _pid_output(out) -> float:
    return out.p_term_v + out.i_term_v + out.d_term_v


def test_pid_follows_the_drivers_slew_and_clamp_without_winding_up():
    kp, ti = 2.2, 0.057                      # the pid defaults (no derivative: constant force)
    law = PidController(PidGains(kp=kp, ti_s=ti), settings.limits(node_values(), DRIVER))
    law.reset(command_v=0.0)                 # bumpless start from the applied 0 V
    outs = _run(law, 3.0, 4.6, 3000)         # 1.6 N of error: P alone asks 3.5 V, I more
    assert outs[0].command_v == 0.0
    steps = [b.command_v - a.command_v for a, b in zip(outs, outs[1:])]
    assert max(steps) <= SLEW_V_PER_S * H + 1e-12          # never faster than the driver
    assert max(o.command_v for o in outs) == pytest.approx(CLAMP_V)
    # on the ramp the law's output runs ahead of the applied command by a bounded amount:
    # the lead d obeys d <- d + b - r - a d (b = kp h/ti e, r = the slew step, a = h/Tt,
    # Tt = ti without derivative), so it settles at (b - r)(1 - a)/a, whatever the ramp's length
    e = 1.6
    b, a = kp * H / ti * e, H / ti
    lead = [_pid_output(o) - o.command_v for o in outs[1:330]]
    fixed_v = (b - SLEW_V_PER_S * H) * (1 - a) / a
    assert max(lead) <= fixed_v + 1e-9
    assert lead[-1] == pytest.approx(fixed_v, rel=0.01)
    # at the clamp: the integral's fixed point, I* = b(1-a)/a + u - P with u the clamp
    # -- not 3 s of integration
    assert outs[-1].i_term_v == pytest.approx(b * (1 - a) / a + CLAMP_V - kp * e, abs=1e-6)
    assert outs[-1].i_term_v < CLAMP_V      # (3 s of pure integration would be 185 V)
    # the error reverses: the output leaves the clamp at once, at the driver's slew
    after = _run(law, 3.0, 2.9, 5, t0=3.0)
    assert after[0].command_v == pytest.approx(CLAMP_V - SLEW_V_PER_S * H, abs=1e-9)
    assert after[-1].command_v == pytest.approx(CLAMP_V - 5 * SLEW_V_PER_S * H, abs=1e-9)


def test_pid_without_the_driver_limits_winds_up_against_the_amplifier_range():
    """A law whose limits are the amplifier's 0-10 V input, not the driver's: at the
    driver's clamp its integral runs on."""
    law = PidController(PidGains(kp=2.2, ti_s=0.057), OutputLimits())
    law.reset(command_v=0.0)
    outs = _run(law, 3.0, 4.6, 3000)
    assert outs[-1].command_v == 10.0                      # beyond the 6.76 V the driver applies


NL = NonlinearSettings(mechanical_force_n=4.598, calibration_force_n=4.0)
Z = 2.0e-5


def test_nonlinear_follows_the_drivers_slew_and_clamp_without_winding_up():
    gains = PidGains(kp=0.6, ti_s=0.012)
    law = NonlinearController(gains, NL, Z, settings.limits(node_values(), DRIVER))
    law.reset(command_v=0.0)
    outs = _run(law, 3.0, 4.598, 3000)        # at rest, asking 3.0 N: the film cannot follow here
    steps = [b.command_v - a.command_v for a, b in zip(outs, outs[1:])]
    assert max(steps) <= SLEW_V_PER_S * H + 1e-12
    assert max(o.command_v for o in outs) == pytest.approx(CLAMP_V)
    # the integral sits at its fixed point against the clamp (in PID-output units, through
    # Eq. 18 and the gain factor), bounded, not 3 s of integration (150 V of q)
    last = outs[-1]
    q_clamp = (CLAMP_V * NL.amplifier_gain_c10 + NL.amplifier_offset_c11_v) / (1000.0 * last.gain_factor)
    e = 4.598 - 3.0
    b, a = 0.6 * H / 0.012 * e, H / 0.012
    assert last.i_term_v == pytest.approx(b * (1 - a) / a + q_clamp - 0.6 * e, abs=1e-6)
    after = _run(law, 3.0, 2.9, 3, t0=3.0)   # the error reverses: off the clamp at once
    assert after[-1].command_v < CLAMP_V - 2 * SLEW_V_PER_S * H + 1e-9


def test_a_bumpless_start_from_the_applied_output():
    """What the node does when the amplifier becomes live: reset to the applied V_sig."""
    for law in (PidController(PidGains(kp=2.2, ti_s=0.057), settings.limits(node_values(), DRIVER)),
                NonlinearController(PidGains(kp=0.6, ti_s=0.012), NL, Z,
                                    settings.limits(node_values(), DRIVER))):
        law.reset(command_v=0.0)
        outs = _run(law, 3.0, 4.598, 3)
        assert outs[0].command_v == 0.0
        assert 0.0 < outs[2].command_v <= 2 * SLEW_V_PER_S * H + 1e-12
