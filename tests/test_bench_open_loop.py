"""Open loop through the real graph (plant, load_cell, hv_amplifier as processes).

A V_sig ramp on /hv_amplifier/command gives a force on /load_cell/wrench that
follows deap_model's static curve at the monitored voltage, within the
noise and the viscoelastic creep the model adds, until the film breaks down
near 7.5 kV (the paper's Sec. 5.2 and Fig. 7).
"""

import time

import numpy as np
from std_msgs.msg import Float64

from deap_model import DEFAULT_PARAMETERS, breakdown_voltage_v, static_force_n
from deap_testing.benchgraph import start_sim_bench

C10, C11 = DEFAULT_PARAMETERS.amplifier_gain_c10, DEFAULT_PARAMETERS.amplifier_offset_c11_v


def test_voltage_ramp_follows_model_until_breakdown(ros_graph):
    bench = start_sim_bench(ros_graph, hv_params={'v_kv_max_v': 10000.0,
                                                  'slew_rate_v_per_s': 20.0})
    pub = bench.command_publisher()
    ramp_s, v_end = 12.0, (8000.0 - C11) / C10   # ramp past breakdown, ~0.6 V/s
    start = time.monotonic()
    while (elapsed := time.monotonic() - start) < ramp_s:
        pub.publish(Float64(data=v_end * elapsed / ramp_s))
        last = bench.actuator.last()
        if last is not None and last.breakdown:
            break
        time.sleep(0.01)  # the command rate of the ramp, not a synchronisation
    states = bench.actuator.wait_for(lambda m: any(s.breakdown for s in m), 5.0, 'breakdown')

    # breakdown near the model's 7.5 kV, seen in the ground truth
    first = next(i for i, s in enumerate(states) if s.breakdown)
    v_before = max(s.voltage_v for s in states[:first])
    assert abs(v_before - breakdown_voltage_v()) < 150.0, v_before
    assert 7300.0 < v_before < 7700.0

    # the HV driver saw it (force jump or over-current), latched, and zeroed the output
    bench.wait_output(lambda v: v == 0.0, 1.0, '0 after breakdown')
    bench.diagnostics.wait_for(lambda _m: bench.hv_fault() in ('BREAKDOWN', 'OVER_CURRENT'),
                               5.0, 'a latched breakdown fault')

    # the measured force against the static model at the applied voltage, both
    # placed on the ROS clock by their stamps (the plant's ground truth carries
    # the applied voltage at 100 Hz; the load cell stamps each sample)
    intact = [s for s in states[:first]]
    t_v = np.array([stamp_s(s.header) for s in intact])
    v_v = np.array([s.voltage_v for s in intact])
    wrenches = bench.wrench.snapshot()[0]
    t_f = np.array([stamp_s(w.header) for w in wrenches])
    f_n = np.array([w.wrench.force.y for w in wrenches])
    inside = (t_f > t_v[0]) & (t_f < t_v[-1])
    v_at_f = np.interp(t_f[inside], t_v, v_v)
    f_meas = f_n[inside]
    keep = (v_at_f > 500.0) & (v_at_f < 7200.0)
    v_at_f, f_meas = v_at_f[keep], f_meas[keep]
    assert len(f_meas) > 3000  # several seconds of 1 kHz samples
    model = np.array([static_force_n(v) for v in v_at_f])
    p = DEFAULT_PARAMETERS
    noise_n = 4 * p.load_cell_noise_rms_v / p.load_cell_sensitivity_v_per_n
    # the model's creep lowers the force by up to this fraction of F_es
    creep_n = p.electrostatic_creep_fraction * (static_force_n(0.0) - model)
    # 10 ms between voltage samples at ~650 V/s, as a force
    # |dF/dV| of Eq. 13 (F_es ~ V^2): 2 F_es / V
    slope = 2.0 * (static_force_n(0.0) - model) / v_at_f
    interp_n = slope * 650.0 * 0.01
    error = f_meas - model
    bound = noise_n + creep_n + interp_n
    # all but a few samples (a process descheduled on 2 shared cores skews
    # the two stamps by tens of ms) lie within the bound, and none far out
    inside_share = float(np.mean(np.abs(error) <= bound))
    assert inside_share > 0.95, inside_share
    assert float(np.max(np.abs(error) - bound)) < 0.05
    # mean error within a few mN of the creep-free curve, as §5.2's 10.5 mN MSE
    assert abs(float(np.mean(error + creep_n / 2))) < 0.03
    # and the force really fell with the voltage, as in Fig. 7
    assert f_meas[v_at_f < 1500.0].min() - f_meas[v_at_f > 6800.0].max() > 1.0


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9
