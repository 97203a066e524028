#!/usr/bin/env python3
"""Closed-loop latency, jitter, loss and CPU of the bench's ROS graph at 1 kHz, in two arrangements.

Not a test. Three parts, in this order (each can be skipped):

1. **Batch staircase** (no ROS): the paper's staircase
   (``deap_sim.closed_loop.PAPER_STAIRCASE``) simulated offline by
   ``deap_sim.closed_loop.simulate`` with the gains of
   ``src/deap_control/config/force_controller.yaml``, both laws; the
   real-time factor is simulated seconds per wall-clock second.
2. **Floor**: the bare rclpy ping-pong of ``bench/ping_pong_floor.py`` (same
   executor, QoS and message types as the loop), once, right before the loop;
   every arrangement's latency is set against it.
3. **The loop**, in each arrangement of ``--arrangement`` (default ``both``),
   one after the other, each on a private ``ROS_DOMAIN_ID`` with the project's
   DDS profile (UDP on localhost, shared memory off), each for ``--duration``
   seconds:

   * ``processes``: ``plant`` (1 kHz), ``load_cell``, ``hv_amplifier``
     (``auto_activate:=true``), ``force_controller`` (its installed YAML) and
     ``recorder`` (``bag:=`` a new folder), each its own process started as
     ``ros2 run`` starts it;
   * ``composed``: ``ros2 run deap_bench bench --controller --recorder``, the
     same five nodes in one process on one EventsExecutor
     (``-p hv_amplifier:auto_activate:=true -p recorder:bag:=...``, the
     controller's YAML as ``--params-file``);
   * then, for ``composed``, a shorter window ``composed_sim``
     (``--sim-bench-duration``): ``bench`` *without* ``--controller`` and
     ``--recorder``, with ``force_controller`` and ``recorder`` as processes of
     their own. The CPU of that ``bench`` process is the composed **simulated
     bench** (plant and both drivers): one executor thread runs all nodes of a
     process, so their CPU cannot be told apart inside the composed process.
     The simulated bench then carries the same load (1 kHz loop, commands, the
     same subscribers: controller, recorder, observer) except that its
     messages to the controller and the recorder leave the process through
     UDP instead of Fast DDS's in-process delivery; the figure errs, if
     anything, high.

   This process is the observer (rclpy, EventsExecutor spun with timeouts,
   raw subscriptions that keep only the arrival time and the bytes, reliable
   with deep queues so that the observer itself loses nothing). Set point
   4.3 N for ``--approach-s``, then 4.0 N; after ``--settle-s`` the
   measurement window of ``--duration`` seconds starts. The set point is sent
   again every second, as an experiment holds one: after a sensor-timeout
   fault (a gap of more than 150 ms in the load cell on a busy machine) the
   controller resumes at the next one; the faults are counted.

Method of the loop's figures (the same in every arrangement):

* **Sensor-to-command latency**: the controller publishes, for each load-cell
  sample, ``/hv_amplifier/command`` and then ``/controller/state`` whose
  header *is* the sample's header. Commands and states are paired in order,
  each pair checked by value (``state.command_v == command.data``, bit for
  bit); the latency of a sample is *command arrival at the observer minus the
  sample's stamp*. The stamp is the load-cell driver's: when the sample was
  taken. With the sim backend that is the plant's own stamp of the bridge
  sample (``deap_msgs/WireSample``, the end of its physics step; a bridge of
  std_msgs/Float64 instead is stamped when it reaches the driver), so the
  figure spans the plant-to-load-cell wire (the simulated ADC), load-cell
  processing and publish, the best-effort hop to the controller, the
  controller's filter, law and publish, and the reliable hop to a subscriber
  of the command, up to that subscriber's callback: the floor's two hops plus
  the wire (composed: the wire and the controller hop stay in the process,
  only the last crosses processes). p50, p99 and max are each also given as a
  ratio to the floor's round trip of the same run. Bias: the arrival time is
  the first statement of the observer's Python callback, so the observer's
  own queueing (it takes ~5 kHz of messages) adds to the figure, as a busy
  ``hv_amplifier`` would for its own copy. One clock (CLOCK_REALTIME) on one
  host: no offset.
* **Period jitter** of ``/load_cell/wrench``: the intervals between
  consecutive header stamps and between consecutive arrivals at the observer;
  the deviation from the nominal 1 ms as p50/p99/max of its absolute value.
  The same for the plant's bridge wire (its timer, seen from outside). The
  **largest loop gap** is the largest of those wrench intervals (stamps and
  arrivals, each reported) in the window.
* **Loss**: per topic, messages arriving within the window against the rate
  (the count in the window is exact to +-1 at its edges); along the chain:
  plant ticks (one bridge sample each; a late tick runs the physics steps
  due and publishes only the last) -> wrenches -> controller states
  (matched to wrenches by stamp: exact) -> commands (paired as above). The
  recorder's own counts (received and DDS SAMPLE_LOST per topic, read from
  the ``deap_bench.recorder_stats`` record of its bag after it stopped) span
  its whole run, not only the window.
* **CPU** of each process: user + system time from ``/proc/<pid>/stat``
  over the window, in % of one core (and the busiest second). The **whole
  graph** is the sum over the arrangement's processes (the observer
  excluded); the **simulated bench** is plant + load_cell + hv_amplifier:
  the sum of those three processes (``processes``), the ``bench`` process of
  the ``composed_sim`` window (``composed``, see above).

``--stages SECONDS`` instead measures each node's CPU as the graph grows
(:func:`run_stages`, separate processes); ``--profile NODE`` runs one node of
the ``processes`` arrangement under cProfile timed by its thread's CPU time
(:func:`profile_child`) and prints the top entries.

Targets (``bench/README.md``), per arrangement: no sample lost (along the
chain, at the rate, and by the recorder); p99 sensor-to-command latency
within 1.5x the floor's; largest loop gap under 20 ms; the whole graph with
controller and recorder within 1.2 cores (120 %); the composed simulated
bench within 0.6 of one core (60 %; for ``processes`` only shown); and, for
``processes``, every node under 30 % of one core. JSON to
``bench/results/closed_loop_latency.json``: ``arrangements.<name>``, each
with ``targets.<key>`` = ``{figure, value, fmt, target, met}`` as
``bench/common.py targets`` prints them.

Usage:
    scripts/in-env python bench/closed_loop_latency.py [--duration 60] [--floor-duration 20]
        [--arrangement processes|composed|both] [--sim-bench-duration S]
        [--no-floor] [--no-batch] [--no-loop] [--wait-load 1.5] [--keep-bags] [--thread-priority 50]
    scripts/in-env python bench/closed_loop_latency.py --no-batch --no-floor --stages 15
    scripts/in-env python bench/closed_loop_latency.py --no-batch --no-floor --profile load_cell
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (REPO, RESULTS_DIR, CpuMeter, Observer, bench_graph, check_alive, fmt_ms, nested_get,  # noqa: E402
                    summary, wait_for_quiet_machine, write_result)

RATE_HZ = 1000.0
PERIOD_NS = 1_000_000
#: Load-cell-rate topics and the slower ones, with their nominal rates [Hz].
TOPIC_RATES_HZ = {
    '/sim/load_cell_bridge_v': 1000.0,
    '/load_cell/wrench': 1000.0,
    '/controller/state': 1000.0,
    '/hv_amplifier/command': 1000.0,
    '/hv_amplifier/voltage': 100.0,
    '/sim/actuator_state': 100.0,
}
#: Targets of bench/README.md.
MAX_LATENCY_RATIO = 1.5
MAX_NODE_CPU_PCT = 30.0
MAX_LOOP_GAP_MS = 20.0
MAX_SIM_BENCH_CPU_PCT = 60.0
MAX_GRAPH_CPU_PCT = 120.0
NODES = ('plant', 'load_cell', 'hv_amplifier', 'force_controller', 'recorder')
#: The plant's bridge wire (its type, Float64 or deap_msgs/WireSample, is taken from the plant).
BRIDGE = '/sim/load_cell_bridge_v'
#: Seconds each stop stage (SIGINT, SIGTERM) waits: the recorder drains and closes its bag.
STOP_TIMEOUT_S = 15.0
#: The simulated bench: the plant and both drivers (``ros2 run deap_bench bench`` alone).
SIM_BENCH_NODES = ('plant', 'load_cell', 'hv_amplifier')
#: The arrangements of ``--arrangement`` (``composed`` adds the ``composed_sim`` window).
ARRANGEMENTS = ('processes', 'composed')
#: What each measured window runs (for the JSON and the printout).
WINDOWS = {
    'processes': 'plant, load_cell, hv_amplifier, force_controller, recorder: one process each',
    'composed': '`bench --controller --recorder`: the five nodes in one process, one EventsExecutor',
    'composed_sim': '`bench` (plant, load_cell, hv_amplifier) in one process, force_controller and '
                    'recorder each their own: the CPU of `bench` is the composed simulated bench',
}


# ---------------------------------------------------------------------- 1. batch staircase
def controller_values(yaml_path: Path) -> dict[str, Any]:
    """The controller's parameter values: the ParamSpec defaults overlaid with ``yaml_path``."""
    import yaml

    from deap_control.settings import CONTROLLER_PARAMS
    values: dict[str, Any] = {spec.name: spec.default for spec in CONTROLLER_PARAMS}
    doc = yaml.safe_load(yaml_path.read_text(encoding='utf-8'))
    params = doc['force_controller']['ros__parameters']

    def flatten(prefix: str, node: Any) -> None:
        for key, value in node.items():
            name = f'{prefix}{key}'
            if isinstance(value, dict):
                flatten(name + '.', value)
            elif name in values:
                values[name] = value
    flatten('', params)
    return values


