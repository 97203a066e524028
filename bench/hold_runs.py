"""Hold a set point with CLI processes coming and going: which faults latch, and is the film broken?

Reproduces the operator's by-hand scenario, once per law, set point and
repeat. One run starts the four nodes, each its own process exactly as
``ros2 run`` starts them (``deap_sim plant``, ``deap_driver load_cell``,
``deap_driver hv_amplifier`` with its default safety parameters,
``deap_control force_controller`` with its defaults) on a leased
``ROS_DOMAIN_ID`` with the project's DDS settings (``deap_bench.starter.BenchStarter``);
brings the HV driver up with configure + activate through
``/hv_amplifier/change_state`` (what ``ros2 lifecycle set`` sends); sets
``controller_type`` (SetParameters, as ``ros2 param set``); publishes the set
point on ``/force_setpoint`` once a second (``ros2 topic pub -r 1``) for
``--hold-s``; and meanwhile, every ``CLI_PERIOD_S``, starts a short-lived
rclpy process on the domain, alternately ``bin/ros2param get /hv_amplifier
v_kv_max_v`` and a ``python -c`` node that lists the topics and exits, as a
user typing commands would.

It records the HV driver's first latched fault (``/hv_amplifier/status``,
deap_msgs/AmplifierStatus: ``fault_name``, ``fault_reason``) and its time
from the start of the hold, whether the plant's film broke down
(``/sim/actuator_state`` ``breakdown``), and the peak-to-peak of the load-cell
force (``/load_cell/wrench`` force.y, by header stamp) per whole 0.5 s window
of the hold from ``SETTLE_S`` (1 s, past the step to the set point) on: first,
last before any fault, and max. Every process is stopped at the
end of a run (SIGINT, then SIGTERM, then SIGKILL; ``deap_bench.starter``).

The figure: BREAKDOWN latches on a healthy film (BREAKDOWN while the plant's
breakdown flag stayed false): target 0. JSON to ``bench/results/hold_runs.json``.

Usage:
    scripts/in-env python bench/hold_runs.py [--laws pid,nonlinear] [--setpoints 3.0,3.5]
        [--repeats 5] [--hold-s 60] [--log-dir DIR] [--out FILE]
    scripts/in-env python bench/hold_runs.py --laws pid --setpoints 3.0 --repeats 1 --hold-s 20
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import REPO, bench_observer, write_result

from deap_bench.observer import Observer, Recording
from deap_bench.processes import NodeProcess
from deap_bench.starter import BenchStarter

#: Seconds between two CLI-like processes.
CLI_PERIOD_S = 2.0
#: Width of the peak-to-peak windows of the load-cell force [s].
RING_WINDOW_S = 0.5
#: The ring windows start this long into the hold (after the step from 0 V to the set point) [s].
SETTLE_S = 1.0
#: Seconds to wait for the graph to come up (load cell streaming, HV driver active).
STARTUP_TIMEOUT_S = 60.0
#: A CLI process still running after this long is stopped (a command that hangs).
CLI_TIMEOUT_S = 15.0
#: The topic-listing CLI: a node that joins the domain, waits for discovery, lists and exits.
LIST_TOPICS = ('import time, rclpy\n'
               'rclpy.init()\n'
               'n = rclpy.create_node("_cli_topic_list")\n'
               'end = time.monotonic() + 1.0\n'
               'while time.monotonic() < end:\n'
               '    rclpy.spin_once(n, timeout_sec=0.1)\n'
               'for name, types in n.get_topic_names_and_types():\n'
               '    print(name, types)\n'
               'n.destroy_node()\n'
               'rclpy.shutdown()\n')


@dataclass
class HoldRun:
    """What one run measured."""

    law: str
    setpoint_n: float
    repeat: int
    outcome: str = 'held'            # held, or the latched fault's name
    fault_code: int = 0
    fault_reason: str = ''
    fault_time_s: float | None = None  # from the start of the hold
    film_broken: bool = False
    breakdown_time_s: float | None = None
    ring_pp_first_n: float | None = None
    ring_pp_last_n: float | None = None  # the last window before the fault (or the hold's end)
    ring_pp_max_n: float | None = None
    ring_pp_n: list[float] = field(default_factory=list)
    wrench_samples: int = 0
    cli_processes: int = 0
    cli_failed: int = 0              # ended on their own with an error, during the hold
    startup_s: float = 0.0
    error: str | None = None
    log_dir: str = ''


def _call(observer: Observer, srv_type: Any, name: str, request: Any, timeout_s: float = 5.0) -> Any:
    """Call service ``name``; its response, or None if none came within ``timeout_s``."""
    try:
        return observer.call(srv_type, name, request, timeout_s)
    except TimeoutError:
        return None


def activate_hv(observer: Observer, timeout_s: float) -> None:
    """configure, then activate ``/hv_amplifier`` (as ``ros2 lifecycle set``) until it is ACTIVE."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    steps = {State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_CONFIGURE,
             State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_ACTIVATE}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        reply = _call(observer, GetState, '/hv_amplifier/get_state', GetState.Request())
        state = reply.current_state.id if reply is not None else None
        if state == State.PRIMARY_STATE_ACTIVE:
            return
        if state in steps:  # a refused activate (load cell not yet fresh) is tried again
            _call(observer, ChangeState, '/hv_amplifier/change_state',
                  ChangeState.Request(transition=Transition(id=steps[state])))
        observer.spin_for(0.2)
    raise TimeoutError(f'/hv_amplifier not ACTIVE after {timeout_s:g} s')


