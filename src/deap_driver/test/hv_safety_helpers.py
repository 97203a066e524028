"""Helpers of the HV safety core's tests (``test_driver_hv_safety_*.py``): an armed core, and
feeding it commands and forces on a fixed time step."""

from deap_driver.hv_safety import HvSafety, HvSafetySettings

# Defaults used below, by hand: slew 10 V/s (set explicitly), command timeout 0.5 s, sensor
# timeout 0.2 s, breakdown 0.5 N within 0.01 s, Eq. 12 with C10 = 1071,
# C11 = 210 V and a 7 kV limit -> V_sig limit (7000 - 210) / 1071.
LIMIT_V = (7000.0 - 210.0) / 1071.0


def armed_core(settings=None, t=0.0, force_n=1.0):
    core = HvSafety(settings or HvSafetySettings(slew_rate_v_per_s=10.0, v_kv_max_v=7000.0), now_s=t)
    core.force_sample(force_n, t)
    ok, reason = core.arm(t)
    assert ok, reason
    return core


def drive(core, t0, t1, dt, v_sig_v, force_n=1.0):
    """Feed a command and a force every dt from t0 (exclusive) to t1; return last output."""
    n = round((t1 - t0) / dt)
    out = core.output_v
    for k in range(1, n + 1):
        t = t0 + k * dt
        core.force_sample(force_n, t)
        core.command(v_sig_v, t)
        out = core.update(t)
    return out


def hold(core, t0, t1, dt, force_n=1.0):
    """Feed a force and run the update every dt from t0 (exclusive) to t1, no command."""
    n = round((t1 - t0) / dt)
    out = core.output_v
    for k in range(1, n + 1):
        t = t0 + k * dt
        core.force_sample(force_n, t)
        out = core.update(t)
    return out