def batch_staircase(repeats: int = 3,
                    yaml_path: Path = REPO / 'src' / 'deap_control' / 'config' / 'force_controller.yaml'
                    ) -> dict[str, Any]:
    """Real-time factor of ``simulate`` on the paper's staircase with the YAML gains, per law."""
    from deap_sim.closed_loop import PAPER_STAIRCASE, LoopElements, simulate
    from deap_control.settings import build_law

    values = controller_values(yaml_path)
    elements = LoopElements(lowpass_cutoff_hz=float(values['measurement_lowpass_hz']))
    out: dict[str, Any] = {'profile': {'levels_n': list(PAPER_STAIRCASE.levels_n),
                                       'dwell_s': PAPER_STAIRCASE.dwell_s,
                                       'lead_in_s': PAPER_STAIRCASE.lead_in_s,
                                       'duration_s': PAPER_STAIRCASE.duration_s},
                           'gains_from': str(yaml_path.relative_to(REPO)), 'repeats': repeats,
                           'sample_period_s': elements.sample_period_s, 'laws': {}}
    for law_name in ('pid', 'nonlinear'):
        law_values = {**values, 'controller_type': law_name}
        walls, cpus, simulated_s, breakdown = [], [], 0.0, math.nan
        for _ in range(repeats):
            law = build_law(law_values)
            w0, c0 = time.perf_counter(), time.thread_time()
            run = simulate(law, PAPER_STAIRCASE, elements=elements)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.thread_time() - c0)  # this thread only: idle BLAS threads may spin
            simulated_s = len(run.time_s) * elements.sample_period_s
            breakdown = run.breakdown_time_s
        wall = statistics.median(walls)
        out['laws'][law_name] = {
            'simulated_s': simulated_s,
            'breakdown_time_s': breakdown,
            'wall_s_median': wall,
            'cpu_s_median': statistics.median(cpus),
            'us_per_step': wall / (simulated_s / elements.sample_period_s) * 1e6,
            'real_time_factor': simulated_s / wall,
            'real_time_factor_cpu': simulated_s / statistics.median(cpus),
        }
    return out


def print_batch(r: dict[str, Any]) -> None:
    print(f"batch staircase ({r['profile']['duration_s']:g} s, gains of {r['gains_from']}):")
    for name, law in r['laws'].items():
        note = (f", film broke down at {law['breakdown_time_s']:.3f} s"
                if math.isfinite(law['breakdown_time_s']) else '')
        print(f"  {name:9s} {law['simulated_s']:.3f} s simulated in {law['wall_s_median']:.3f} s: "
              f"{law['real_time_factor']:.0f}x real time ({law['real_time_factor_cpu']:.0f}x in CPU time; "
              f"{law['us_per_step']:.1f} us/step{note})")


# ---------------------------------------------------------------------- 3. the loop
def _record_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


#: The graph's nodes: (package, executable, module for ``python -m``, parameters).
NODE_SPECS: dict[str, tuple[str, str, str, dict[str, Any]]] = {
    'plant': ('deap_sim', 'plant', 'deap_sim.plant_node', {}),
    'load_cell': ('deap_driver', 'load_cell', 'deap_driver.load_cell_node', {}),
    'hv_amplifier': ('deap_driver', 'hv_amplifier', 'deap_driver.hv_amplifier_node', {'auto_activate': True}),
    'force_controller': ('deap_control', 'force_controller', 'deap_control.controller_node', {}),
    'recorder': ('deap_bench', 'recorder', 'deap_bench.recorder_node', {}),
}


#: SCHED_FIFO priority of the loop nodes (``--thread-priority``; the recorder 10 lower, as in the
#: demo), 0 = the normal scheduler.
THREAD_PRIORITY = 0


def _priority_params(name: str) -> dict[str, Any]:
    """``thread_priority`` for node ``name`` under :data:`THREAD_PRIORITY`, or nothing."""
    if not THREAD_PRIORITY:
        return {}
    return {'thread_priority': max(THREAD_PRIORITY - 10, 1) if name == 'recorder' else THREAD_PRIORITY}


def _controller_yaml() -> Path:
    """The controller's installed YAML (a ``force_controller:`` section)."""
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('deap_control')) / 'config' / 'force_controller.yaml'


def _params_file(name: str) -> Path | None:
    return _controller_yaml() if name == 'force_controller' else None


def start_node(group: Any, name: str, profile_dir: Path | None = None,
               params: dict[str, Any] | None = None) -> Any:
    """Start node ``name`` as ``ros2 run`` does, or profiled (:func:`profile_child`) into ``profile_dir``.

    ``params`` are added to the node's own (the recorder's ``bag``).
    """
    from deap_bench.processes import ros_args
    package, executable, module, own = NODE_SPECS[name]
    params = {**own, **_priority_params(name), **(params or {})}
    if profile_dir is None:
        return group.run(package, executable, params=params, params_file=_params_file(name))
    profile_dir.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, str(Path(__file__).resolve()), '--profile-child', str(profile_dir / f'{name}.prof'),
            module, *ros_args(params=params, params_file=_params_file(name))]
    return group.start(argv, name=name)


