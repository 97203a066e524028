"""The offline closed loop with the HV driver's clamp and slew, and the node's hold.

deap_sim.closed_loop.simulate with LoopElements.with_driver_defaults() (the driver
clamps V_sig to 6.76 V, v_kv_max_v 7450 V, and slews at 20 V/s) and the law's limits as
the controller node sets them from /hv_amplifier/status (closed_loop.driver_limits). A
first step from rest (pre-tension 4.598 N, 0 V) for each law at the set point it is made
for: pid 4.0 N, nonlinear 3.0 N. Noise-free load cell (the figures are deterministic).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deap_control import settings
from deap_model import DEFAULT_PARAMETERS
from deap_sim.closed_loop import LoopElements, Staircase, driver_limits, simulate

NOISE_FREE = DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0)
CLAMP_KV_V = 7450.0
STEPS = {'pid': 4.0, 'nonlinear': 3.0}


def law_of(name: str, elements: LoopElements | None):
    values = {s.name: s.default for s in settings.CONTROLLER_PARAMS}
    values['controller_type'] = name
    law = settings.build_law(values)
    if elements is not None:   # the node's limits once it has the driver's status
        law.set_limits(driver_limits(law.limits, elements))
    return law


def first_step(name: str, *, delay_samples: int = 1, aware: bool = True, live_from_s: float = 0.0):
    elements = LoopElements.with_driver_defaults(delay_samples=delay_samples)
    target_n = STEPS[name]
    run = simulate(law_of(name, elements if aware else None),
                   Staircase((target_n,), dwell_s=1.0, lead_in_s=live_from_s + 3.0),
                   params=NOISE_FREE, elements=elements, live_from_s=live_from_s)
    live = run.time_s > live_from_s
    force = run.force_n[live]
    rest_n = float(force[0])
    overshoot = max(0.0, target_n - float(force.min())) / (rest_n - target_n)
    return run, live, overshoot, float(run.voltage_v.max())


@pytest.mark.parametrize('delay_samples', [1, 20])
@pytest.mark.parametrize('name', STEPS)
def test_first_step_from_rest_with_the_drivers_limits(name, delay_samples):
    run, _live, overshoot, peak_v = first_step(name, delay_samples=delay_samples)
    print(f'{name} from rest to {STEPS[name]} N, {delay_samples} sample(s) of delay: overshoot '
          f'{overshoot:.2%}, HV peak {peak_v:.0f} V')
    assert overshoot <= 0.05
    assert peak_v <= CLAMP_KV_V - 100.0
    assert run.force_n[-1] == pytest.approx(STEPS[name], abs=0.003)
    assert math.isnan(run.breakdown_time_s)


def test_without_the_drivers_limits_the_nonlinear_law_winds_up_to_the_clamp():
    """The law that knows only the 0-10 V input range: its integral runs on while the
    driver slews and clamps, the HV goes to the clamp and the force far past the set point."""
    run, _live, overshoot, peak_v = first_step('nonlinear', aware=False)
    assert overshoot > 0.25
    assert peak_v > CLAMP_KV_V - 10.0
    assert run.command_v.max() == 10.0


@pytest.mark.parametrize('name', STEPS)
def test_the_set_point_held_until_the_amplifier_is_live_is_no_worse(name):
    run, live, overshoot, peak_v = first_step(name, live_from_s=3.0)
    _, _, overshoot_rest, peak_rest_v = first_step(name)
    # held: nothing commanded, nothing integrated, the film at rest
    assert np.all(run.command_v[~live] == 0.0) and np.all(run.i_term_v[~live] == 0.0)
    assert np.all(run.v_sig_v[~live] == 0.0)
    # then bumpless from the applied 0 V, and the same step as from rest
    assert run.command_v[live][0] == 0.0
    assert overshoot <= max(overshoot_rest, 0.0) + 0.002
    assert peak_v <= peak_rest_v + 10.0


def test_the_driver_clamp_bounds_v_sig():
    elements = LoopElements(driver_v_sig_limit_v=2.0)
    run = simulate(law_of('pid', None), Staircase((3.0,), 1.0, 1.0), params=NOISE_FREE,
                   elements=elements)
    assert run.command_v.max() > 2.0 and run.v_sig_v.max() == pytest.approx(2.0)
    with pytest.raises(ValueError, match='driver_v_sig_limit_v'):
        LoopElements(driver_v_sig_limit_v=-1.0)
    with pytest.raises(ValueError, match='live_from_s'):
        simulate(law_of('pid', None), Staircase((3.0,), 1.0, 1.0), live_from_s=math.nan)
