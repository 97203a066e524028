"""Every simulated breakdown latches BREAKDOWN within 10 ms, on the force's signature alone.

The safety core (deap_driver.hv_safety) drives the simulated plant (deap_sim.plant.Plant,
the clamp and load-cell mode and the load cell's noise included) at 1 kHz: its output is
the plant's V_sig, the plant's sensed force (with the sensor's noise) its force sample.
A voltage ramp goes through the film's breakdown near 7.5 kV at several rates; the core
must latch before the breakdown never, and after it within 10 ms -- from the force alone
(no current nor HV monitor fed), and with every monitor signal fed as the sim backend does.
"""

from __future__ import annotations

import random

import pytest

from deap_driver.hv_safety import FaultCode, HvSafety, HvSafetySettings
from deap_model import DEFAULT_PARAMETERS
from deap_sim.plant import Plant

P = DEFAULT_PARAMETERS
NOISE_N = P.load_cell_noise_rms_v / P.load_cell_sensitivity_v_per_n
DT_S = 0.001


def _ramp_through_breakdown(rate_v_per_s: float, seed: int, monitors: bool):
    """(plant breakdown time, fault, fault time), the core driving the plant at 1 kHz."""
    plant = Plant(P, seed=seed)
    rng = random.Random(seed)
    core = HvSafety(HvSafetySettings(v_kv_max_v=10000.0), now_s=0.0)
    core.force_sample(plant.state.load_cell_force_n, 0.0)
    assert core.arm(0.0)[0]
    broke_s = None
    t = 0.0
    while t < 30.0:
        t = round(t + DT_S, 9)
        core.command(min(9.5, rate_v_per_s * t), t)
        out = core.update(t)
        plant.step(out, core.amplifier_enabled)
        if plant.breakdown and broke_s is None:
            broke_s = t
        fault = core.force_sample(plant.state.load_cell_force_n + rng.gauss(0.0, NOISE_N), t)
        if monitors and fault is None:
            fault = core.monitor(t, current_a=1.0e-3 if plant.state.over_current else 0.0,
                                 hv_v=plant.state.voltage_v)
        if core.fault is not None:
            return broke_s, core.fault, t
    raise AssertionError(f'no fault within 30 s (breakdown at {broke_s})')


@pytest.mark.parametrize('rate_v_per_s', [0.3, 1.0, 5.0, 20.0])
@pytest.mark.parametrize('seed', [0, 1])
def test_the_force_alone_latches_every_breakdown_within_10_ms(rate_v_per_s, seed):
    broke_s, fault, fault_s = _ramp_through_breakdown(rate_v_per_s, seed, monitors=False)
    assert broke_s is not None, f'latched {fault.code.name} before the breakdown: {fault.reason}'
    assert fault.code is FaultCode.BREAKDOWN, fault.reason
    assert fault_s - broke_s <= 0.010, (fault_s - broke_s, fault.reason)
    print(f'{rate_v_per_s:g} V/s, seed {seed}: BREAKDOWN {(fault_s - broke_s) * 1e3:.0f} ms after '
          f'the plant broke down ({fault.reason})')


@pytest.mark.parametrize('rate_v_per_s', [1.0, 20.0])
def test_with_the_monitors_the_first_sign_latches_at_once(rate_v_per_s):
    broke_s, fault, fault_s = _ramp_through_breakdown(rate_v_per_s, 0, monitors=True)
    assert broke_s is not None, f'latched {fault.code.name} before the breakdown: {fault.reason}'
    assert fault.code in (FaultCode.BREAKDOWN, FaultCode.OVER_CURRENT)
    assert fault_s - broke_s <= 0.002