def start_bench(group: Any, *, controller: bool, bag: Path | None) -> Any:
    """Start the composed bench, ``ros2 run deap_bench bench [--controller] [--recorder]``.

    With ``bag`` the recorder runs in it too, writing there; with
    ``controller`` the controller, with its installed YAML.
    """
    args = (['--controller'] if controller else []) + (['--recorder'] if bag is not None else [])
    params: dict[str, Any] = {'hv_amplifier:auto_activate': True}
    if bag is not None:
        params['recorder:bag'] = str(bag)
    nodes = ['plant', 'load_cell', 'hv_amplifier'] + (['force_controller'] if controller else []) \
        + (['recorder'] if bag is not None else [])
    for name in nodes:   # one process: it runs at the highest of its nodes' priorities
        params.update({f'{name}:{k}': v for k, v in _priority_params(name).items()})
    return group.run('deap_bench', 'bench', *args, params=params,
                     params_file=_controller_yaml() if controller else None, name='bench')


def start_window(group: Any, window: str, bag: Path, profile: str | None = None,
                 profile_dir: Path | None = None) -> dict[str, Any]:
    """Start the processes of ``window`` (:data:`WINDOWS`); ``{process name: NodeProcess}``.

    The recorder, wherever it runs, writes its bag to ``bag`` (a new folder).
    """
    if window == 'processes':
        return {name: start_node(group, name, profile_dir if name == profile else None,
                                 {'bag': str(bag)} if name == 'recorder' else None)
                for name in NODES}
    if window == 'composed':
        return {'bench': start_bench(group, controller=True, bag=bag)}
    if window == 'composed_sim':
        return {'bench': start_bench(group, controller=False, bag=None),
                'force_controller': start_node(group, 'force_controller'),
                'recorder': start_node(group, 'recorder', params={'bag': str(bag)})}
    raise ValueError(f'no window {window!r}; expected one of {", ".join(WINDOWS)}')


def _published_type(observer: Observer, topic: str) -> Any:
    """The message class ``topic``'s publishers use (the first found; they all must agree)."""
    from deap_bench.topic_qos import message_class
    infos = observer.node.get_publishers_info_by_topic(topic)
    if not infos:
        raise RuntimeError(f'{topic} has no publisher')
    return message_class(infos[0].topic_type)


def _recording_by(observer: Observer, topic: str, node_name: str) -> bool:
    """Whether node ``node_name`` has a subscription to ``topic`` (the recorder recording it)."""
    return any(info.node_name == node_name
               for info in observer.node.get_subscriptions_info_by_topic(topic))


def recorder_counts(bag: Path) -> dict[str, Any] | None:
    """The recorder's own counts from its closed bag (``deap_bench.recorder_stats``), or None."""
    from deap_bag.reader import BagReader
    from deap_bag.run_config import config_from_record
    from deap_bag.run_info import STATS_RECORD
    try:
        with BagReader(bag) as reader:
            for name, data in reader.metadata_records:
                if name == STATS_RECORD:
                    return config_from_record(data)
    except (OSError, ValueError) as exc:
        print(f'  (no recorder counts from {bag}: {exc})')
    return None


def profile_child(out: Path, module: str, argv: list[str]) -> int:
    """Run ``python -m module argv`` under cProfile timed by ``time.thread_time``; dump to ``out``.

    ``python -m cProfile`` times with the wall clock, which on a busy machine
    charges a function for the time the process waits for a core; the CPU time
    of the node's own (Python) thread charges only work. DDS threads are not
    counted.
    """
    import cProfile
    import runpy
    profiler = cProfile.Profile(time.thread_time)
    sys.argv = [module, *argv]
    code: Any = 0
    profiler.enable()
    try:
        runpy.run_module(module, run_name='__main__', alter_sys=True)
    except SystemExit as exc:
        code = exc.code
    finally:
        profiler.disable()
        profiler.dump_stats(str(out))
    return code if isinstance(code, int) else (0 if code is None else 1)


class _Bench:
    """The observer's controls of the graph: the enable wire (armed?) and the set point."""

    def __init__(self, observer: Observer) -> None:
        from std_msgs.msg import Float64

        from deap_common import rosutil, wires
        self._float64, self._threshold = Float64, wires.ENABLE_THRESHOLD_V
        self.enable_v, self.disarmed = 0.0, 0
        observer.node.create_subscription(Float64, wires.AMPLIFIER_ENABLE, self._on_enable, rosutil.LATCHED_QOS)
        self.setpoint_pub = observer.node.create_publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)

    def _on_enable(self, msg: Any) -> None:
        if self.enable_v > self._threshold >= msg.data:
            self.disarmed += 1
        self.enable_v = msg.data

    @property
    def armed(self) -> bool:
        return self.enable_v > self._threshold

    def setpoint(self, force_n: float) -> None:
        self.setpoint_pub.publish(self._float64(data=float(force_n)))


def run_loop(duration_s: float, *, approach_n: float, hold_n: float, approach_s: float,
             settle_s: float, window: str = 'processes', log_dir: Path | None = None,
             profile: str | None = None, profile_dir: Path | None = None,
             keep_bag: bool = False) -> dict[str, Any]:
    """Start ``window``'s graph (:data:`WINDOWS`), hold the set point, record the window.

    Returns the raw data for :func:`analyse`, with the recorder's own counts
    read from its bag once it stopped (the bag is then removed unless
    ``keep_bag``). With ``profile`` (a node name; ``processes`` only) that
    node runs under cProfile, its profile written to
    ``profile_dir/<node>.prof`` when it stops.
    """
    import shutil

    from deap_msgs.msg import ActuatorState, ControllerState
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    with bench_graph(log_dir) as (group, domain):
        bag = group.log_dir / f'bag_{window}'
        observer = Observer('bench_observer', domain)
        try:
            qos = _record_qos()
            types = {'/load_cell/wrench': WrenchStamped,
                     '/controller/state': ControllerState, '/hv_amplifier/command': Float64,
                     '/hv_amplifier/voltage': Float64, '/sim/actuator_state': ActuatorState,
                     '/diagnostics': DiagnosticArray}
            recs = {topic: observer.record(t, topic, qos) for topic, t in types.items()}
            bench = _Bench(observer)
            procs = start_window(group, window, bag, profile, profile_dir)

            def alive() -> None:
                check_alive(group)
            startup_s = observer.spin_until(
                lambda: bench.armed and len(recs['/controller/state']) > 0
                and bench.setpoint_pub.get_subscription_count() >= 1
                and _recording_by(observer, '/load_cell/wrench', 'recorder'), 90.0,
                'the HV driver armed, the controller running and the recorder recording', alive=alive)
            # the bridge wire in the type the plant publishes (only arrivals are used)
            recs[BRIDGE] = observer.record(_published_type(observer, BRIDGE), BRIDGE, qos)
            disarmed_before = bench.disarmed
            bench.setpoint(approach_n)
            observer.spin_for(approach_s)
            bench.setpoint(hold_n)
            observer.spin_for(settle_s)
            alive()

            pids = {name: p.pid for name, p in procs.items()}
            pids['observer'] = os.getpid()
            cpu = CpuMeter(pids)
            load_at_start = os.getloadavg()[0]
            t_start_ns = time.time_ns()
            cpu.start()

            def every_second() -> None:
                cpu.sample()
                bench.setpoint(hold_n)  # as an experiment holds it: resumes the controller after a fault
            observer.spin_for(duration_s, every=every_second)
            cpu_result = cpu.stop()
            t_end_ns = time.time_ns()
            observer.spin_for(0.3)  # what was in flight at the end of the window
            alive()
            data = {'window': window, 'processes': list(procs),
                    't_start_ns': t_start_ns, 't_end_ns': t_end_ns, 'cpu': cpu_result,
                    'startup_s': startup_s, 'load_average_1min_at_start': load_at_start,
                    'load_average_1min_at_end': os.getloadavg()[0],
                    'hv_disarmed_during_run': bench.disarmed - disarmed_before,
                    'recordings': {topic: (list(r.arrival_ns), r.messages()) for topic, r in recs.items()},
                    'log_dir': str(group.log_dir)}
        finally:
            observer.close()
        # newest first, as the group would, but with time for the recorder to close its bag on a busy machine
        data['exit_codes'] = group.stop_all(timeout=STOP_TIMEOUT_S)
    data['recorder'] = recorder_counts(bag)  # the recorder has stopped: its bag is closed
    if data['recorder'] is None:
        print(f"  (no counts in the recorder's bag {bag}; exit codes {data['exit_codes']})")
    if keep_bag:
        data['recorder_bag'] = str(bag)
    else:
        shutil.rmtree(bag, ignore_errors=True)
    return data


