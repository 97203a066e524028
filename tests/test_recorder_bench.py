"""The recorder and the player on the simulated bench, each node its own process.

One bench run (plant, load cell and HV amplifier at 1 kHz, a command stream from the
probe, an idle controller whose parameters are recorded) is recorded twice: once
stopped with SIGINT, once killed with SIGKILL. The probe subscribes to the same
publishers with a keep-all reliable queue, so what it received is the reference the
bags are compared with, message by message (the CDR bytes). The SIGINT bag is then
played into a fresh domain and compared again, bytes, order and timing.
"""

from __future__ import annotations

import bisect
import json
import math
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from deap_bag import BagReader
from deap_bench.topic_qos import message_class
from deap_common import rosutil
from deap_driver.hv_safety import HvSafetySettings
from deap_testing.benchgraph import start_sim_bench
from deap_testing.rosgraph import Inbox, RosGraph

WRENCH = '/load_cell/wrench'
VOLTAGE = '/hv_amplifier/voltage'
ACTUATOR = '/sim/actuator_state'
COMMAND = '/hv_amplifier/command'
SETPOINT = '/force_setpoint'
PROFILE = '/experiment/profile'
EVENTS = '/parameter_events'
PROFILE_YAML = 'name: staircase\nsteps_n: [0.5, 1.0, 1.5]\nhold_s: 2.0\n'
LATE_SETPOINTS = [0.5, 1.0, 1.5, 2.0, 2.5]
RECORD_WRENCHES = 2500  # ~2.5 s of the 1 kHz load cell after the configuration
KILL_AFTER_WRENCHES = 1200
IDLE_CONTROLLER = {'/load_cell/wrench': '/idle/wrench', '/hv_amplifier/command': '/idle/command',
                   '/controller/state': '/idle/state', '/force_setpoint': '/idle/setpoint'}
NS = 1_000_000_000