def set_law(observer: Observer, law: str) -> None:
    """``ros2 param set /force_controller controller_type LAW``."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    request = SetParameters.Request(parameters=[Parameter(name='controller_type', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=law))])
    for _ in range(3):  # idempotent: sent again if the answer was lost to discovery
        reply = _call(observer, SetParameters, '/force_controller/set_parameters', request)
        if reply is not None:
            if not reply.results[0].successful:
                raise RuntimeError(f'controller_type {law!r} refused: {reply.results[0].reason}')
            return
    raise TimeoutError('/force_controller/set_parameters did not answer')


def ring_pp_n(samples: list[tuple[float, float]], t0_s: float, t1_s: float) -> list[float]:
    """Peak-to-peak force per whole RING_WINDOW_S window of ``[t0_s, t1_s)``, from (stamp, force)."""
    windows = int((t1_s - t0_s) / RING_WINDOW_S)
    bins: dict[int, list[float]] = {}
    for stamp_s, force_n in samples:
        k = int((stamp_s - t0_s) // RING_WINDOW_S)
        if 0 <= k < windows:
            bins.setdefault(k, []).append(force_n)
    return [max(v) - min(v) for _, v in sorted(bins.items()) if len(v) >= 2]


@dataclass
class _Watch:
    """What the observer of one run keeps: the wrenches, the first fault, the first breakdown."""

    wrench: Recording
    setpoint_pub: Any
    status: list[tuple[float, Any]] = field(default_factory=list)  # (wall time, first faulted status)
    breakdown: list[float] = field(default_factory=list)            # wall time of the first breakdown flag

    @classmethod
    def on(cls, observer: Observer) -> _Watch:
        from geometry_msgs.msg import WrenchStamped
        from std_msgs.msg import Float64

        from deap_common import rosutil
        from deap_msgs.msg import ActuatorState, AmplifierStatus
        watch = cls(observer.record(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_SUB_QOS),
                    observer.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS))

        def on_status(msg: AmplifierStatus) -> None:
            if msg.fault_code and not watch.status:
                watch.status.append((time.time(), msg))

        def on_state(msg: ActuatorState) -> None:
            if msg.breakdown and not watch.breakdown:
                watch.breakdown.append(time.time())
        observer.node.create_subscription(AmplifierStatus, '/hv_amplifier/status', on_status, rosutil.LATCHED_QOS)
        observer.node.create_subscription(ActuatorState, '/sim/actuator_state', on_state, rosutil.SENSOR_SUB_QOS)
        return watch

    def setpoint(self, setpoint_n: float) -> None:
        from std_msgs.msg import Float64
        self.setpoint_pub.publish(Float64(data=setpoint_n))


def _bring_up(starter: BenchStarter, observer: Observer, watch: _Watch, law: str) -> float:
    """Start the four nodes, activate the HV driver, set the law; the seconds it took."""
    for node in ('plant', 'load_cell', 'hv_amplifier', 'force_controller'):
        starter.start_node(node)
    t_start = time.monotonic()
    observer.wait_until(lambda: len(watch.wrench) > 100, STARTUP_TIMEOUT_S, 'the load cell streaming',
                        alive=starter.check_alive)
    activate_hv(observer, STARTUP_TIMEOUT_S)
    set_law(observer, law)
    observer.wait_until(lambda: watch.setpoint_pub.get_subscription_count() >= 1, STARTUP_TIMEOUT_S,
                        'the controller subscribed to /force_setpoint', alive=starter.check_alive)
    return time.monotonic() - t_start


def _hold(starter: BenchStarter, observer: Observer, watch: _Watch, setpoint_n: float, hold_s: float,
          cli: list[NodeProcess]) -> None:
    """Publish the set point once a second for ``hold_s``, a CLI process every CLI_PERIOD_S.

    Raises:
        RuntimeError: a node exited during the hold.
    """
    nodes = list(starter.processes)
    watch.setpoint(setpoint_n)
    end = time.monotonic() + hold_s
    next_pub = next_cli = time.monotonic() + 1.0
    while (now := time.monotonic()) < end:
        observer.spin_once(0.05)
        if now >= next_pub:
            watch.setpoint(setpoint_n)
            next_pub += 1.0
        if now >= next_cli:
            argv = ([sys.executable, str(REPO / 'bin' / 'ros2param'), 'get', '/hv_amplifier',
                     'v_kv_max_v'] if len(cli) % 2 == 0 else [sys.executable, '-c', LIST_TOPICS])
            cli.append(starter.start(argv, name=f'cli{len(cli):02d}'))
            next_cli += CLI_PERIOD_S
        for p in cli:
            if p.alive() and now - p.started_s > CLI_TIMEOUT_S:
                starter.stop(p)
        for p in nodes:
            if not p.alive():
                raise RuntimeError(f'{p.name} exited with code {p.returncode} during the hold; '
                                   f'its log {p.log_path} ends with:\n{p.tail(15)}')


def _measure(run: HoldRun, watch: _Watch, hold_t0: float, hold_t1: float) -> None:
    """Fill ``run`` with the fault, the breakdown and the ring of the hold ``[hold_t0, hold_t1]``."""
    from deap_common import cdr
    if watch.status:
        t, msg = watch.status[0]
        run.outcome, run.fault_code, run.fault_reason = msg.fault_name, msg.fault_code, msg.fault_reason
        run.fault_time_s = t - hold_t0
    elif run.error:
        run.outcome = 'error'
    if watch.breakdown:
        run.film_broken, run.breakdown_time_s = True, watch.breakdown[0] - hold_t0
    samples = []
    for data in watch.wrench.raw:
        w = cdr.decode_wrench_stamped(data)
        samples.append((w.stamp_s, w.force_y_n))
    run.wrench_samples = len(samples)
    ring_t0 = hold_t0 + SETTLE_S
    run.ring_pp_n = ring_pp_n(samples, ring_t0, hold_t1)
    if run.ring_pp_n:
        before = ring_pp_n(samples, ring_t0, hold_t0 + run.fault_time_s) if watch.status else run.ring_pp_n
        run.ring_pp_first_n, run.ring_pp_max_n = run.ring_pp_n[0], max(run.ring_pp_n)
        run.ring_pp_last_n = (before or run.ring_pp_n)[-1]


def one_run(law: str, setpoint_n: float, repeat: int, hold_s: float, log_dir: Path | None) -> HoldRun:
    """Start the graph, hold ``setpoint_n`` with ``law`` for ``hold_s``, stop everything."""
    run = HoldRun(law, setpoint_n, repeat)
    folder = log_dir / f'{law}_{setpoint_n:g}N_{repeat}' if log_dir is not None else None
    with BenchStarter(folder) as starter:
        run.log_dir = str(starter.log_dir)
        observer = bench_observer('hold_runs_observer', starter.domain_id)
        cli: list[NodeProcess] = []
        hold_t0: float | None = None
        try:
            watch = _Watch.on(observer)
            run.startup_s = _bring_up(starter, observer, watch, law)
            hold_t0 = time.time()
            _hold(starter, observer, watch, setpoint_n, hold_s, cli)
            hold_t1 = time.time()
            observer.spin_for(0.3)
            run.cli_failed = sum(1 for p in cli if p.returncode not in (0, None))
        except (RuntimeError, TimeoutError) as exc:
            run.error = str(exc)
            hold_t1 = time.time()
            hold_t0 = hold_t1 if hold_t0 is None else hold_t0
        finally:
            observer.close()
    run.cli_processes = len(cli)
    _measure(run, watch, hold_t0, hold_t1)
    return run


def describe(run: HoldRun) -> str:
    """One line: law, set point, outcome, ring p-p first -> last, film."""
    outcome = run.outcome
    if run.fault_code:
        outcome += f' ({run.fault_reason})'
    if run.fault_time_s is not None:
        outcome += f' at {run.fault_time_s:.1f} s'
    if run.error:
        outcome += f' [{run.error.splitlines()[0]}]'
    ring = ('ring p-p n/a' if run.ring_pp_first_n is None else
            f'ring p-p {1e3 * run.ring_pp_first_n:.1f} -> {1e3 * run.ring_pp_last_n:.1f} mN '
            f'(max {1e3 * run.ring_pp_max_n:.1f})')
    film = 'film BROKEN' + (f' at {run.breakdown_time_s:.1f} s' if run.breakdown_time_s is not None else '') \
        if run.film_broken else 'film intact'
    return f'{run.law:>9} {run.setpoint_n:4.2f} N #{run.repeat}: {outcome}; {ring}; {film}'


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    p.add_argument('--laws', default='pid,nonlinear', help='comma-separated controller_type values')
    p.add_argument('--setpoints', default='3.0,3.5', help='comma-separated set points [N]')
    p.add_argument('--repeats', type=int, default=5, help='runs per law and set point (default 5)')
    p.add_argument('--hold-s', type=float, default=60.0, help='seconds the set point is held (default 60)')
    p.add_argument('--log-dir', type=Path, default=None, help="the nodes' logs (default folders in /tmp)")
    p.add_argument('--out', type=Path, default=None, help='JSON output (default bench/results/hold_runs.json)')
    args = p.parse_args(argv)
    laws = [s.strip() for s in args.laws.split(',') if s.strip()]
    setpoints_n = [float(s) for s in args.setpoints.split(',') if s.strip()]
    if args.repeats < 1 or args.hold_s <= 0 or not laws or not setpoints_n:
        p.error('need at least one law and set point, --repeats >= 1 and --hold-s > 0')

    runs: list[HoldRun] = []
    for law in laws:
        for setpoint_n in setpoints_n:
            for repeat in range(args.repeats):
                runs.append(one_run(law, setpoint_n, repeat, args.hold_s, args.log_dir))
                print(describe(runs[-1]), flush=True)
    healthy_breakdowns = sum(1 for r in runs if r.outcome == 'BREAKDOWN' and not r.film_broken)
    counts: dict[str, int] = {}
    for r in runs:
        counts[r.outcome] = counts.get(r.outcome, 0) + 1
    print(f'{len(runs)} runs of {args.hold_s:g} s: ' + ', '.join(f'{k} {v}' for k, v in sorted(counts.items())))
    print(f'BREAKDOWN latched on a healthy film: {healthy_breakdowns} (target 0) -> '
          f'{"met" if healthy_breakdowns == 0 else "MISSED"}')
    result = {'hold_s': args.hold_s, 'cli_period_s': CLI_PERIOD_S, 'ring_window_s': RING_WINDOW_S,
              'laws': laws, 'setpoints_n': setpoints_n, 'repeats': args.repeats,
              'outcomes': counts, 'healthy_film_breakdowns': healthy_breakdowns,
              'target': {'figure': 'BREAKDOWN latched on a healthy film', 'value': healthy_breakdowns,
                         'target': 0, 'met': healthy_breakdowns == 0},
              'runs': [asdict(r) for r in runs]}
    print(f'wrote {write_result("hold_runs", result, args.out)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