def run_stages(stage_s: float, *, hold_n: float, log_dir: Path | None = None,
               say: Any = print) -> list[dict[str, Any]]:
    """CPU of each node as the graph grows: plant alone, + load_cell, + hv_amplifier, + controller.

    No observer subscriptions until the last stage, which adds the loop
    benchmark's own (reliable) subscriptions: their cost to the publishers.
    Each stage: ``stage_s`` seconds, after 2 s of settling.
    """
    from deap_msgs.msg import ActuatorState, ControllerState
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    stages: list[dict[str, Any]] = []
    with bench_graph(log_dir) as (group, domain):
        observer = Observer('bench_observer', domain)
        try:
            bench = _Bench(observer)
            procs: dict[str, Any] = {}

            def measure(label: str) -> None:
                observer.spin_for(2.0)
                check_alive(group)
                cpu = CpuMeter({**{n: p.pid for n, p in procs.items()}, 'observer': os.getpid()})
                load = os.getloadavg()[0]
                cpu.start()
                observer.spin_for(stage_s, every=cpu.sample)
                stages.append({'stage': label, 'cpu_pct': cpu.stop(), 'load_average_1min': load})
                say(f'  {label:38s} ' + ', '.join(f"{n} {c['mean_pct']:.1f}" for n, c in stages[-1]['cpu_pct'].items())
                    + f' %  (load {load:.2f})')

            procs['plant'] = start_node(group, 'plant')
            measure('plant alone')
            procs['load_cell'] = start_node(group, 'load_cell')
            measure('+ load_cell')
            procs['hv_amplifier'] = start_node(group, 'hv_amplifier')
            observer.spin_until(lambda: bench.armed, 60.0, 'the HV driver armed', alive=lambda: check_alive(group))
            measure('+ hv_amplifier (armed, no commands)')
            procs['force_controller'] = start_node(group, 'force_controller')
            observer.spin_until(lambda: bench.setpoint_pub.get_subscription_count() >= 1, 60.0,
                                'the controller', alive=lambda: check_alive(group))
            bench.setpoint(hold_n)
            measure(f'+ force_controller (holding {hold_n:g} N)')
            qos = _record_qos()
            for topic, t in {BRIDGE: _published_type(observer, BRIDGE), '/load_cell/wrench': WrenchStamped,
                             '/controller/state': ControllerState, '/hv_amplifier/command': Float64,
                             '/hv_amplifier/voltage': Float64, '/sim/actuator_state': ActuatorState}.items():
                observer.record(t, topic, qos)
            measure('+ the observer\'s recordings')
        finally:
            observer.close()
    return stages


def print_profile(path: Path, top: int = 25) -> list[str]:
    """The ``top`` entries of a cProfile file by own time, as printed lines."""
    import io
    import pstats
    buf = io.StringIO()
    pstats.Stats(str(path), stream=buf).strip_dirs().sort_stats('tottime').print_stats(top)
    text = buf.getvalue()
    print(text)
    return text.splitlines()


def _stamp_ns(header: Any) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _jitter(times_ns: list[int]) -> dict[str, Any]:
    import numpy as np
    t = np.asarray(times_ns, dtype=np.int64)
    if t.size < 2:
        return {'intervals_ms': summary([]), 'abs_deviation_ms': summary([])}
    d_ms = np.diff(t) * 1e-6
    return {'intervals_ms': summary(d_ms, (1.0, 50.0, 99.0)),
            'abs_deviation_ms': summary(np.abs(d_ms - PERIOD_NS * 1e-6)),
            'intervals_over_1_5_ms': int(np.count_nonzero(d_ms > 1.5)),
            'intervals_over_5_ms': int(np.count_nonzero(d_ms > 5.0))}


def _load_cell_counters(diag: tuple[list[int], list[Any]], window: list[int], wrenches: list[Any],
                        bridge_arrivals_ns: list[int]) -> dict[str, Any]:
    """The load cell's own counters between its first and last /diagnostics of the window.

    ``samples`` (accepted and published) and ``received`` (bridge samples from
    the plant) against the wrenches the observer got with stamps in the same
    interval (exact: a sample is counted before it is stamped, on the node's
    one thread) and the bridge samples that arrived here in it: that
    difference is a loss *or* the samples the load cell had not yet taken
    when it sent its last report (its backlog), so it bounds the loss.
    """
    _arrivals, msgs = diag
    points = []
    for i in window:
        for status in msgs[i].status:
            if status.name == 'load_cell':
                kv = {v.key: v.value for v in status.values}
                if 'samples' in kv and 'received' in kv:
                    points.append((_stamp_ns(msgs[i].header), int(kv['samples']), int(kv['received']),
                                   int(kv.get('dropped', 0))))
    if len(points) < 2:
        return {'reports': len(points)}
    (s0, n0, r0, d0), (s1, n1, r1, d1) = points[0], points[-1]
    seen = sum(1 for m in wrenches if s0 < _stamp_ns(m.header) <= s1)
    bridge_seen = sum(1 for a in bridge_arrivals_ns if s0 < a <= s1)
    return {'reports': len(points), 'interval_s': (s1 - s0) * 1e-9,
            'bridge_received_by_load_cell': r1 - r0, 'bridge_seen_by_observer': bridge_seen,
            'published': n1 - n0, 'dropped_by_logic': d1 - d0, 'wrenches_seen_by_observer': seen,
            'bridge_seen_minus_received': bridge_seen - (r1 - r0),
            'lost_in_load_cell': (r1 - r0) - (n1 - n0),
            'lost_load_cell_to_observer': (n1 - n0) - seen}