def keep_all(durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


def raw_inbox(probe, msgtype: str, topic: str, durability=DurabilityPolicy.VOLATILE) -> Inbox:
    """A keep-all subscription of the probe taking the CDR bytes, as the recorder does."""
    inbox = Inbox(topic)
    probe.node.create_subscription(message_class(msgtype), topic, inbox._add,
                                   keep_all(durability), raw=True)
    return inbox


@dataclass
class SentInbox(Inbox):
    """CDR bytes received, with the DDS source timestamp of each (when it was published)."""

    sent_ns: list = field(default_factory=list)

    def on_message(self, data: bytes, info: dict) -> None:
        with self.cond:  # a reentrant lock: _add takes it again
            self.sent_ns.append(info['source_timestamp'])
            self._add(data)

    def sent_snapshot(self) -> tuple[list, list]:
        with self.cond:
            return list(self.messages), list(self.sent_ns)


class Listener:
    """A subscriber node of its own whose callbacks get the message info.

    The probe spins an EventsExecutor, which does not pass the message info; a
    SingleThreadedExecutor does, and with it each message's DDS source timestamp: when
    the player published it, whatever the delivery or this process's scheduling did.
    """

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('timing_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='listener-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def subscribe(self, msgtype: str, topic: str) -> SentInbox:
        inbox = SentInbox(topic)
        durability = DurabilityPolicy.TRANSIENT_LOCAL if topic == PROFILE else DurabilityPolicy.VOLATILE
        self.node.create_subscription(message_class(msgtype), topic, inbox.on_message,
                                      keep_all(durability), raw=True)
        return inbox

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def stamp_ns(cdr: bytes) -> int:
    """header.stamp of a CDR message starting with a std_msgs/Header (little endian):
    4 bytes of encapsulation, then int32 sec and uint32 nanosec."""
    sec, nanosec = struct.unpack_from('<iI', cdr, 4)
    return sec * NS + nanosec


def recorder_subscribed(probe, node: str, topics) -> bool:
    return all(any(info.node_name == node for info in
                   probe.node.get_subscriptions_info_by_topic(topic)) for topic in topics)


def has_record(bag: Path, name: str) -> bool:
    """Whether the (unfinished) bag holds a metadata record ``name`` yet."""
    try:
        with BagReader(bag) as reader:
            return any(n == name for n, _ in reader.metadata_records)
    except (OSError, ValueError):
        return False


def same_window(recorded: list[bytes], received: list[bytes]) -> tuple[list, list]:
    """Both recordings of one stamped stream cut to the stamps both cover."""
    lo = max(stamp_ns(recorded[0]), stamp_ns(received[0]))
    hi = min(stamp_ns(recorded[-1]), stamp_ns(received[-1]))
    return ([m for m in recorded if lo <= stamp_ns(m) <= hi],
            [m for m in received if lo <= stamp_ns(m) <= hi])


def common_run(x: list, y: list) -> int:
    """Length of the stretch two recordings of one stream share, -1 if they disagree.

    The later-starting one's first message is aligned in the other; from there they
    must agree until one ends (a message missing from either breaks it).
    """
    for a, b in ((x, y), (y, x)):
        for i in (k for k, item in enumerate(a) if item == b[0]):
            n = min(len(a) - i, len(b))
            if a[i:i + n] == b[:n]:
                return n
    return -1


def find_run(haystack: list, needle: list) -> int:
    """Index at which ``needle`` occurs in ``haystack`` as one contiguous run, or -1."""
    if not needle:
        return 0
    for start in [i for i, item in enumerate(haystack) if item == needle[0]]:
        if haystack[start:start + len(needle)] == needle:
            return start
    return -1


class _CommandStream:
    """The probe's 100 Hz command stream, 1.0 +- 0.5 V at 0.5 Hz, in a thread of its own: the
    probe's executor falls behind on a busy machine, and its timers with it."""

    def __init__(self, command, Float64) -> None:
        self._command, self._Float64 = command, Float64
        self.t0 = time.monotonic()
        self.sent: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._stream, name='command-stream', daemon=True)
        self._thread.start()

    def _stream(self) -> None:
        next_s = time.monotonic()
        while not self._stop.is_set():
            value = 1.0 + 0.5 * math.sin(math.pi * (time.monotonic() - self.t0))
            self._command.publish(self._Float64(data=value))
            self.sent.append(value)
            next_s += 0.01
            self._stop.wait(max(0.0, next_s - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


def _change_while_recording(probe, bag: Path, bag_killed: Path, Float64, phase) -> None:
    """Once both recorders stored the configuration: a parameter change and a topic that appears."""
    probe.wait_until(lambda: recorder_subscribed(probe, 'recorder', [WRENCH, EVENTS, PROFILE, COMMAND])
                     and recorder_subscribed(probe, 'recorder_killed', [WRENCH]),
                     20.0, 'the recorders subscribed')
    # a parameter changed while recording (after the configuration is stored), as
    # `ros2 param set` does
    probe.wait_until(lambda: has_record(bag, 'deap_bench.config')
                     and has_record(bag_killed, 'deap_bench.config'), 30.0,
                     'the configuration record in both bags', poll_s=0.1)
    phase('recorders subscribed, configuration stored')
    result, = probe.set_parameters('/hv_amplifier', {'slew_rate_v_per_s': '8.5'})
    assert result.successful, result.reason
    # a topic that appears while recording
    setpoint = probe.publisher(Float64, SETPOINT, rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 2, timeout=10.0)
    for value in LATE_SETPOINTS:
        setpoint.publish(Float64(data=value))


def _kill_then_stop(inbox: dict, recorder, killed, phase) -> int:
    """SIGKILL one recorder half-way, SIGINT the other at the end; the time of the kill [ns]."""
    inbox[WRENCH].wait_count(len(inbox[WRENCH]) + KILL_AFTER_WRENCHES, timeout=30.0)
    kill_ns = time.time_ns()
    killed.popen.kill()
    assert killed.wait(10.0) == -signal.SIGKILL
    phase('recorder_killed killed')
    inbox[WRENCH].wait_count(len(inbox[WRENCH]) + RECORD_WRENCHES - KILL_AFTER_WRENCHES,
                             timeout=30.0)
    recorder.signal(signal.SIGINT)
    code = recorder.wait(15.0)
    phase('recorder stopped')
    assert code == 0, recorder.output()[-3000:]
    # the probe may lag behind (it takes ~3 kHz in Python): let it catch up to now
    stopped_ns = time.time_ns()
    for topic in (WRENCH, ACTUATOR):
        inbox[topic].wait_for(lambda m: m and stamp_ns(m[-1]) > stopped_ns, 30.0,
                              'the probe to catch up')
    # the HV monitor has no stamps to wait on: 4 s more of it (100 Hz), past Fast DDS's
    # 3 s heartbeat, after which a reliable sample lost on the way is sent again
    inbox[VOLTAGE].wait_count(len(inbox[VOLTAGE]) + 400, timeout=30.0)
    return kill_ns


def _record_twice(graph: RosGraph, probe, tmp: Path, phase) -> dict:
    """Run the bench and record it twice (SIGINT, SIGKILL); the bags and what the probe got."""
    inbox = {
        WRENCH: raw_inbox(probe, 'geometry_msgs/msg/WrenchStamped', WRENCH),
        VOLTAGE: raw_inbox(probe, 'std_msgs/msg/Float64', VOLTAGE),
        ACTUATOR: raw_inbox(probe, 'deap_msgs/msg/ActuatorState', ACTUATOR),
    }
    String, Float64 = message_class('std_msgs/msg/String'), message_class('std_msgs/msg/Float64')
    latched = probe.publisher(String, PROFILE, rosutil.LATCHED_QOS)
    latched.publish(String(data=PROFILE_YAML))
    graph.launch('deap_control', 'force_controller', remap=IDLE_CONTROLLER)
    bench = start_sim_bench(graph)
    phase('bench armed')
    # Two recorders of the running bench: run 1 is stopped with SIGINT at the end,
    # run 2 killed with SIGKILL half-way. The command stream starts after them.
    bag, bag_killed = tmp / 'run1', tmp / 'run2'
    recorder = graph.launch('deap_bench', 'recorder',
                            params={'bag': str(bag), 'config_timeout_s': 30.0})
    # the killed one splits its bag every 0.5 s of receive time
    killed = graph.launch('deap_bench', 'recorder', params={'bag': str(bag_killed), 'max_bag_duration': 0.5},
                          name='recorder_killed')
    stream = _CommandStream(bench.command_publisher(), Float64)
    _change_while_recording(probe, bag, bag_killed, Float64, phase)
    kill_ns = _kill_then_stop(inbox, recorder, killed, phase)
    stream.stop()
    probe_messages = {topic: box.snapshot()[0] for topic, box in inbox.items()}
    return {
        'bag': bag, 'bag_killed': bag_killed, 'probe': probe_messages,
        'kill_ns': kill_ns, 'commands': list(stream.sent),
    }


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Record the bench twice (SIGINT, SIGKILL); return the bags and what the probe got."""
    tmp = tmp_path_factory.mktemp('recorder_bench')
    graph = RosGraph(tmp)
    try:
        probe = graph.probe
        t_setup = time.monotonic()

        def phase(what: str) -> None:
            print(f'\n[{time.monotonic() - t_setup:6.2f} s] {what}', end='')
        data = _record_twice(graph, probe, tmp, phase)
    except BaseException:
        for process in graph.processes:
            sys.stderr.write(f'\n----- {process.log_path.name} -----\n{process.output()[-4000:]}')
        graph.close()
        raise
    graph.close()
    return data


def _first_difference(probe: list[bytes], recorded: list[bytes]) -> str:  # for messages
    """Where a recording departs from the probe's messages (for failure messages)."""
    p = [stamp_ns(m) for m in probe]
    r = [stamp_ns(m) for m in recorded]
    in_bag, at_probe = set(r), set(p)
    missing = [t for t in p if r and r[0] <= t <= r[-1] and t not in in_bag]
    extra = [t for t in r if t not in at_probe]
    return (f'{len(r)} recorded, {len(p)} received by the probe; stamps missing from the bag: '
            f'{missing[:5]} ({len(missing)}); in the bag, not at the probe: {extra[:5]} ({len(extra)})'
            f'; bag {r[:2]}..{r[-2:]}, probe {p[:2]}..{p[-2:]}')


def bag_raw(bag: Path, topic: str) -> list[bytes]:
    with BagReader(bag) as reader:
        return [m.data for m in reader.iter_raw([topic])]


# ---------------------------------------------------------------------------- (a) contents
def test_every_sample_of_the_window_is_recorded_in_order(run):
    """The probe took the same publishers' samples; over the stretch both cover, the bag
    holds exactly what the probe received, in the same order (the CDR bytes)."""
    probe = run['probe']
    for topic, least in ((WRENCH, 1500), (ACTUATOR, 150)):
        recorded = bag_raw(run['bag'], topic)
        ours, theirs = same_window(recorded, probe[topic])
        assert len(ours) > least, (topic, len(ours))
        assert ours == theirs, (topic, _first_difference(theirs, ours))
    # stamps of the 1 kHz load cell: strictly increasing, every one once
    stamps = [stamp_ns(m) for m in bag_raw(run['bag'], WRENCH)]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # the HV monitor (100 Hz, unstamped): the bag and the probe agree message for message
    # over the whole recording (-1 = they disagree)
    # (not common_run: the monitor repeats values, 0 V before arming and after a fault, and
    # an early stretch of zeros would align with a late one)
    voltage = bag_raw(run["bag"], VOLTAGE)
    assert len(voltage) > 150 and find_run(probe[VOLTAGE], voltage) >= 0


def test_late_topic_latched_profile_and_commands_are_recorded(run):
    Float64 = message_class('std_msgs/msg/Float64')
    String = message_class('std_msgs/msg/String')
    setpoints = [deserialize_message(m, Float64).data for m in bag_raw(run['bag'], SETPOINT)]
    assert setpoints == LATE_SETPOINTS
    profile = [deserialize_message(m, String).data for m in bag_raw(run['bag'], PROFILE)]
    assert profile == [PROFILE_YAML]  # published before the recorder started: latched
    commands = [deserialize_message(m, Float64).data for m in bag_raw(run['bag'], COMMAND)]
    assert len(commands) > 150 and find_run(run['commands'], commands) >= 0


def test_rosbags_reads_the_bag_with_the_same_counts_and_values(run):
    bag = run['bag']
    store = get_typestore(Stores.ROS2_JAZZY)
    with BagReader(bag) as ours:
        expected = {name: info.message_count for name, info in ours.topics.items()}
        stats = next(json.loads(d['__json__']) for n, d in ours.metadata_records
                     if n == 'deap_bench.recorder_stats')
    with RosbagsReader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        forces, raw = [], []
        wrench = [c for c in reader.connections if c.topic == WRENCH]
        for connection, _, data in reader.messages(connections=wrench):
            raw.append(data)
            forces.append(store.deserialize_cdr(data, connection.msgtype).wrench.force.y)
        assert reader.message_count == sum(counts.values())
    assert counts == expected
    assert types[WRENCH] == 'geometry_msgs/msg/WrenchStamped'
    assert types[ACTUATOR] == 'deap_msgs/msg/ActuatorState'
    assert types[EVENTS] == 'rcl_interfaces/msg/ParameterEvent'
    WrenchStamped = message_class('geometry_msgs/msg/WrenchStamped')
    ours, theirs = same_window(raw, run['probe'][WRENCH])
    assert len(ours) > 1500 and ours == theirs
    first = raw.index(ours[0])
    assert forces[first:first + len(ours)] == [
        deserialize_message(m, WrenchStamped).wrench.force.y for m in theirs]
    # the recorder's own counts: everything received was written, nothing lost
    for topic, count in counts.items():
        assert stats['topics'][topic]['received'] == count, topic
        assert stats['topics'][topic]['lost'] == 0, topic
        assert stats['topics'][topic]['incompatible'] == 0, topic
    assert stats['lost_total'] == 0
    assert stats['topics_not_found'] == ['/controller/state']  # the idle controller is remapped


def test_mcap_library_reads_schemas_qos_and_configuration(run):
    bag = run['bag']
    with open(bag / 'run1_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    channels = {ch.topic: ch for ch in summary.channels.values()}
    with BagReader(bag) as ours:
        assert counts == {n: i.message_count for n, i in ours.topics.items() if i.message_count}
    wrench_schema = summary.schemas[channels[WRENCH].schema_id]
    assert (wrench_schema.name, wrench_schema.encoding) == ('geometry_msgs/msg/WrenchStamped', 'ros2msg')
    text = wrench_schema.data.decode()
    assert text.startswith('std_msgs/Header header\ngeometry_msgs/Wrench wrench\n')
    assert 'MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z' in text
    for topic in (WRENCH, VOLTAGE, ACTUATOR, COMMAND, SETPOINT, PROFILE):
        assert channels[topic].message_encoding == 'cdr'
        offered = yaml.safe_load(channels[topic].metadata['offered_qos_profiles'])
        assert [p['reliability'] for p in offered] == ['reliable'], topic
        assert offered[0]['durability'] == ('transient_local' if topic == PROFILE else 'volatile')
    config = json.loads(metadata['deap_bench.config']['__json__'])
    assert config['nodes_missing'] == []
    assert config['nodes']['/plant']['rate_hz'] == 1000.0
    assert config['nodes']['/load_cell']['backend'] == 'sim'
    assert config['nodes']['/hv_amplifier']['v_kv_max_v'] == HvSafetySettings().v_kv_max_v
    assert config['nodes']['/hv_amplifier']['slew_rate_v_per_s'] == \
        HvSafetySettings().slew_rate_v_per_s  # before the change
    assert config['nodes']['/force_controller']['controller_type'] in ('pid', 'nonlinear')
    assert config['controller'] == {'type': config['nodes']['/force_controller']['controller_type']}
    # the profile is in the configuration record if the recorder had it by then, else
    # it is the update made when it arrived
    with BagReader(bag) as ours:
        profiles = [u['profile'] for _, u in ours.config_updates if 'profile' in u]
    if 'profile' in config:
        profiles.insert(0, config['profile'])
    assert profiles == [{'name': 'staircase', 'steps_n': [0.5, 1.0, 1.5], 'hold_s': 2.0}]
    assert config['recorder']['bag'] == str(bag)
    assert config['software']['deap_bench_version'] == '0.1.0'
    assert 'git_revision' in config['software']


# ---------------------------------------------------------------------------- (d) parameters
def test_parameter_change_is_a_timed_configuration_update(run):
    with BagReader(run['bag']) as reader:
        updates = reader.config_updates
        start, end = reader.start_ns, reader.end_ns
        events = [(m.log_time_ns, m.msg) for m in reader.iter_messages([EVENTS])]
    changes = [(t, u) for t, u in updates
               if u.get('nodes', {}).get('/hv_amplifier', {}).get('slew_rate_v_per_s') == 8.5]
    assert len(changes) == 1
    change_time, change = changes[0]
    assert change == {'nodes': {'/hv_amplifier': {'slew_rate_v_per_s': 8.5}}}
    assert start < change_time < end
    set_events = [(t, e) for t, e in events if e.node == '/hv_amplifier' and e.changed_parameters]
    assert len(set_events) == 1
    event_time, event = set_events[0]
    assert event_time == change_time  # the update carries the event's receive time
    assert [(p.name, p.value.double_value) for p in event.changed_parameters] == [
        ('slew_rate_v_per_s', 8.5)]


# ---------------------------------------------------------------------------- (b) SIGKILL
def test_killed_recording_is_recovered_up_to_the_flush_bound(run):
    bag = run['bag_killed']
    with BagReader(bag) as reader:
        assert not reader.complete  # no footer: the process died
        files = reader.files
    # split: every file but the one open at the kill is a finished MCAP file
    assert len(files) >= 3 and [f.name for f in files] == [f'run2_{i}.mcap' for i in range(len(files))]
    for path in files[:-1]:
        with BagReader(path) as part:
            assert part.complete and part.message_count > 0, path
    out = subprocess.run([sys.executable, '-m', 'deap_bag.recover', str(bag)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    recovered = bag.with_name(bag.name + '_recovered')
    assert f'written:    {recovered}' in out.stdout
    with RosbagsReader(recovered) as reader:
        wrench = [c for c in reader.connections if c.topic == WRENCH]
        raw = [data for _, _, data in reader.messages(connections=wrench)]
    with BagReader(recovered) as ours:
        assert ours.complete
        assert ours.config['recorder']['bag'] == str(bag)
    assert len(raw) > 500
    ours, theirs = same_window(raw, run['probe'][WRENCH])
    assert ours == theirs  # nothing missing before the end
    # every sample the load cell stamped (and published) up to 0.3 s before the kill is in
    # the bag: the recorder's 100 ms flush bound (bench/recorder_throughput.py measures it:
    # 47 ms at most) plus the delivery to a recorder at the normal priority on a busy
    # 2-core machine (a sample may arrive 0.1-0.2 s late)
    cutoff_ns = run['kill_ns'] - 3 * NS // 10
    due = [m for m in run['probe'][WRENCH] if stamp_ns(raw[0]) <= stamp_ns(m) <= cutoff_ns]
    assert len(due) > 400 and set(due) <= set(raw)
    lost_ms = (run['kill_ns'] - stamp_ns(raw[-1])) * 1e-6
    print(f'\nSIGKILL: the last recovered load-cell sample was published {lost_ms:.1f} ms '
          'before the kill')


# ---------------------------------------------------------------------------- (c) playback
def _play(graph, bag: Path, expected: dict[str, tuple[str, int]], **params) -> dict[str, SentInbox]:
    """Play the bag to a listener subscribed to ``expected`` (topic -> (type, count)).

    Returns once the player has exited and every topic has its count (or more).
    """
    listener = Listener(graph.domain_id)
    try:
        inboxes = {topic: listener.subscribe(msgtype, topic) for topic, (msgtype, _) in expected.items()}
        player = graph.launch('deap_bench', 'player', params={
            'bag': str(bag), 'wait_for_subscribers_s': 15.0, 'drain_timeout_s': 0.5, **params})
        code = player.wait(60.0)
        assert code == 0, player.output()[-3000:]
        for topic, (_, count) in expected.items():
            inboxes[topic].wait_count(count, timeout=10.0)
    finally:
        listener.close()
    return inboxes


def _interval_errors_ms(sent_ns: list[int], log_ns: list[int], rate: float) -> list[float]:
    """|published interval - recorded interval / rate| of each pair of neighbours [ms]."""
    return [abs((s1 - s0) - (t1 - t0) / rate) * 1e-6
            for s0, s1, t0, t1 in zip(sent_ns, sent_ns[1:], log_ns, log_ns[1:])]


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[round(q * (len(ordered) - 1))]


def _densest_window_start(times_ns: list[int], earliest_ns: int, width_ns: int) -> int:
    """The start (one of ``times_ns``, sorted) of the ``width_ns`` window holding the most of them."""
    starts = [t for t in times_ns if earliest_ns <= t <= times_ns[-1] - width_ns]
    assert starts, 'the recording is too short for the clip'
    return max(starts, key=lambda t: bisect.bisect_left(times_ns, t + width_ns) - bisect.bisect_left(times_ns, t))


def _check_timing(topic: str, sent_ns: list[int], log_ns: list[int], rate: float) -> str:
    """Intervals kept within a few ms, and no drift over the whole replay."""
    errors = _interval_errors_ms(sent_ns, log_ns, rate)
    span_error_ms = ((sent_ns[-1] - sent_ns[0]) - (log_ns[-1] - log_ns[0]) / rate) * 1e-6
    report = (f'{topic}: {len(sent_ns)} messages at rate {rate:g}, interval error median '
              f'{statistics.median(errors):.2f} ms, 90 % {_quantile(errors, 0.9):.2f} ms, '
              f'max {max(errors):.2f} ms; span error {span_error_ms:+.2f} ms')
    assert statistics.median(errors) < 1.0, report
    # the player runs at the normal priority beside the bench's 1 kHz nodes: on a shared
    # 2-core machine one interval in ten is a few ms late (5.4 ms seen on a 54-message clip)
    assert _quantile(errors, 0.9) < 10.0, report
    # no drift: the player's clock is anchored at its start, so the span error is the last
    # message's lateness, not a sum of them; up to 21 ms over a 4.3 s replay (the player
    # at the normal priority, behind for a while), where a 1 % rate error would be 43 ms
    assert abs(span_error_ms) < 30.0, report
    return report


def test_played_bag_equals_the_recording_in_values_order_and_timing(run, ros_graph):
    """Bytes and order per topic; timing from the DDS source timestamps of the player's
    messages, i.e. when it published them (the listener's own scheduling does not enter)."""
    with BagReader(run['bag']) as reader:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        recorded = {name: [(m.log_time_ns, m.data) for m in reader.iter_raw([name])]
                    for name in topics}
        start_ns = reader.start_ns
    inboxes = _play(ros_graph, run['bag'], {t: (topics[t], len(recorded[t])) for t in topics})
    ParameterEvent = message_class('rcl_interfaces/msg/ParameterEvent')
    for topic, box in inboxes.items():
        messages, sent_ns = box.sent_snapshot()
        if topic == EVENTS:  # the player's own parameter events are not the bag's
            keep = [deserialize_message(m, ParameterEvent).node not in ('/player', '/timing_listener')
                    for m in messages]
            messages = [m for m, k in zip(messages, keep) if k]
            sent_ns = [t for t, k in zip(sent_ns, keep) if k]
        assert messages == [data for _, data in recorded[topic]], topic
        if len(messages) > 100:
            print('\n' + _check_timing(topic, sent_ns, [t for t, _ in recorded[topic]], 1.0))
    # then half speed on a clip of two topics: 0.5 s of bag time, at least 1 s after the first
    # load-cell sample, where the recording is densest (a busy 2-core machine can stall the
    # recorded bench for a moment, and a clip of a few messages says little about timing)
    clip = {WRENCH: topics[WRENCH], VOLTAGE: topics[VOLTAGE]}
    lo = _densest_window_start([t for t, _ in recorded[WRENCH]], recorded[WRENCH][0][0] + NS, NS // 2)
    expected = {t: [(log, data) for log, data in recorded[t] if lo <= log < lo + NS // 2]
                for t in clip}
    inboxes = _play(ros_graph, run['bag'], {t: (clip[t], len(expected[t])) for t in clip},
                    rate=0.5, start_offset_s=(lo - start_ns) / NS, duration_s=0.5,
                    topics=list(clip))
    for topic, box in inboxes.items():
        messages, sent_ns = box.sent_snapshot()
        assert messages == [data for _, data in expected[topic]], topic
        log_ns = [t for t, _ in expected[topic]]
        # half speed: the clip takes twice its recorded span (hand check of the ratio)
        ratio = (sent_ns[-1] - sent_ns[0]) / (log_ns[-1] - log_ns[0])
        assert ratio == pytest.approx(2.0, abs=0.05), topic
        print('\n' + _check_timing(topic, sent_ns, log_ns, 0.5))
