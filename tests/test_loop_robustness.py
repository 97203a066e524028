"""The bench keeps its 1 kHz loop while processes come and go (the hand scenario, scripted).

A user drives the bench by hand: the nodes run, 3.5 N is held, and every
``ros2 topic``/``param``/``lifecycle`` call is a short-lived process that
joins the graph, does one thing and leaves. With Fast DDS's shared-memory
transport on, such a newcomer made a 1 kHz ``publish()`` block for ~0.33 s
about one announcement period (3 s) after it joined, which latched the HV
driver's 0.2 s load-cell watchdog. The project's DDS profile (UDP on
localhost, shared memory off; ``deap_bench.processes.dds_env``) removes it.

Run in both arrangements -- every node its own process, as ``ros2 run``
starts them, and the composed bench (``ros2 run deap_bench bench
--controller``) -- with the safety defaults (HV driver ``sensor_timeout_s``
0.2 s, controller 0.15 s). It passes when no fault latches, the load-cell
stamps seen by a reliable KEEP_ALL subscriber never jump by 50 ms or more,
and the true force holds 3.5 N within 20 mN throughout.

That subscriber is a process of its own (:data:`STAMP_OBSERVER`), on
SCHED_FIFO one priority above the bench's where the bench is on it: a
subscriber that falls behind the stream by more than the publisher's 1 s
of history loses samples, and their stamp gaps are its own. The test
process, at the normal priority beside a busy process and a bench on
SCHED_FIFO, fell up to 12 s behind, and an observer just below the bench
3 s behind on a CI machine whose CPUs the bench's processes needed whole
(docs/tests.md).

The stamps are the plant's simulated time, which keeps the wall clock: a
pause of the whole machine (every CPU stopped at once; in this VM up to
57 ms while Python processes start, docs/performance.md) is a stamp gap
that no software can ride through. Where SCHED_FIFO 99 is permitted the
machine probe (``deap_common.machine_probe``, as the demo uses it) runs
during the churn, and each gap is judged on what is left of it outside the
machine's pauses; the no-fault assertions take nothing off.

With one process per node on SCHED_FIFO 50 a second pair of probes runs
one priority *below* the bench: where both are late at once, the bench, its
observer and the host had every CPU, and a bench thread that was due waited
for one (the processes need ~1.3 of this VM's 2 CPUs; a machine with slower
CPUs has none to spare). What the test is after -- a publisher blocked
while a CPU was free, as Fast DDS's shared-memory stall was -- lies outside
those intervals, and so does any gap that counts. The probes also read how
long each CPU was idle, which says how close the machine came to that.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from typing import NamedTuple

import pytest
from std_msgs.msg import Float64

from deap_common import rosutil, scheduling
from deap_common.machine_probe import MachineProbe, ProbeResult, covered_s, machine_pauses, merge, permitted_priority
from deap_control.settings import CONTROLLER_PARAMS
from deap_driver.hv_safety import HvSafetySettings
from deap_testing.benchgraph import start_sim_bench

SETPOINT_N = 3.5
FORCE_BAND_N = 0.020
MAX_STAMP_GAP_S = 0.050
#: Short-lived processes, and the time between their starts [s] (one announcement period).
CHURN_PROCESSES = 8
CHURN_PERIOD_S = 3.0
#: The safety defaults: the test must pass with them, not with looser ones.
HV_DEFAULTS = {'sensor_timeout_s': HvSafetySettings().sensor_timeout_s}
CONTROLLER_DEFAULTS = {'sensor_timeout_s': next(s.default for s in CONTROLLER_PARAMS
                                                 if s.name == 'sensor_timeout_s'),
                       # the paper's nonlinear law: damped at every level. The PID tuned at 4 N
                       # is, by design, at the edge of Fig. 8's oscillation at 3.5 N, and where
                       # that edge lies depends on the loop's delay (0 or 1 sample in the graph);
                       # this test is about the transport, not about that edge.
                       'controller_type': 'nonlinear'}

#: What one CLI call does: join, discover the bench, ask a node for parameters, send the
#: set point already held (as ``ros2 topic pub -1`` would), leave.
CLI_CALL = f'''
import rclpy, time
from rcl_interfaces.srv import GetParameters
from std_msgs.msg import Float64
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('cli_call')
client = node.create_client(GetParameters, '/hv_amplifier/get_parameters')
assert client.wait_for_service(timeout_sec=20.0), 'no /hv_amplifier/get_parameters'
future = client.call_async(GetParameters.Request(names=['sensor_timeout_s']))
rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
print('sensor_timeout_s', future.result().values[0].double_value, flush=True)
pub = node.create_publisher(Float64, '/force_setpoint', QoSProfile(depth=100,
                            reliability=ReliabilityPolicy.RELIABLE))
end = time.monotonic() + 10.0
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
pub.publish(Float64(data={SETPOINT_N!r}))
end = time.monotonic() + 0.5
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print('done', flush=True)
node.destroy_node()
rclpy.shutdown()
'''

#: Every load-cell stamp, reliable and KEEP_ALL, in a process of its own (on SCHED_FIFO at
#: ``priority`` when above 0, its DDS threads too; the processes it starts do not inherit it).
#: Prints 'observing' once the load cell is matched; at SIGINT it writes one line
#: '<arrival, monotonic [s]> <stamp [s]>' per message to ``path``.
STAMP_OBSERVER = '''
import os, resource, signal, struct, time
from deap_common.scheduling import lock_memory
priority, path = {priority!r}, {path!r}
if priority > 0:
    os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
locked = lock_memory()   # none of its pages reclaimed: a major fault would stall it behind the disk
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from geometry_msgs.msg import WrenchStamped
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
node = rclpy.create_node('stamp_observer')
rows, stamp_of = [], struct.Struct('<iI').unpack_from   # after the 4-byte CDR header
def on_wrench(raw):
    sec, nanosec = stamp_of(raw, 4)
    rows.append((time.monotonic(), sec + nanosec * 1e-9))
sub = node.create_subscription(WrenchStamped, '/load_cell/wrench', on_wrench,
                               QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                          reliability=ReliabilityPolicy.RELIABLE), raw=True)
executor = EventsExecutor()
executor.add_node(node)
never = Future()
while not rows and not stop:   # (0.1 s at a time in the executor's C++ loop, then SIGINT's turn)
    executor.spin_until_future_complete(never, timeout_sec=0.1)
print('observing', flush=True)
while not stop:
    executor.spin_until_future_complete(never, timeout_sec=0.1)
with open(path, 'w') as out:
    out.writelines(f'{{a!r}} {{s!r}}\\n' for a, s in rows)
print('written', len(rows), 'major faults', resource.getrusage(resource.RUSAGE_SELF).ru_majflt,
      'memory', locked or 'locked', flush=True)
'''


def _start(ros_graph, composed: bool, priority: int = 0):
    """The bench and its controller; ``priority`` > 0 puts every node's process on
    SCHED_FIFO at that priority (``thread_priority``; one process per node only)."""
    probe = ros_graph.probe
    # the test process watches the 100 Hz ground truth and the diagnostics; the load-cell
    # stream only best effort (decoded raw, the cheapest way): every stamp is the
    # STAMP_OBSERVER's -- nothing else at 1 kHz
    light = {'wrench_qos': rosutil.SENSOR_SUB_QOS, 'watch_dac': False, 'wrench_decoded': True}
    fifo = {'thread_priority': priority} if priority else {}
    if composed:   # always at the normal priority
        bench = start_sim_bench(ros_graph, hv_params=HV_DEFAULTS, composed=True,
                                controller_params=CONTROLLER_DEFAULTS, **light)
        controller = bench.hv
    else:
        # the controller first: its start-up must not land on the armed bench
        controller = ros_graph.launch('deap_control', 'force_controller',
                                      params={**CONTROLLER_DEFAULTS, **fifo})
        bench = start_sim_bench(ros_graph, hv_params={**HV_DEFAULTS, **fifo}, composed=False,
                                plant_params=fifo or None, load_cell_params=fifo or None, **light)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    return bench, controller, setpoint


def _hold(bench, setpoint) -> None:
    """Send the set point and wait until the true force is within the band for 1 s."""
    setpoint.publish(Float64(data=SETPOINT_N))
    held_since = [None]

    def settled(messages) -> bool:
        if not messages or abs(messages[-1].force_n - SETPOINT_N) > FORCE_BAND_N:
            held_since[0] = None
            return False
        held_since[0] = held_since[0] or time.monotonic()
        return time.monotonic() - held_since[0] >= 1.0

    bench.actuator.wait_for(settled, 30.0, f'the force held at {SETPOINT_N} N')


class StampGaps(NamedTuple):
    """The load-cell stamps' gaps over the churn [s]; stamps are system time, as the probe's intervals."""
    samples: int
    largest_s: float
    largest_paused_s: float     #: how much of the largest gap the machine was paused
    left_s: float               #: the largest gap left outside machine pauses
    left_paused_s: float        #: the machine pause in that gap
    rate_hz: float              #: samples received per second of stamps
    left_arrival_s: float       #: how far apart the two samples of that gap arrived
    left_lag_s: float           #: how late the second of them arrived, beyond the least lag of the run
    max_lag_s: float            #: the most any sample arrived late, beyond the least lag of the run

    def describe(self) -> str:
        return (f'{self.samples} load-cell samples ({self.rate_hz:.0f}/s), largest stamp gap '
                f'{self.largest_s * 1e3:.1f} ms (of it, machine paused {self.largest_paused_s * 1e3:.1f} ms), '
                f'largest outside machine pauses {self.left_s * 1e3:.1f} ms (its samples arrived '
                f'{self.left_arrival_s * 1e3:.1f} ms apart, the second {self.left_lag_s * 1e3:.1f} ms late; '
                f'the observer at most {self.max_lag_s * 1e3:.1f} ms behind)')


def _observe_stamps(ros_graph, priority: int, path) -> object:
    """The :data:`STAMP_OBSERVER`, started and matched."""
    observer = ros_graph.launch_python(STAMP_OBSERVER.format(priority=priority, path=str(path)),
                                       name='stamp-observer')
    observer.wait_output('observing', timeout=60.0)
    return observer


def _observed(observer, path) -> list[tuple[float, float]]:
    """End the observer; its (arrival [s, monotonic], stamp [s]) of every message."""
    observer.signal(signal.SIGINT)
    assert observer.wait(30.0) == 0, observer.output()
    return [(float(a), float(s)) for a, s in (line.split() for line in
                                              path.read_text().splitlines())]


def _stamp_gaps(rows, since_s: float, machine: ProbeResult | None,
                below_bench: ProbeResult | None = None) -> StampGaps:
    """The gaps of the stamps received since ``since_s`` (monotonic); without a probe, no pause.

    The part of a gap the machine took is what lay in a stall of any CPU: a ``SCHED_FIFO`` 99
    probe that wakes late on a CPU means that CPU ran nothing else either (the hypervisor
    stopped it), and a running thread of the bench on it cannot move to the other CPU until it
    runs again. One 100 ms stall of one vCPU, every CPU's probe otherwise on time, gave a 103 ms
    gap with the bench holding its force (no fault, 2.8 mN worst error) beside a busy process.

    ``below_bench``, the probes one priority below the bench: where every CPU's was late at
    once, the bench's priorities and the host had every CPU, and that part of a gap is taken
    off as well.
    """
    kept = [(t, s) for t, s in rows if t >= since_s]
    stamps = [s for _, s in kept]
    stalled = [i for late in machine.late.values() for i in late] if machine else []
    stalled = merge(stalled + (machine_pauses(below_bench.late) if below_bench else []))
    gaps = [(b - a, covered_s((a, b), stalled)) for a, b in zip(stamps, stamps[1:])]
    largest = max(gaps)
    k = max(range(len(gaps)), key=lambda i: gaps[i][0] - gaps[i][1])
    least_lag = min(t - s for t, s in kept)
    return StampGaps(len(stamps), largest[0], largest[1], gaps[k][0] - gaps[k][1], gaps[k][1],
                     (len(stamps) - 1) / max(stamps[-1] - stamps[0], 1e-9), kept[k + 1][0] - kept[k][0],
                     kept[k + 1][0] - kept[k + 1][1] - least_lag, max(t - s for t, s in kept) - least_lag)


#: One process per node needs ~1.3 of the machine's 2 cores (docs/performance.md). At the
#: normal priority, beside a busy process and the churn's start-up bursts, that is more than
#: the machine has: 40-60 ms of loop gap and up to 60 mN. So it runs on SCHED_FIFO 50, as a lab
#: PC runs it (docs/bench-by-hand.md, thread_priority), where that is permitted, and is skipped
#: where not. DEAP_TEST_CHURN_PROCESSES=normal runs it at the normal priority, =off skips it.
_PROCESSES_MODE = os.environ.get('DEAP_TEST_CHURN_PROCESSES', 'fifo')
PROCESSES_PRIORITY = scheduling.RECOMMENDED_PRIORITY if _PROCESSES_MODE == 'fifo' else 0
if _PROCESSES_MODE not in ('fifo', 'normal'):
    _PROCESSES_SKIP = f'DEAP_TEST_CHURN_PROCESSES={_PROCESSES_MODE}'
elif _PROCESSES_MODE == 'fifo' and not scheduling.fifo_permitted(PROCESSES_PRIORITY):
    _PROCESSES_SKIP = (f'one process per node runs on SCHED_FIFO {PROCESSES_PRIORITY} (docs/tests.md), which '
                       'this user may not (ulimit -r); DEAP_TEST_CHURN_PROCESSES=normal runs it at the normal '
                       'priority')
else:
    _PROCESSES_SKIP = ''
PROCESSES_CHURN = pytest.param(False, id='processes', marks=pytest.mark.skipif(
    bool(_PROCESSES_SKIP), reason=_PROCESSES_SKIP))


@pytest.mark.parametrize('composed', [pytest.param(True, id='composed'), PROCESSES_CHURN])
def test_bench_rides_through_processes_coming_and_going(ros_graph, composed):
    # the composed bench at the normal priority; one process per node as a lab PC runs it
    bench_priority = 0 if composed else PROCESSES_PRIORITY
    bench, controller, setpoint = _start(ros_graph, composed, bench_priority)
    stamps_path = ros_graph.log_dir / 'load_cell_stamps.txt'
    observer = _observe_stamps(ros_graph, bench_priority + 1 if bench_priority else 0, stamps_path)
    _hold(bench, setpoint)
    priority = permitted_priority()
    start = time.monotonic()
    calls, first_fault = [], None
    with (MachineProbe(priority) if priority else contextlib.nullcontext()) as probe, \
            (MachineProbe(bench_priority - 1) if priority and bench_priority else contextlib.nullcontext()) as below:
        for k in range(CHURN_PROCESSES):
            calls.append(ros_graph.launch_python(CLI_CALL, name=f'cli-{k:02d}'))
            deadline = start + (k + 1) * CHURN_PERIOD_S
            bench.actuator.wait_for(lambda _m: time.monotonic() >= deadline, CHURN_PERIOD_S + 5.0,
                                    'the next call')  # woken by the 100 Hz ground truth
            if first_fault is None and bench.hv_fault() is not None:
                first_fault = f'{bench.hv_fault()} after {k + 1} calls'
        for call in calls:
            assert call.wait(30.0) == 0, call.output()
            assert 'sensor_timeout_s 0.2' in call.output()
    machine = probe.result if probe else None
    below_bench = below.result if below else None
    gaps = _stamp_gaps(_observed(observer, stamps_path), start, machine, below_bench)
    observer_says = next((line for line in observer.output().splitlines() if line.startswith('written')), '')
    messages, times = bench.actuator.snapshot()
    forces = [m.force_n for m, t in zip(messages, times) if t >= start]
    worst_n = max(abs(f - SETPOINT_N) for f in forces)
    # one line per run, the figures docs/performance.md quotes (pytest -s shows it)
    print(f'\nloop robustness [{"composed" if composed else "processes"}, '
          f'{"normal priority" if composed or not PROCESSES_PRIORITY else f"SCHED_FIFO {PROCESSES_PRIORITY}"}, '
          f'{os.environ.get("DEAP_DDS", "user")}]: {gaps.describe()}, worst force error {worst_n * 1e3:.1f} mN, '
          f'HV fault: {first_fault}; observer: {observer_says}; machine probe: '
          + (machine.summary() if machine else 'off (SCHED_FIFO 99 refused)')
          + (f'; below the bench: {below_bench.summary()}, no CPU free below it for '
             f'{sum(b - a for a, b in machine_pauses(below_bench.late)):.3f} s' if below_bench else ''))
    assert first_fault is None and bench.hv_fault() is None, bench.hv.tail(5)
    assert 'FAULT' not in bench.hv.output()
    assert 'silent' not in controller.output()
    assert gaps.left_s < MAX_STAMP_GAP_S, f'{gaps.describe()}; observer: {observer_says}'
    assert worst_n < FORCE_BAND_N


@pytest.mark.parametrize('composed', [False, True], ids=['processes', 'composed-drivers'])
def test_controller_sigkill_latches_command_timeout_first(ros_graph, composed):
    """With the safety defaults, a killed controller is a command timeout -- nothing else first."""
    probe = ros_graph.probe
    controller = ros_graph.launch('deap_control', 'force_controller', params=CONTROLLER_DEFAULTS)
    bench = start_sim_bench(ros_graph, hv_params=HV_DEFAULTS, composed=composed)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    _hold(bench, setpoint)
    controller.signal(signal.SIGKILL)
    killed = time.monotonic()
    bench.wait_fault('COMMAND_TIMEOUT', timeout=5.0)
    faults = [line for line in bench.hv.output().splitlines() if 'FAULT' in line]
    assert len(faults) == 1 and 'COMMAND_TIMEOUT' in faults[0], faults
    print(f'controller SIGKILL: COMMAND_TIMEOUT reported {time.monotonic() - killed:.3f} s later')
