"""The closed-loop benchmark's graph: start a window's processes, hold the set point, record the window.

Part of ``bench/closed_loop_latency.py`` (its method is there and in
``bench/README.md``). A **window** (:data:`WINDOWS`) is one arrangement of the
graph, started with :class:`deap_bench.starter.BenchStarter` on a leased
``ROS_DOMAIN_ID``: ``processes`` (one process per node), ``composed``
(``ros2 run deap_bench bench --controller --recorder``) or ``composed_sim``
(``bench`` alone, the controller and the recorder their own). :func:`run_loop`
runs one window and returns its raw data as a :class:`LoopData`;
:func:`run_stages` measures each node's CPU as the graph grows;
:func:`profile_child` runs a node under cProfile.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import CpuMeter, bench_observer

from deap_bench.observer import Observer, Recording
from deap_bench.processes import NodeProcess, ros_args
from deap_bench.starter import NODES as NODE_SPECS
from deap_bench.starter import SIM_BENCH_NODES, BenchConfig, BenchStarter, NodeConfig, controller_params_file

#: The loop's nodes, in the order ``processes`` starts them.
NODES = ('plant', 'load_cell', 'hv_amplifier', 'force_controller', 'recorder')
#: The plant's bridge wire (its type, Float64 or deap_msgs/WireSample, is taken from the plant).
BRIDGE = '/sim/load_cell_bridge_v'
#: Seconds each stop stage (SIGINT, SIGTERM) waits: the recorder drains and closes its bag.
STOP_TIMEOUT_S = 15.0
#: The arrangements of ``--arrangement`` (``composed`` adds the ``composed_sim`` window).
ARRANGEMENTS = ('processes', 'composed')
#: What each measured window runs (for the JSON and the printout).
WINDOWS = {
    'processes': 'plant, load_cell, hv_amplifier, force_controller, recorder: one process each',
    'composed': '`bench --controller --recorder`: the five nodes in one process, one EventsExecutor',
    'composed_sim': '`bench` (plant, load_cell, hv_amplifier) in one process, force_controller and '
                    'recorder each their own: the CPU of `bench` is the composed simulated bench',
}
#: The script whose ``--profile-child`` runs a profiled node (:func:`profile_child`).
PROFILE_SCRIPT = Path(__file__).resolve().parent / 'closed_loop_latency.py'


def _record_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def node_config(name: str, thread_priority: int = 0, params: dict[str, Any] | None = None) -> NodeConfig:
    """How the loop starts node ``name``: the HV driver armed by itself, the controller with its
    installed YAML, ``thread_priority`` (SCHED_FIFO, the recorder 10 lower; 0 = the normal
    scheduler), then ``params`` (the recorder's ``bag``)."""
    own: dict[str, Any] = {'auto_activate': True} if name == 'hv_amplifier' else {}
    if thread_priority:
        own['thread_priority'] = max(thread_priority - 10, 1) if name == 'recorder' else thread_priority
    return NodeConfig({**own, **(params or {})},
                      params_file=controller_params_file() if name == 'force_controller' else None)


def start_node(starter: BenchStarter, name: str, *, thread_priority: int = 0, profile_dir: Path | None = None,
               params: dict[str, Any] | None = None) -> NodeProcess:
    """Start node ``name`` as ``ros2 run`` does, or profiled (:func:`profile_child`) into ``profile_dir``."""
    config = node_config(name, thread_priority, params)
    if profile_dir is None:
        return starter.start_node(name, config)
    profile_dir.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, str(PROFILE_SCRIPT), '--profile-child', str(profile_dir / f'{name}.prof'),
            NODE_SPECS[name].module, *ros_args(params=config.params, params_file=config.params_file)]
    return starter.start(argv, name=name)


def start_bench(starter: BenchStarter, *, controller: bool, bag: Path | None, thread_priority: int = 0) -> NodeProcess:
    """Start the composed bench, ``ros2 run deap_bench bench [--controller] [--recorder]``.

    With ``bag`` the recorder runs in it too, writing there; with
    ``controller`` the controller, with its installed YAML. One process: it
    runs at the highest of its nodes' priorities.
    """
    nodes = {name: node_config(name, thread_priority) for name in SIM_BENCH_NODES}
    if controller:
        nodes['force_controller'] = node_config('force_controller', thread_priority)
    if bag is not None:
        nodes['recorder'] = node_config('recorder', thread_priority, {'bag': str(bag)})
    return starter.start_bench(BenchConfig(composed=True, controller=controller, recorder=bag is not None,
                                           nodes=nodes))['plant']


