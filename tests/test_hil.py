"""Hardware-in-the-loop on the graph: ``ros2 run deap_bench hil``.

The firmware image in simavr closes the loop with the simulated film (the harness steps the
project's plant on the MCU's clock), and the hardware bench (``bench --hardware``) runs the
serial drivers (and the controller) on the board's ptys.

* A short staircase of the demo's, PID then nonlinear, steps as it does on the composed
  simulated bench in the same test: each step's overshoot within 1 percentage point and its
  settling time within 1.3x (``deap_bench.report_compare``'s rules), no fault; its first step,
  from rest, with no overshoot beyond 5 % of the step and the HV well below the driver's clamp.
  The host's bench runs on SCHED_FIFO 50 where that is permitted, as a lab PC runs it
  (:data:`HIL_HOST_PRIORITY`).
* The host killed: the board's own watchdog zeroes the output.
* A breakdown of the film: the output goes to 0 and the host latches, whether the board trips on
  its current first or the host's breakdown detector disables it first (the board's current
  trip alone is the surge's, below).
* A current surge (film intact) whose fault line the link corrupts: the board's state in its
  monitor lines still leaves the host faulted, and nothing re-enables the board.
* The amplifier's USB link pulled: the host faults with the reason, the board stops on its
  watchdog.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_analysis.metrics import step_metrics
from deap_analysis.steps import detect_steps
from deap_bench.report_compare import MAX_OVERSHOOT_PP, MAX_SETTLING_RATIO
from deap_common import rosutil, scheduling
from deap_driver.hv_safety import HvSafetySettings
from deap_msgs.msg import ActuatorState, AmplifierStatus, ControllerState
from deap_testing.benchgraph import CONTROLLER_TEST_DEFAULTS, HV_TEST_DEFAULTS, start_sim_bench
from deap_testing.firmware_build import build_firmware

MAX_OVERSHOOT = 0.05      # of the first step, from rest
#: The staircase's host bench (drivers and controller) on SCHED_FIFO at this priority, as a lab
#: PC runs its bench (docs/bench-by-hand.md), where permitted; else 0, the normal priority. The
#: HIL loop needs about one of the machine's two cores (docs/hil.md); at the normal priority,
#: beside a busy process, the controller went without CPU for tens of ms within a step (9-12 of
#: 20 samples answered per 20 ms) and its late answers pushed the settled force 3-4 mN, past the
#: 3 mN band, a step in four to six. The board and the film (simavr, ``hil``) stay at the normal
#: priority, paced against the wall clock (docs/hil.md, Pacing).
HIL_HOST_PRIORITY = scheduling.RECOMMENDED_PRIORITY if scheduling.fifo_permitted() else 0
MIN_CLAMP_MARGIN_V = 100.0


def _activate(probe, status) -> None:
    """Activate the HV driver. It refuses while the load cell is stale (no sample for 0.2 s
    of wall time), which simavr on a loaded machine can be: tried 5 times (``Observer.activate``)."""
    assert probe.activate('/hv_amplifier', attempts=5), 'activation refused 5 times (see the hil log)'
    status.wait_for(lambda m: m and m[-1].live, 10.0, 'the driver live')


def _start(ros_graph, tmp_path, *args: str, params: dict | None = None):
    """``hil`` with ``args``, the film's ground truth and the HV driver's status subscribed."""
    build_firmware()    # once per session; hil's own make then finds it up to date
    probe = ros_graph.probe
    truth = probe.subscribe(ActuatorState, '/sim/actuator_state', rosutil.RELIABLE_QOS)
    status = probe.subscribe(AmplifierStatus, '/hv_amplifier/status', rosutil.LATCHED_QOS)
    hil = ros_graph.run('deap_bench', 'hil', *args, '--link-dir', str(tmp_path / 'dev'),
                        params={**HV_TEST_DEFAULTS, **(params or {})})
    truth.wait_count(100, timeout=60.0)
    status.wait_for(lambda m: m and m[-1].lifecycle_state == 'inactive', 60.0, 'the driver configured')
    return hil, probe, truth, status


def _hold(probe, status, truth, v_sig_v: float, until, timeout_s: float, what: str) -> None:
    """Command ``v_sig_v`` on /hv_amplifier/command at 20 Hz until ``until()``."""
    pub = probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=30.0)
    deadline = time.monotonic() + timeout_s
    while not until():
        assert time.monotonic() < deadline, \
            f'timed out waiting for {what}; the driver: {status.last()}; the film: {truth.last()}'
        pub.publish(Float64(data=v_sig_v))
        time.sleep(0.05)    # the command rate, not a synchronisation


#: The staircase of the comparison: (law, level [N], hold [s]); the first level from rest.
STAIRCASE = (('pid', 4.3, 2.0), ('pid', 4.0, 1.5), ('pid', 3.7, 1.5),
             ('nonlinear', 4.0, 1.5), ('nonlinear', 3.7, 1.5))


def _run_staircase(probe, states, keep: Path) -> tuple[list, list]:
    """Run :data:`STAIRCASE` on the controller listening; return (the steps' metrics, the
    first step's controller states). The states' stamps, arrival times, forces, set points and
    commands are kept in ``keep`` (``.npz``), for a failure to be looked into."""
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    start = len(states)
    law = 'pid'
    for name, level_n, hold_s in STAIRCASE:
        if name != law:
            result, = probe.set_parameters('/force_controller', {'controller_type': name})
            assert result.successful, result.reason
            law = name
        setpoint.publish(Float64(data=level_n))
        states.wait_count(len(states) + int(hold_s * 1000), timeout=hold_s * 10 + 20)
    messages, arrivals = states.snapshot()
    run = messages[start:]
    t_s = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in run])
    force_n = np.array([m.measured_force_n for m in run])
    setpoint_n = np.array([m.setpoint_n for m in run])
    np.savez(keep, stamp_s=t_s, arrival_s=np.array(arrivals[start:]), force_n=force_n,
             setpoint_n=setpoint_n, command_v=np.array([m.command_v for m in run]))
    steps = detect_steps(t_s, setpoint_n)     # the first level, from rest, is not a step of the set point
    assert [round(s.to_n, 3) for s in steps] == [level for _, level, _ in STAIRCASE[1:]], steps
    assert not any(m.fault for m in run), next(m.fault_reason for m in run if m.fault)
    first = [m for m, t in zip(run, t_s) if m.setpoint_n == STAIRCASE[0][1] and t < steps[0].t_start_s]
    return [step_metrics(t_s, force_n, s) for s in steps], first


def test_the_staircase_through_the_firmware_steps_as_on_the_simulated_bench(ros_graph, tmp_path) -> None:
    probe = ros_graph.probe
    states = probe.subscribe(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
    sim = start_sim_bench(ros_graph, composed=True, controller_params=CONTROLLER_TEST_DEFAULTS)
    states.wait_count(100, timeout=60.0)
    sim_steps, _ = _run_staircase(probe, states, tmp_path / 'sim_states.npz')
    assert sim.plant.stop() == 0

    host = {'thread_priority': HIL_HOST_PRIORITY} if HIL_HOST_PRIORITY else {}
    hil, probe, truth, status = _start(ros_graph, tmp_path, '--controller',
                                       params={**CONTROLLER_TEST_DEFAULTS, **host})
    rest = truth.snapshot()[0][-20:]
    assert all(m.voltage_v < 300.0 for m in rest), 'the film is not at rest'
    rest_n = math.fsum(m.force_n for m in rest) / len(rest)
    _activate(probe, status)
    truth_from = len(truth)
    hil_steps, first = _run_staircase(probe, states, tmp_path / 'hil_states.npz')
    film = truth.snapshot()[0][truth_from:]
    lowest_n = min(m.measured_force_n for m in first)
    first_overshoot = max(0.0, STAIRCASE[0][1] - lowest_n) / (rest_n - STAIRCASE[0][1])
    peak_v = max(m.voltage_v for m in film)
    clamp_v = HvSafetySettings().v_kv_max_v
    print(f'hil: first step {rest_n:.3f} -> {STAIRCASE[0][1]} N from rest: overshoot {first_overshoot:.2%} of '
          f'the step; HV peak over the staircase {peak_v:.0f} V (clamp {clamp_v:.0f} V)')
    print('hil: step              overshoot sim / hil [%]   settling sim / hil [s]')
    for (law, _, _), s, h in zip(STAIRCASE[1:], sim_steps, hil_steps):
        print(f'hil: {law:9} {s.from_n:.1f} -> {s.to_n:.1f} N   {s.overshoot_pct:6.2f} / {h.overshoot_pct:6.2f}'
              f'           {s.settling_time_s:.3f} / {h.settling_time_s:.3f}')
    assert first_overshoot <= MAX_OVERSHOOT
    assert peak_v <= clamp_v - MIN_CLAMP_MARGIN_V
    assert not any(m.breakdown for m in film)
    for s, h in zip(sim_steps, hil_steps):
        assert s.settled and h.settled, (s, h)
        assert abs(h.overshoot_pct - s.overshoot_pct) <= MAX_OVERSHOOT_PP, (s, h)
        assert h.settling_time_s <= MAX_SETTLING_RATIO * s.settling_time_s, (s, h)
    assert status.last().live and status.last().fault_code == 0, status.last()
    assert hil.stop() == 0
    assert 'output ramped to 0 V' in hil.output(), hil.tail(30)


def test_the_board_s_watchdog_zeroes_the_output_when_the_host_is_killed(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path)
    _activate(probe, status)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    bench_pid = int(re.search(r'the bench runs as process (\d+)', hil.output()).group(1))
    os.kill(bench_pid, signal.SIGKILL)       # no ramp, no E 0 can reach the board now
    killed = time.monotonic()
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 10.0, 'the output at 0')
    off_s = time.monotonic() - killed
    hil.wait_output('the board faulted: WD', timeout=5.0)
    print(f'hil: host killed at 3 kV; the board sent F WD and the film was at 0 V after {off_s:.3f} s '
          'of wall time')
    assert off_s > 0.3        # the board's 500 ms, not the host, stopped it
    assert 'the bench was killed (SIGKILL)' in hil.output()
    assert hil.alive()        # the board runs on until Ctrl-C
    assert hil.stop() == 1


def test_a_breakdown_zeroes_the_output_and_latches_the_host(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path, params={'v_kv_max_v': 10000.0})
    _activate(probe, status)
    _hold(probe, status, truth, 7.2, lambda: any(m.breakdown for m in truth.snapshot()[0]), 20.0, 'the breakdown')
    broke = next(m for m in truth.snapshot()[0] if m.breakdown)
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v == 0.0, 5.0, 'the output at 0')
    # Two guards race: the board reads its current monitor every monitor period (10 ms) and
    # trips on the short (F OC); the host sees the force fall in the samples and sends E 0,
    # after which the disabled board no longer trips. Either is the board's output at 0.
    try:
        hil.wait_output('the board faulted: OC', timeout=1.0)
        first = 'the board tripped on its current (F OC)'
    except AssertionError:
        first = "the host's breakdown detector disabled the board first"
    print(f'hil: breakdown; {first}; the host latched {latched.fault_name}: {latched.fault_reason!r}; '
          f'the film broke at {broke.header.stamp.sec}.{broke.header.stamp.nanosec:09d}')
    assert latched.fault_name in (('OVER_CURRENT', 'BREAKDOWN', 'BACKEND') if first.startswith('the board')
                                  else ('BREAKDOWN',)), latched
    assert not status.last().live
    assert hil.stop() == 0


def test_a_corrupted_fault_line_still_leaves_the_host_faulted(ros_graph, tmp_path) -> None:
    # bit 1 of the F: the board's "F OC" line reaches the host as "D OC", which it rejects
    hil, probe, truth, status = _start(ros_graph, tmp_path, '--noisy-link', 'F:0:1')
    _activate(probe, status)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    reply = probe.call(Trigger, '/board/surge', Trigger.Request())
    assert reply.success, reply.message
    hil.wait_output('the amplifier link corrupted F 0 1', timeout=5.0)
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 5.0, 'the output at 0')
    print(f'hil: surge with its F line corrupted; the host latched {latched.fault_name}: {latched.fault_reason!r}')
    assert not any(m.breakdown for m in truth.snapshot()[0])
    assert latched.fault_name in ('OVER_CURRENT', 'BACKEND'), latched
    # the set point keeps coming: still 0 V, the board was not re-enabled
    until = time.monotonic() + 1.0
    _hold(probe, status, truth, 3.0, lambda: time.monotonic() > until, 5.0, 'a second of commands')
    assert truth.last().voltage_v < 300.0
    assert hil.stop() == 0


def test_the_amplifier_link_pulled_faults_the_host_and_the_board_stops(ros_graph, tmp_path) -> None:
    hil, probe, truth, status = _start(ros_graph, tmp_path)
    _activate(probe, status)
    _hold(probe, status, truth, 3.0, lambda: (m := truth.last()) is not None and m.voltage_v > 3000.0, 20.0, '3 kV')
    reply = probe.call(Trigger, '/board/unplug_amplifier', Trigger.Request())
    assert reply.success, reply.message
    pulled = time.monotonic()
    latched = status.wait_for(lambda m: m and m[-1].fault_code != 0, 5.0, 'the host latched')[-1]
    truth.wait_for(lambda m: m and m[-1].voltage_v < 300.0, 10.0, 'the output at 0')
    off_s = time.monotonic() - pulled
    hil.wait_output('the board faulted: WD', timeout=5.0)
    print(f'hil: amplifier link pulled at 3 kV; the host latched {latched.fault_name}: {latched.fault_reason!r}; '
          f'the board stopped on its watchdog, the film at 0 V after {off_s:.3f} s of wall time')
    assert latched.fault_name == 'BACKEND', latched
    assert off_s > 0.3        # the board's watchdog, not the host (which cannot reach it)
    assert hil.stop() == 0


class _CrossingBridge:
    """A plant whose bridge counts cross 2^18 at every step (0x3FFFF, 0x40000, ...): a read of
    the ADS1220 torn across a step would show a value 2^16 off."""

    LOW = 0x3FFFF

    def __init__(self) -> None:
        self.steps = 0

    def answer(self, request: str) -> str:
        self.steps += 1
        return f'step {self.LOW + self.steps % 2} 0 0\n'


def test_the_board_reads_the_bridge_whole_while_the_plant_steps_between_its_bytes(tmp_path) -> None:
    import termios
    import tty

    from deap_bench.hil_harness import Harness
    from deap_driver.protocol_lines import RawLoadCellSample, parse_load_cell_line
    firmware = build_firmware()
    bridge = _CrossingBridge()
    harness = Harness(firmware.sim, firmware.elf, tmp_path, bridge, 1.0)   # no ROS here
    try:
        assert harness.ready.wait(10.0), harness.failure
        fd = os.open(harness.load_cell_port, os.O_RDONLY | os.O_NOCTTY)
        try:
            tty.setraw(fd, termios.TCSANOW)
            counts: list[int] = []
            buffer = b''
            deadline = time.monotonic() + 30.0
            while len(counts) < 2000:
                assert time.monotonic() < deadline, f'{len(counts)} samples in 30 s'
                buffer += os.read(fd, 4096)
                *lines, buffer = buffer.split(b'\n')
                counts += [s.counts for s in map(parse_load_cell_line, lines) if isinstance(s, RawLoadCellSample)]
        finally:
            os.close(fd)
    finally:
        harness.close()
    values = set(counts[10:])      # the first lines may predate the plant's first answer
    print(f'hil: {len(counts)} samples of a bridge crossing 2^18 at every step: counts {sorted(values)}')
    assert values <= {bridge.LOW, bridge.LOW + 1}, sorted(values)
