"""Load-cell stamps through the real graph: when the plant took each sample, not when it arrived.

The plant stamps each bridge sample (deap_msgs/WireSample) with the end of the
physics step it is the output of; the load cell publishes the force of each
with that time, through a stall of its own process too (SIGSTOP): the backlog
it then takes in at once keeps the plant's spacing, so that a stall cannot
look like a force jump to the HV driver's breakdown detector.

The plant's own stamps are 1 ms steps apart, or several when a late tick ran
catch-up steps, but not always whole steps: a tick that comes before its
step is due (two timer callbacks within one step, after a late one) moves
the plant's phase back to it (deap_sim.stepping), and its stamp is then a
fraction of a step after the one before. So the spacing is judged against
the plant's stamps of the same samples, not against whole steps.
"""

import signal
import time

import numpy as np

from deap_common import rosutil, wires
from deap_driver.load_cell_logic import PAPER_C2_V_PER_N
from deap_msgs.msg import WireSample
from deap_testing.benchgraph import start_sim_bench

STEP_NS = 1_000_000      # the plant's step at its default 1 kHz
#: a stamp is moved through two pairs of clock readings (sim backend, load cell node), each
#: good to tens of microseconds (deap_common.clocks): far less than a step
MATCH_NS = 250_000


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_wrench_stamps_are_the_plant_sample_times_through_a_stall(ros_graph):
    bridge = ros_graph.probe.subscribe(WireSample, wires.LOAD_CELL_BRIDGE, rosutil.SENSOR_PUB_QOS)
    bench = start_sim_bench(ros_graph, auto_activate=False, composed=False)
    bridge.wait_count(100, timeout=30.0)                          # the probe hears the wire too
    start = len(bench.wrench)
    bench.wrench.wait_count(start + 1000, timeout=30.0)          # a second of streaming
    # the load cell's process stalls for 0.3 s: the samples queued meanwhile come at once
    bench.load_cell.signal(signal.SIGSTOP)
    time.sleep(0.3)  # the stall itself, not a synchronisation
    resumed = time.monotonic()
    bench.load_cell.signal(signal.SIGCONT)
    bench.wrench.wait_for(lambda m: bench.wrench.times[-1] > resumed + 0.5, 30.0,
                          'the stream after the stall')
    wrenches, arrivals = bench.wrench.snapshot()
    wrenches, arrivals = wrenches[start:], np.array(arrivals[start:])
    stamps_ns = np.array([_ns(w.header.stamp) for w in wrenches])

    # each force is stamped with the plant's stamp of its bridge sample, found by value: by
    # the values of two samples in a row (24-bit samples with noise repeat now and then, two
    # in a row hardly ever, and those that do are left out; the force is value / C2, with no
    # offset or filter)
    wire = bridge.snapshot()[0]
    wire_ns, seen = {}, set()
    for a, b in zip(wire, wire[1:]):
        key = (a.value_v / PAPER_C2_V_PER_N, b.value_v / PAPER_C2_V_PER_N)
        if key in seen:
            wire_ns.pop(key, None)  # a pair that repeats (rarely, at a constant force) says nothing
        else:
            seen.add(key)
            wire_ns[key] = _ns(a.stamp)
    forces_n = [w.wrench.force.y for w in wrenches]
    # the plant's stamp of each wrench's bridge sample (None where not matched), wrench by wrench
    plant_ns = [wire_ns.get(p) for p in zip(forces_n, forces_n[1:])] + [None]
    offsets_ns = np.abs(np.array([t - w for t, w in zip(stamps_ns, plant_ns) if w is not None]))
    print(f'{len(wrenches)} wrenches, {len(offsets_ns)} matched to the bridge samples the probe '
          f'heard; stamp - wire stamp: median {np.median(offsets_ns) / 1e3:.1f} us, '
          f'max {offsets_ns.max() / 1e3:.1f} us')
    assert len(offsets_ns) > 0.6 * len(wrenches)   # (the probe, a busy reader, misses some)
    assert np.median(offsets_ns) < 10_000
    assert np.all(offsets_ns < MATCH_NS), np.sort(offsets_ns)[-5:]

    # the stamps advance as the plant's stamps of the same samples do (module docstring),
    # whenever the samples arrived: within 2 % of a step, two wrenches in a row matched
    steps = np.diff(stamps_ns) / STEP_NS
    both = np.array([a is not None and b is not None for a, b in zip(plant_ns, plant_ns[1:])])
    plant_steps = np.array([(b - a) / STEP_NS if a is not None and b is not None else np.nan
                            for a, b in zip(plant_ns, plant_ns[1:])])
    follows = both & (np.abs(steps - plant_steps) < 0.02)
    whole = (np.abs(steps - np.round(steps)) < 0.02) & (steps > 0.5)
    plant_whole = (np.abs(plant_steps - np.round(plant_steps)) < 0.02) & (plant_steps > 0.5)
    print(f'stamp steps: {np.mean(np.abs(steps - 1.0) < 0.02) * 100:.1f} % one step, '
          f'{whole.mean() * 100:.1f} % whole steps (the plant\'s own: '
          f'{plant_whole[both].mean() * 100:.1f} %), max {steps.max():.0f}; '
          f'{follows[both].mean() * 100:.1f} % of {both.sum()} the plant\'s step')
    assert follows[both].mean() > 0.95
    # the backlog after the stall came faster than the plant made it, stamped as it was made
    burst = (arrivals > resumed) & (arrivals < resumed + 0.2)
    arrival_span_s = arrivals[burst][-1] - arrivals[burst][0]
    stamp_span_s = (stamps_ns[burst][-1] - stamps_ns[burst][0]) * 1e-9
    print(f'after the stall: {burst.sum()} wrenches arrived within {arrival_span_s * 1e3:.0f} ms, '
          f'stamped over {stamp_span_s * 1e3:.0f} ms')
    assert burst.sum() >= 50
    in_burst = burst[1:] & both
    assert in_burst.sum() >= 25 and follows[in_burst].mean() > 0.9
    assert stamp_span_s > arrival_span_s + 0.02