def pair_commands(states: list[Any], commands: list[Any], search: int = 50, *,
                  state_arrivals_ns: list[int] | None = None, command_arrivals_ns: list[int] | None = None,
                  resync_slack_ns: int = 1_000_000_000) -> tuple[list[tuple[int, int]], int]:
    """Pair state i with the command the controller published just before it.

    In order, each pair checked by value (``state.command_v == command.data``,
    NaN equal to NaN); a state whose command is not among the next ``search``
    unpaired commands stays unpaired. Returns ``(pairs, unpaired_states)``.

    With the arrival times of both (in order), a state not paired so is looked
    for further on among the commands that arrived no later than
    ``resync_slack_ns`` after it: the first equal one. That re-synchronises
    the pairing after a burst of more than ``search`` states that never
    reached the observer while their commands did (a reliable publisher
    keeping 100 samples drops the oldest while a stalled subscriber does not
    acknowledge them), which would otherwise leave every later state unpaired.
    """
    import bisect
    resync = state_arrivals_ns is not None and command_arrivals_ns is not None

    def equal(c: float, v: float) -> bool:
        return c == v or (math.isnan(c) and math.isnan(v))

    pairs, unpaired, j = [], 0, 0
    for i, s in enumerate(states):
        v = s.command_v
        found = next((k for k in range(j, min(j + search, len(commands))) if equal(commands[k].data, v)), None)
        if found is None and resync:
            end = bisect.bisect_right(command_arrivals_ns, state_arrivals_ns[i] + resync_slack_ns)
            found = next((k for k in range(j + search, end) if equal(commands[k].data, v)), None)
        if found is None:
            unpaired += 1
        else:
            pairs.append((i, found))
            j = found + 1
    return pairs, unpaired


def analyse(data: dict[str, Any], floor: dict[str, Any] | None) -> dict[str, Any]:
    """The loop's figures from the raw data of :func:`run_loop` (and the floor, if measured)."""
    import numpy as np
    t0, t1 = data['t_start_ns'], data['t_end_ns']
    window_s = (t1 - t0) * 1e-9
    rec = data['recordings']

    def in_window(topic: str) -> list[int]:
        arrivals = rec[topic][0]
        return [i for i, a in enumerate(arrivals) if t0 <= a <= t1]

    idx = {topic: in_window(topic) for topic in rec}
    counts = {topic: len(ix) for topic, ix in idx.items()}
    loss_vs_rate = {topic: {'received': counts[topic], 'expected': TOPIC_RATES_HZ[topic] * window_s,
                            'missing': TOPIC_RATES_HZ[topic] * window_s - counts[topic]}
                    for topic in rec if topic in TOPIC_RATES_HZ}

    # --- chain: plant steps -> wrenches -> states -> commands
    w_arr, w_msgs = rec['/load_cell/wrench']
    s_arr, s_msgs = rec['/controller/state']
    c_arr, c_msgs = rec['/hv_amplifier/command']
    w_stamps = [_stamp_ns(w_msgs[i].header) for i in idx['/load_cell/wrench']]
    state_stamps = {_stamp_ns(m.header) for m in s_msgs}
    wrench_without_state = sum(1 for s in w_stamps if s not in state_stamps)
    all_wrench_stamps = {_stamp_ns(m.header) for m in w_msgs}
    states_in_window = idx['/controller/state']
    states_not_from_wrench = sum(1 for i in states_in_window
                                 if _stamp_ns(s_msgs[i].header) not in all_wrench_stamps)

    pairs, unpaired_states = pair_commands(s_msgs, c_msgs, state_arrivals_ns=s_arr, command_arrivals_ns=c_arr)
    latency_ms, state_after_command_ms = [], []
    paired_in_window = 0
    for i, k in pairs:
        if t0 <= c_arr[k] <= t1:
            paired_in_window += 1
            if _stamp_ns(s_msgs[i].header) in all_wrench_stamps:
                latency_ms.append((c_arr[k] - _stamp_ns(s_msgs[i].header)) * 1e-6)
                state_after_command_ms.append((s_arr[i] - c_arr[k]) * 1e-6)
    paired_states = {i for i, _ in pairs}
    unpaired_in_window = sum(1 for i in states_in_window if i not in paired_states)
    wrench_hop_ms = [(w_arr[i] - _stamp_ns(w_msgs[i].header)) * 1e-6 for i in idx['/load_cell/wrench']]

    load_cell_view = _load_cell_counters(rec['/diagnostics'], idx['/diagnostics'], w_msgs,
                                         rec['/sim/load_cell_bridge_v'][0])
    forces = np.array([s_msgs[i].measured_force_n for i in states_in_window])
    faults = sum(1 for i in states_in_window if s_msgs[i].fault)
    fault_flags = [bool(s_msgs[i].fault) for i in states_in_window]
    fault_episodes = sum(1 for a, b in zip([False] + fault_flags, fault_flags) if b and not a)
    latency = summary(latency_ms, (50.0, 90.0, 99.0, 99.9))
    chain = {
        'plant_steps': counts['/sim/load_cell_bridge_v'],
        'plant_steps_expected': RATE_HZ * window_s,
        'plant_real_time_ratio': counts['/sim/load_cell_bridge_v'] / (RATE_HZ * window_s),
        'wrench_lost_vs_plant_steps': counts['/sim/load_cell_bridge_v'] - counts['/load_cell/wrench'],
        'wrench_without_controller_state': wrench_without_state,
        'controller_states_not_from_a_wrench': states_not_from_wrench,
        'states_without_command': unpaired_in_window,
        'commands_paired': paired_in_window,
        'load_cell_diagnostics': load_cell_view,
        'note': 'plant -> wrench is a count difference over the window (exact to +-1 at the edges); '
                'wrench -> state is matched by stamp (exact); state -> command by order and value',
    }
    out: dict[str, Any] = {
        'window_s': window_s,
        'startup_s': data['startup_s'],
        'load_average_1min': {'start': data['load_average_1min_at_start'],
                              'end': data['load_average_1min_at_end']},
        'hold': {'measured_force_mean_n': float(np.nanmean(forces)) if np.isfinite(forces).any() else math.nan,
                 'measured_force_std_n': float(np.nanstd(forces)) if np.isfinite(forces).any() else math.nan,
                 'controller_fault_states': faults,
                 'controller_fault_episodes': fault_episodes,
                 'hv_disarmed_during_run': data['hv_disarmed_during_run']},
        'sensor_to_command_latency_ms': latency,
        'state_after_command_ms': summary(state_after_command_ms),
        'wrench_stamp_to_observer_ms': summary(wrench_hop_ms),
        'pairing': {'states': len(s_msgs), 'commands': len(c_msgs), 'pairs': len(pairs),
                    'unpaired_states': unpaired_states},
        'jitter': {'wrench_stamps': _jitter(w_stamps),
                   'wrench_arrivals': _jitter([w_arr[i] for i in idx['/load_cell/wrench']]),
                   'plant_bridge_arrivals': _jitter([rec['/sim/load_cell_bridge_v'][0][i]
                                                     for i in idx['/sim/load_cell_bridge_v']])},
        'loss_vs_rate': loss_vs_rate,
        'chain': chain,
        'cpu_pct': data['cpu'],
        'log_dir': data['log_dir'],
    }
    out['window'] = data['window']
    out['runs'] = WINDOWS[data['window']]
    out['exit_codes'] = data.get('exit_codes')
    out['largest_loop_gap_ms'] = _largest_gap(out['jitter'])
    out['cpu_summary'] = _cpu_summary(data['window'], data['cpu'])
    out['recorder'] = _recorder_view(data.get('recorder'))
    if 'recorder_bag' in data:
        out['recorder_bag'] = data['recorder_bag']
    if floor is not None:
        two_hop = floor['round_trip_ms']
        one_hop = floor['half_round_trip_ms']
        out['ratio_to_floor'] = {
            'p50_vs_round_trip': latency['p50'] / two_hop['p50'],
            'p99_vs_round_trip': latency['p99'] / two_hop['p99'],
            'max_vs_round_trip': latency['max'] / two_hop['max'],
            'p50_vs_half_round_trip': latency['p50'] / one_hop['p50'],
            'p99_vs_half_round_trip': latency['p99'] / one_hop['p99'],
            'p99_vs_one_way_ping': latency['p99'] / floor['one_way_ping_ms']['p99'],
            'note': 'the loop path has the two hops of the floor\'s round trip (load_cell -> controller '
                    '-> subscriber) plus the plant -> load_cell wire when the sample is stamped by the plant; '
                    'a one-hop floor puts any two-hop path at >= 2x',
        }
    out['targets'] = loop_targets(out)
    return out