def start_window(starter: BenchStarter, window: str, bag: Path, *, thread_priority: int = 0,
                 profile: str | None = None, profile_dir: Path | None = None) -> dict[str, NodeProcess]:
    """Start the processes of ``window`` (:data:`WINDOWS`); ``{process name: NodeProcess}``.

    The recorder, wherever it runs, writes its bag to ``bag`` (a new folder).
    """
    def node(name: str, profiled: bool = False) -> NodeProcess:
        return start_node(starter, name, thread_priority=thread_priority,
                          profile_dir=profile_dir if profiled else None,
                          params={'bag': str(bag)} if name == 'recorder' else None)
    if window == 'processes':
        return {name: node(name, name == profile) for name in NODES}
    if window == 'composed':
        return {'bench': start_bench(starter, controller=True, bag=bag, thread_priority=thread_priority)}
    if window == 'composed_sim':
        return {'bench': start_bench(starter, controller=False, bag=None, thread_priority=thread_priority),
                'force_controller': node('force_controller'), 'recorder': node('recorder')}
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


@dataclass
class LoopData:
    """The raw data of one window (:func:`run_loop`), for ``loop_analysis.analyse``."""

    window: str
    processes: list[str]
    t_start_ns: int
    t_end_ns: int
    cpu: dict[str, dict[str, float]]
    startup_s: float
    load_average_1min_at_start: float
    load_average_1min_at_end: float
    hv_disarmed_during_run: int
    #: per topic: (arrival times [ns], deserialised messages)
    recordings: dict[str, tuple[list[int], list[Any]]]
    log_dir: str
    exit_codes: dict[str, int] = field(default_factory=dict)
    #: the recorder's own counts from its bag (``deap_bench.recorder_stats``), or None
    recorder: dict[str, Any] | None = None
    #: the recorder's bag when kept (``keep_bag``)
    recorder_bag: str | None = None


def _recorded_types() -> dict[str, Any]:
    """The topics every window records, with their message types (the bridge wire is added once known)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64

    from deap_msgs.msg import ActuatorState, ControllerState
    return {'/load_cell/wrench': WrenchStamped, '/controller/state': ControllerState,
            '/hv_amplifier/command': Float64, '/hv_amplifier/voltage': Float64,
            '/sim/actuator_state': ActuatorState, '/diagnostics': DiagnosticArray}


@dataclass
class _Hold:
    """The set points of a window and how long each is held before measuring [N, s]."""

    approach_n: float
    hold_n: float
    approach_s: float
    settle_s: float


def _measure(observer: Observer, starter: BenchStarter, bench: _Bench, recs: dict[str, Recording],
             procs: dict[str, NodeProcess], hold: _Hold, duration_s: float) -> dict[str, Any]:
    """Hold the set points, then record ``duration_s``: the window's times, CPU and loads."""
    # the bridge wire in the type the plant publishes (only arrivals are used)
    recs[BRIDGE] = observer.record(_published_type(observer, BRIDGE), BRIDGE, _record_qos())
    disarmed_before = bench.disarmed
    bench.setpoint(hold.approach_n)
    observer.spin_for(hold.approach_s)
    bench.setpoint(hold.hold_n)
    observer.spin_for(hold.settle_s)
    starter.check_alive()
    pids = {name: p.pid for name, p in procs.items()}
    pids['observer'] = os.getpid()
    cpu = CpuMeter(pids)
    load_at_start = os.getloadavg()[0]
    t_start_ns = time.time_ns()
    cpu.start()

    def every_second() -> None:
        cpu.sample()
        bench.setpoint(hold.hold_n)  # as an experiment holds it: resumes the controller after a fault
    observer.spin_for(duration_s, every=every_second)
    cpu_result = cpu.stop()
    t_end_ns = time.time_ns()
    observer.spin_for(0.3)  # what was in flight at the end of the window
    starter.check_alive()
    return {'t_start_ns': t_start_ns, 't_end_ns': t_end_ns, 'cpu': cpu_result,
            'load_average_1min_at_start': load_at_start, 'load_average_1min_at_end': os.getloadavg()[0],
            'hv_disarmed_during_run': bench.disarmed - disarmed_before}


