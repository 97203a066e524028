"""/sim/actuator_state carries both forces: the film's (``force_n``, before the clamp mode) and
the one the load cell senses (``load_cell_force_n``), which rings at the clamp mode after a
fast change of the film's force and equals the film's at rest."""

import time

import numpy as np
import pytest
from std_msgs.msg import Float64

from deap_model import DEFAULT_PARAMETERS
from deap_testing.benchgraph import start_sim_bench


def test_actuator_state_publishes_the_load_cell_force_beside_the_films(ros_graph):
    # every tick published (up to 1 kHz), so the 40 Hz ring is sampled several times per period
    bench = start_sim_bench(ros_graph, plant_params={'state_decimation': 1},
                            hv_params={'v_kv_max_v': 10000.0, 'slew_rate_v_per_s': 100.0})
    # at rest the same force, within 0.1 mN: the film creeps slowly, the clamp follows. Rest is
    # 1 s after the bench is ready (armed): enabling the amplifier puts its offset C11 (210 V) on
    # the film even at V_sig = 0, and that force step rings the clamp by up to ~0.4 mN, decaying
    # by e in 0.2 s (40 Hz, zeta = 0.02)
    rest = bench.actuator.wait_count(len(bench.actuator) + 1000, timeout=20.0)[-100:]
    volts = [s.voltage_v for s in rest]
    assert max(volts) - min(volts) < 1e-3   # a steady voltage: nothing commanded yet
    assert max(abs(s.load_cell_force_n - s.force_n) for s in rest) < 1e-4
    pub = bench.command_publisher()
    t0_s = time.time()  # the plant stamps on the system clock
    start = time.monotonic()
    while time.monotonic() - start < 1.5:  # V_sig 0 → 5 V and held: the film's force drops fast
        pub.publish(Float64(data=5.0))
        time.sleep(0.02)  # the command rate (the HV driver wants one within 0.5 s), not a synchronisation
    assert bench.hv_fault() is None, bench.hv_fault_reason()
    # the 1.4 s from the step on, by their stamps (the probe receives the 1 kHz stream with some lag)
    def stamp_s(state):
        return state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec
    received = bench.actuator.wait_for(lambda m: m and stamp_s(m[-1]) > t0_s + 1.4, 20.0, '1.4 s of states')
    states = [s for s in received if t0_s <= stamp_s(s) <= t0_s + 1.4]
    film = np.array([s.force_n for s in states])
    sensed = np.array([s.load_cell_force_n for s in states])
    stamps = np.array([stamp_s(s) for s in states])
    assert len(states) > 200 and film[0] - film[-1] > 0.3  # the step moved the film's force down
    ring = sensed - film
    assert np.max(np.abs(ring)) > 5e-3  # the load cell rings about the film's force ...
    big = np.flatnonzero(np.abs(ring) > 0.2 * np.max(np.abs(ring)))
    first, last = int(big[0]), int(big[-1])
    crossings = np.count_nonzero(np.diff(np.signbit(ring[first:last + 1])))
    span_s = stamps[last] - stamps[first]
    assert span_s > 0.05
    # ... at the clamp mode's frequency (two sign changes per period)
    assert crossings / (2 * span_s) == pytest.approx(DEFAULT_PARAMETERS.clamp_mode_frequency_hz, rel=0.25)