def _largest_gap(jitter: dict[str, Any]) -> dict[str, float]:
    """The largest interval between consecutive /load_cell/wrench stamps, and arrivals, in the window [ms]."""
    stamps = jitter['wrench_stamps']['intervals_ms']['max']
    arrivals = jitter['wrench_arrivals']['intervals_ms']['max']
    return {'wrench_stamps': stamps, 'wrench_arrivals': arrivals,
            'max': max(stamps, arrivals) if math.isfinite(stamps) and math.isfinite(arrivals) else math.nan}


def _cpu_summary(window: str, cpu: dict[str, dict[str, float]]) -> dict[str, Any]:
    """The whole graph's CPU (every process but the observer) and the simulated bench's, in % of a core.

    Simulated bench: the sum of plant, load_cell and hv_amplifier processes, or
    the ``bench`` process when it runs only those (``composed_sim``); for
    ``composed`` it comes from the ``composed_sim`` window
    (:func:`attach_simulated_bench`).
    """
    graph = [n for n in cpu if n != 'observer']
    out: dict[str, Any] = {'graph_processes': graph,
                           'graph_total_pct': sum(cpu[n]['mean_pct'] for n in graph),
                           'simulated_bench_pct': None, 'simulated_bench_from': None}
    if all(n in cpu for n in SIM_BENCH_NODES):
        out['simulated_bench_pct'] = sum(cpu[n]['mean_pct'] for n in SIM_BENCH_NODES)
        out['simulated_bench_from'] = 'the sum of the plant, load_cell and hv_amplifier processes'
    elif window == 'composed_sim' and 'bench' in cpu:
        out['simulated_bench_pct'] = cpu['bench']['mean_pct']
        out['simulated_bench_from'] = 'the `bench` process (plant, load_cell, hv_amplifier)'
    return out


def _recorder_view(stats: dict[str, Any] | None) -> dict[str, Any] | None:
    """The recorder's own counts (its whole run): received and lost per topic, and the totals."""
    if not stats:
        return None
    return {'duration_s': stats.get('duration_s'), 'received_total': stats.get('received_total'),
            'lost_total': stats.get('lost_total'),
            'topics': {t: {'received': v.get('received'), 'lost': v.get('lost'),
                           'incompatible': v.get('incompatible')}
                       for t, v in (stats.get('topics') or {}).items()},
            'topics_not_found': stats.get('topics_not_found', []),
            'note': "the recorder's whole run (start to stop), not only the window; lost = DDS SAMPLE_LOST"}


def attach_simulated_bench(composed: dict[str, Any], sim_window: dict[str, Any]) -> None:
    """Give ``composed`` the simulated bench's CPU measured in the ``composed_sim`` window; redo its targets."""
    c = sim_window['cpu_summary']
    composed['cpu_summary']['simulated_bench_pct'] = c['simulated_bench_pct']
    composed['cpu_summary']['simulated_bench_from'] = (
        f"the `bench` process of the composed_sim window ({sim_window['window_s']:.1f} s): "
        '`bench` without --controller/--recorder, force_controller and recorder as processes')
    composed['targets'] = loop_targets(composed)


def _target(figure: str, value: float | None, fmt: str, target: str, met: bool | None,
            **detail: Any) -> dict[str, Any]:
    """One target as the JSON holds it and ``bench/common.py targets`` prints it (``met`` None: a figure)."""
    if value is not None and not math.isfinite(value):
        met = None if met is None else False
    return {'figure': figure, 'value': value, 'fmt': fmt, 'target': target, 'met': met, **detail}