def run_loop(duration_s: float, *, approach_n: float, hold_n: float, approach_s: float,
             settle_s: float, window: str = 'processes', log_dir: Path | None = None,
             profile: str | None = None, profile_dir: Path | None = None,
             keep_bag: bool = False, thread_priority: int = 0) -> LoopData:
    """Start ``window``'s graph (:data:`WINDOWS`), hold the set point, record the window.

    Returns the raw data, with the recorder's own counts read from its bag
    once it stopped (the bag is then removed unless ``keep_bag``). With
    ``profile`` (a node name; ``processes`` only) that node runs under
    cProfile, its profile written to ``profile_dir/<node>.prof`` when it stops.
    """
    with BenchStarter(log_dir) as starter:
        bag = starter.log_dir / f'bag_{window}'
        observer = bench_observer('bench_observer', starter.domain_id)
        try:
            qos = _record_qos()
            recs = {topic: observer.record(t, topic, qos) for topic, t in _recorded_types().items()}
            bench = _Bench(observer)
            procs = start_window(starter, window, bag, thread_priority=thread_priority, profile=profile,
                                 profile_dir=profile_dir)
            startup_s = observer.wait_until(
                lambda: bench.armed and len(recs['/controller/state']) > 0
                and bench.setpoint_pub.get_subscription_count() >= 1
                and _recording_by(observer, '/load_cell/wrench', 'recorder'), 90.0,
                'the HV driver armed, the controller running and the recorder recording', alive=starter.check_alive)
            measured = _measure(observer, starter, bench, recs, procs,
                                _Hold(approach_n, hold_n, approach_s, settle_s), duration_s)
            data = LoopData(window=window, processes=list(procs), startup_s=startup_s, **measured,
                            recordings={topic: (list(r.arrival_ns), r.messages()) for topic, r in recs.items()},
                            log_dir=str(starter.log_dir))
        finally:
            observer.close()
        # newest first, as the starter would, but with time for the recorder to close its bag on a busy machine
        data.exit_codes = starter.stop_all(STOP_TIMEOUT_S)
    data.recorder = recorder_counts(bag)  # the recorder has stopped: its bag is closed
    if data.recorder is None:
        print(f"  (no counts in the recorder's bag {bag}; exit codes {data.exit_codes})")
    if keep_bag:
        data.recorder_bag = str(bag)
    else:
        shutil.rmtree(bag, ignore_errors=True)
    return data


def run_stages(stage_s: float, *, hold_n: float, log_dir: Path | None = None,
               say: Any = print, thread_priority: int = 0) -> list[dict[str, Any]]:
    """CPU of each node as the graph grows: plant alone, + load_cell, + hv_amplifier, + controller.

    No observer subscriptions until the last stage, which adds the loop
    benchmark's own (reliable) subscriptions: their cost to the publishers.
    Each stage: ``stage_s`` seconds, after 2 s of settling.
    """
    stages: list[dict[str, Any]] = []
    with BenchStarter(log_dir) as starter:
        observer = bench_observer('bench_observer', starter.domain_id)
        try:
            bench = _Bench(observer)
            procs: dict[str, NodeProcess] = {}

            def measure(label: str) -> None:
                observer.spin_for(2.0)
                starter.check_alive()
                cpu = CpuMeter({**{n: p.pid for n, p in procs.items()}, 'observer': os.getpid()})
                load = os.getloadavg()[0]
                cpu.start()
                observer.spin_for(stage_s, every=cpu.sample)
                stages.append({'stage': label, 'cpu_pct': cpu.stop(), 'load_average_1min': load})
                say(f'  {label:38s} ' + ', '.join(f"{n} {c['mean_pct']:.1f}" for n, c in stages[-1]['cpu_pct'].items())
                    + f' %  (load {load:.2f})')

            def start(name: str) -> None:
                procs[name] = start_node(starter, name, thread_priority=thread_priority)
            start('plant')
            measure('plant alone')
            start('load_cell')
            measure('+ load_cell')
            start('hv_amplifier')
            observer.wait_until(lambda: bench.armed, 60.0, 'the HV driver armed', alive=starter.check_alive)
            measure('+ hv_amplifier (armed, no commands)')
            start('force_controller')
            observer.wait_until(lambda: bench.setpoint_pub.get_subscription_count() >= 1, 60.0,
                                'the controller', alive=starter.check_alive)
            bench.setpoint(hold_n)
            measure(f'+ force_controller (holding {hold_n:g} N)')
            qos = _record_qos()
            types = {BRIDGE: _published_type(observer, BRIDGE), **_recorded_types()}
            types.pop('/diagnostics')
            for topic, t in types.items():
                observer.record(t, topic, qos)
            measure('+ the observer\'s recordings')
        finally:
            observer.close()
    return stages


__all__ = ['ARRANGEMENTS', 'BRIDGE', 'LoopData', 'NODES', 'WINDOWS', 'node_config', 'profile_child',
           'recorder_counts', 'run_loop', 'run_stages', 'start_bench', 'start_node', 'start_window']