def loop_targets(r: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The targets of bench/README.md for one window's figures (:func:`analyse`)."""
    chain, window = r['chain'], r['window']
    lost = (max(0, chain['wrench_lost_vs_plant_steps'] - 1) + chain['wrench_without_controller_state']
            + chain['states_without_command'])
    missing = r['loss_vs_rate']['/load_cell/wrench']['missing']
    targets = {
        'no_sample_lost': _target('samples lost along the chain', lost, '{:.0f}', '0', lost == 0,
                                  note='plant steps -> wrenches (+-1) -> states -> commands'),
        'wrench_at_full_rate': _target('/load_cell/wrench missing vs 1 kHz', missing, '{:.0f}', '0 (+-1)',
                                       missing <= 1.0),
    }
    rec = r.get('recorder')
    if rec is not None and rec.get('lost_total') is not None:
        targets['recorder_lost_nothing'] = _target("samples lost by the recorder (its run)",
                                                   float(rec['lost_total']), '{:.0f}', '0',
                                                   rec['lost_total'] == 0)
    lat = r['sensor_to_command_latency_ms']
    targets['p99_latency'] = _target('p99 sensor-to-command latency', lat['p99'], '{:.3f} ms', '(figure)', None)
    ratio = nested_get(r, 'ratio_to_floor', 'p99_vs_round_trip')
    targets['p99_latency_within_1_5x_floor'] = _target(
        'p99 latency / floor (two-hop round trip)', ratio, '{:.2f}x', f'<= {MAX_LATENCY_RATIO:g}x',
        None if ratio is None else ratio <= MAX_LATENCY_RATIO,
        ratio_vs_half_round_trip=nested_get(r, 'ratio_to_floor', 'p99_vs_half_round_trip'))
    gap = r['largest_loop_gap_ms']
    targets['largest_loop_gap_under_20ms'] = _target(
        'largest loop gap (/load_cell/wrench stamps, arrivals)', gap['max'], '{:.1f} ms',
        f'< {MAX_LOOP_GAP_MS:g} ms', gap['max'] < MAX_LOOP_GAP_MS,
        wrench_stamps_ms=gap['wrench_stamps'], wrench_arrivals_ms=gap['wrench_arrivals'])
    cpu = r['cpu_summary']
    total = cpu['graph_total_pct']
    targets['whole_graph_cpu_within_120pct'] = _target(
        f"CPU of the whole graph ({len(cpu['graph_processes'])} process"
        f"{'es' if len(cpu['graph_processes']) != 1 else ''})", total, '{:.0f} % of a core',
        f'<= {MAX_GRAPH_CPU_PCT:g} %', total <= MAX_GRAPH_CPU_PCT)
    sim = cpu['simulated_bench_pct']
    targets['simulated_bench_cpu_within_60pct'] = _target(
        'CPU of the simulated bench (plant, load_cell, hv_amplifier)', sim, '{:.0f} % of a core',
        f'<= {MAX_SIM_BENCH_CPU_PCT:g} %' if window == 'composed' else f'(composed: <= {MAX_SIM_BENCH_CPU_PCT:g} %)',
        (None if sim is None else sim <= MAX_SIM_BENCH_CPU_PCT) if window == 'composed' else None,
        measured_as=cpu['simulated_bench_from'])
    if window == 'processes':
        per_node = {n: r['cpu_pct'][n]['mean_pct'] for n in NODES if n in r['cpu_pct']}
        busiest = max(per_node, key=per_node.get) if per_node else None
        targets['node_cpu_under_30pct'] = _target(
            f'CPU of the busiest node process ({busiest})', per_node.get(busiest) if busiest else None,
            '{:.1f} % of a core', f'< {MAX_NODE_CPU_PCT:g} %',
            all(v < MAX_NODE_CPU_PCT for v in per_node.values()), mean_pct=per_node)
    return targets


def print_loop(r: dict[str, Any]) -> None:
    la = r['load_average_1min']
    print(f"closed loop [{r['window']}: {r['runs']}]")
    print(f"  over {r['window_s']:.1f} s (load average {la['start']:.2f} -> {la['end']:.2f}), "
          f"holding {r['hold']['measured_force_mean_n']:.4f} N "
          f"(std {r['hold']['measured_force_std_n'] * 1e3:.2f} mN; controller faults "
          f"{r['hold']['controller_fault_episodes']}x, {r['hold']['controller_fault_states']} states in fault; "
          f"HV disarmed {r['hold']['hv_disarmed_during_run']}x):")
    lat = r['sensor_to_command_latency_ms']
    print(f"  sensor-to-command latency    {fmt_ms(lat)} (p99.9 {lat['p99.9']:.3f}, n {lat['n']})")
    print(f"  wrench stamp -> observer     {fmt_ms(r['wrench_stamp_to_observer_ms'])}")
    print(f"  state after its command      {fmt_ms(r['state_after_command_ms'])}")
    if 'ratio_to_floor' in r:
        f = r['ratio_to_floor']
        print(f"  ratio to the floor           p50 {f['p50_vs_round_trip']:.2f}x / p99 {f['p99_vs_round_trip']:.2f}x"
              f" / max {f['max_vs_round_trip']:.2f}x the round trip; p99 {f['p99_vs_half_round_trip']:.2f}x half of it")
    for name, j in r['jitter'].items():
        d = j['abs_deviation_ms']
        print(f"  jitter {name:22s} |interval - 1 ms| {fmt_ms(d)}; "
              f"{j.get('intervals_over_1_5_ms', 0)} intervals > 1.5 ms, {j.get('intervals_over_5_ms', 0)} > 5 ms")
    g = r['largest_loop_gap_ms']
    print(f"  largest loop gap             {g['wrench_stamps']:.2f} ms between wrench stamps, "
          f"{g['wrench_arrivals']:.2f} ms between their arrivals here")
    c = r['chain']
    print(f"  plant ticks (bridge samples) {c['plant_steps']} of {c['plant_steps_expected']:.0f} "
          f"({100 * c['plant_real_time_ratio']:.2f} % of the rate); lost: wrench vs ticks "
          f"{c['wrench_lost_vs_plant_steps']}, wrench without state {c['wrench_without_controller_state']}, "
          f"state without command {c['states_without_command']}")
    lc = c['load_cell_diagnostics']
    if 'published' in lc:
        print(f"  load cell's own counters over {lc['interval_s']:.1f} s: {lc['bridge_received_by_load_cell']} "
              f"received ({lc['bridge_seen_by_observer']} bridge samples arrived here: loss or backlog), "
              f"{lc['published']} published, {lc['wrenches_seen_by_observer']} of them seen here")
    for topic, v in r['loss_vs_rate'].items():
        print(f"  {topic:26s} {v['received']:6d} received, {v['expected']:8.0f} expected at the rate, "
              f"{v['missing']:5.0f} missing")
    rec = r.get('recorder')
    if rec:
        print(f"  recorder's own counts over its {rec['duration_s'] or 0:.1f} s: {rec['received_total']} received, "
              f"{rec['lost_total']} lost" + ''.join(f"; {t} {v['lost']}" for t, v in rec['topics'].items()
                                                     if v.get('lost')))
    print('  CPU % of one core (mean / busiest second): ' + ', '.join(
        f"{n} {c['mean_pct']:.1f}/{c['peak_pct']:.0f}" for n, c in r['cpu_pct'].items()))
    cs = r['cpu_summary']
    sim = cs['simulated_bench_pct']
    print(f"  CPU of the whole graph {cs['graph_total_pct']:.1f} %; simulated bench "
          + (f"{sim:.1f} % ({cs['simulated_bench_from']})" if sim is not None else 'not measured here'))
    print_window_targets(r)


def print_window_targets(r: dict[str, Any]) -> None:
    """``target <figure>: <value> (<target>) met|MISSED`` for each target of one window."""
    for t in r['targets'].values():
        value = 'not measured' if t['value'] is None else t['fmt'].format(t['value'])
        verdict = '-' if t['met'] is None else ('met' if t['met'] else 'MISSED')
        print(f"  target {t['figure']}: {value} ({t['target']}) {verdict}")


def print_comparison(arrangements: dict[str, dict[str, Any]]) -> None:
    """The arrangements side by side: loss, latency (and its ratio to the floor), loop gap, CPU."""
    names = list(arrangements)

    def cell(r: dict[str, Any], key: str) -> str:
        t = r['targets'].get(key)
        if t is None:
            return ''
        value = 'n/a' if t['value'] is None else t['fmt'].format(t['value'])
        return value + ('' if t['met'] is None else (' met' if t['met'] else ' MISSED'))

    def lat(r: dict[str, Any], k: str) -> str:
        v = r['sensor_to_command_latency_ms'][k]
        f = nested_get(r, 'ratio_to_floor', f'{k}_vs_round_trip')
        return f'{v:.3f} ms' + ('' if f is None else f' ({f:.2f}x)')

    rows = [('samples lost along the chain', lambda r: cell(r, 'no_sample_lost')),
            ('/load_cell/wrench missing', lambda r: cell(r, 'wrench_at_full_rate')),
            ('lost by the recorder (its run)', lambda r: cell(r, 'recorder_lost_nothing')),
            ('latency p50 (x floor)', lambda r: lat(r, 'p50')),
            ('latency p99 (x floor)', lambda r: lat(r, 'p99')),
            ('latency max (x floor)', lambda r: lat(r, 'max')),
            ('p99 target (<= 1.5x)', lambda r: cell(r, 'p99_latency_within_1_5x_floor')),
            ('largest gap, stamps', lambda r: f"{r['largest_loop_gap_ms']['wrench_stamps']:.1f} ms"),
            ('largest gap, arrivals', lambda r: f"{r['largest_loop_gap_ms']['wrench_arrivals']:.1f} ms"),
            ('gap target (< 20 ms)', lambda r: cell(r, 'largest_loop_gap_under_20ms')),
            ('CPU per process [%]', lambda r: ', '.join(f"{n} {c['mean_pct']:.0f}" for n, c in r['cpu_pct'].items()
                                                       if n != 'observer')),
            ('CPU observer [%]', lambda r: f"{r['cpu_pct'].get('observer', {}).get('mean_pct', math.nan):.0f}"),
            ('CPU whole graph (<= 120 %)', lambda r: cell(r, 'whole_graph_cpu_within_120pct')),
            ('CPU simulated bench (<= 60 %)', lambda r: cell(r, 'simulated_bench_cpu_within_60pct'))]
    table = [('', *names)] + [(label, *(fn(arrangements[n]) for n in names)) for label, fn in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    print('arrangements side by side (latency ratios to the floor\'s round trip):')
    for row in table:
        print('  ' + '  '.join(c.ljust(w) for c, w in zip(row, widths)).rstrip())


def run_arrangements(chosen: list[str], args: argparse.Namespace, floor: dict[str, Any] | None,
                     sim_s: float, profile_dir: Path | None) -> dict[str, dict[str, Any]]:
    """Measure each arrangement in ``chosen`` (and ``composed_sim`` after ``composed``); the analyses."""
    def window(name: str, duration_s: float) -> dict[str, Any]:
        print(f'[{name}] {WINDOWS[name]}: {duration_s:g} s (load average {os.getloadavg()[0]:.2f})', flush=True)
        data = run_loop(duration_s, approach_n=args.approach_n, hold_n=args.setpoint_n,
                        approach_s=args.approach_s, settle_s=args.settle_s, window=name,
                        log_dir=args.log_dir / name if args.log_dir else None,
                        profile=args.profile if name == 'processes' else None, profile_dir=profile_dir,
                        keep_bag=args.keep_bags)
        r = analyse(data, floor)
        r['setpoints_n'] = {'approach': args.approach_n, 'hold': args.setpoint_n}
        return r

    out: dict[str, dict[str, Any]] = {}
    for name in chosen:
        out[name] = window(name, args.duration)
        if name == 'composed' and sim_s > 0:
            sim = window('composed_sim', sim_s)
            print_loop(sim)
            attach_simulated_bench(out[name], sim)
            out[name]['simulated_bench_window'] = sim
        print_loop(out[name])
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    p.add_argument('--duration', type=float, default=60.0, help='measured seconds of the loop (default 60)')
    p.add_argument('--floor-duration', type=float, default=20.0, help='seconds of the ping-pong floor (default 20)')
    p.add_argument('--approach-n', type=float, default=4.3, help='first set point (default 4.3 N)')
    p.add_argument('--setpoint-n', type=float, default=4.0, help='held set point (default 4.0 N)')
    p.add_argument('--approach-s', type=float, default=3.0, help='seconds at the first set point (default 3)')
    p.add_argument('--settle-s', type=float, default=2.0, help='seconds at the held set point before '
                   'measuring (default 2)')
    p.add_argument('--no-batch', action='store_true', help='skip the batch staircase')
    p.add_argument('--no-floor', action='store_true', help='skip the ping-pong floor')
    p.add_argument('--no-loop', action='store_true', help='skip the ROS graph')
    p.add_argument('--arrangement', choices=(*ARRANGEMENTS, 'both'), default='both',
                   help='the graph as one process per node, as the composed bench, or both, one after '
                        'the other (default both)')
    p.add_argument('--sim-bench-duration', type=float, default=None, metavar='SECONDS',
                   help="seconds of the composed_sim window that measures the composed simulated bench's "
                        'CPU (default: --duration, at most 20; 0 = skip)')
    p.add_argument('--thread-priority', type=int, default=0, metavar='N',
                   help='SCHED_FIFO priority of the loop nodes (thread_priority; the recorder 10 '
                        'lower), as on a lab PC; default 0, the normal scheduler')
    p.add_argument('--keep-bags', action='store_true', help="keep the recorder's bags (in the log folder)")
    p.add_argument('--wait-load', type=float, default=None, metavar='LOAD',
                   help='first wait (up to --wait-max-s) until the 1-minute load average is below LOAD')
    p.add_argument('--wait-max-s', type=float, default=2400.0)
    p.add_argument('--stages', type=float, default=None, metavar='SECONDS',
                   help='instead: CPU of each node as the graph grows, SECONDS per stage')
    p.add_argument('--profile', choices=sorted(NODE_SPECS), default=None,
                   help='run this node under cProfile, in the processes arrangement only (the figures '
                        'of such a run are not for reporting); the profile goes to '
                        'bench/results/profiles/<node>.prof')
    p.add_argument('--log-dir', type=Path, default=None, help="the nodes' logs (default a folder in /tmp)")
    p.add_argument('--out', type=Path, default=None, help='JSON output (default bench/results/closed_loop_latency.json)')
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['--profile-child']:  # a node started by start_node(profile_dir=...)
        return profile_child(Path(argv[1]), argv[2], argv[3:])
    args = p.parse_args(argv)
    if args.duration <= 0 or args.floor_duration <= 0:
        p.error('--duration and --floor-duration must be > 0')
    if args.sim_bench_duration is not None and args.sim_bench_duration < 0:
        p.error('--sim-bench-duration must be >= 0')
    if not 0 <= args.thread_priority <= 99:
        p.error('--thread-priority must be 0-99')
    global THREAD_PRIORITY
    THREAD_PRIORITY = args.thread_priority

    result: dict[str, Any] = {'rate_hz': RATE_HZ,
                              'scheduling': (f'SCHED_FIFO {THREAD_PRIORITY} for the loop nodes, '
                                             f'{max(THREAD_PRIORITY - 10, 1)} for the recorder'
                                             if THREAD_PRIORITY else 'the normal scheduler'),
                              'targets_spec': {'lost_samples': 0, 'p99_latency_ratio_max': MAX_LATENCY_RATIO,
                                               'largest_loop_gap_ms_max': MAX_LOOP_GAP_MS,
                                               'composed_simulated_bench_cpu_pct_max': MAX_SIM_BENCH_CPU_PCT,
                                               'whole_graph_cpu_pct_max': MAX_GRAPH_CPU_PCT,
                                               'node_cpu_pct_max (processes)': MAX_NODE_CPU_PCT}}
    if not args.no_batch:
        result['batch_staircase'] = batch_staircase()
        print_batch(result['batch_staircase'])
    if args.wait_load is not None:
        result['load_average_1min_before_waiting'] = os.getloadavg()[0]
        wait_for_quiet_machine(args.wait_load, max_wait_s=args.wait_max_s)
    floor = None
    if not args.no_floor:
        from ping_pong_floor import print_floor, run_floor
        floor = run_floor(args.floor_duration, RATE_HZ, log_dir=args.log_dir / 'floor' if args.log_dir else None)
        result['floor'] = floor
        print_floor(floor)
    name = 'closed_loop_latency'
    if args.stages is not None:
        print(f'CPU % of one core per node as the graph grows ({args.stages:g} s per stage):')
        result['stages'] = run_stages(args.stages, hold_n=args.setpoint_n,
                                      log_dir=args.log_dir / 'stages' if args.log_dir else None)
        name = 'closed_loop_cpu_stages'
    elif not args.no_loop:
        profile_dir = RESULTS_DIR / 'profiles' if args.profile else None
        chosen = ['processes'] if args.profile else (
            list(ARRANGEMENTS) if args.arrangement == 'both' else [args.arrangement])
        sim_s = min(args.duration, 20.0) if args.sim_bench_duration is None else args.sim_bench_duration
        result['arrangements'] = run_arrangements(chosen, args, floor, sim_s, profile_dir)
        if len(result['arrangements']) > 1:
            print_comparison(result['arrangements'])
        if args.profile:
            name = f'closed_loop_profile_{args.profile}'
            prof = profile_dir / f'{args.profile}.prof'
            if prof.is_file():
                print(f'profile of {args.profile} ({prof}), by own time:')
                result['profile'] = {'node': args.profile, 'path': str(prof), 'top': print_profile(prof)}
            else:
                print(f'no profile written at {prof}')
    print(f'wrote {write_result(name, result, args.out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
