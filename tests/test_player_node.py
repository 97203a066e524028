"""The player node on bags the test writes: another writer's rosbag2 MCAP bag, loops, bad arguments."""

from __future__ import annotations

import signal
import struct
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64, String

from deap_bag import BagWriter
from deap_testing.rosgraph import Inbox

MS = 1_000_000
T0 = 1_700_000_000_000_000_000
INFINITE = QosTime(sec=9223372036, nsec=854775807)


def float64_cdr(value: float) -> bytes:
    """std_msgs/Float64 in CDR by hand: the encapsulation header (0x0001, little endian,
    two bytes of options), then the double (aligned to 8 from the end of the header)."""
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def cdr_string(data: bytes) -> str:
    """std_msgs/String from CDR by hand: header, uint32 length (with the NUL), the text."""
    (length,) = struct.unpack_from('<I', data, 4)
    return data[8:8 + length - 1].decode()


def rosbag2_qos(reliability: QosReliability, durability: QosDurability) -> Qos:
    """A profile as ``ros2 bag record`` stores it from discovery (history unknown, depth 0)."""
    return Qos(QosHistory.UNKNOWN, 0, reliability, durability, INFINITE, INFINITE,
               QosLiveliness.AUTOMATIC, INFINITE, False)


def request(reliability: ReliabilityPolicy, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE):
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=reliability, durability=durability)


def raw_inbox(probe, msg_type, topic: str, qos: QoSProfile) -> Inbox:
    inbox = Inbox(topic)
    probe.node.create_subscription(msg_type, topic, inbox._add, qos, raw=True)
    return inbox


def write_rosbags_bag(path: Path) -> dict[str, list[bytes]]:
    """A rosbag2 (metadata version 9) MCAP bag written by rosbags, not by deap_bench: a
    latched String, a best-effort and a reliable Float64 topic, and a topic whose type is
    not installed. Returns the CDR bytes written per topic."""
    store = get_typestore(Stores.ROS2_JAZZY)
    F64, Str = store.types['std_msgs/msg/Float64'], store.types['std_msgs/msg/String']
    written: dict[str, list[bytes]] = {'/chatter': [], '/fast': [], '/slow': []}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store,
                                        offered_qos_profiles=[rosbag2_qos(
                                            QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)])
        fast = writer.add_connection('/fast', 'std_msgs/msg/Float64', typestore=store,
                                     offered_qos_profiles=[rosbag2_qos(
                                         QosReliability.BEST_EFFORT, QosDurability.VOLATILE)])
        slow = writer.add_connection('/slow', 'std_msgs/msg/Float64', typestore=store,
                                     offered_qos_profiles=[rosbag2_qos(
                                         QosReliability.RELIABLE, QosDurability.VOLATILE)])
        thing = writer.add_connection('/thing', 'no_such_pkg/msg/Thing', msgdef='int32 x\n',
                                      rihs01='RIHS01_' + '0' * 64)
        data = bytes(store.serialize_cdr(Str(data='hello'), 'std_msgs/msg/String'))
        writer.write(chatter, T0, data)
        written['/chatter'].append(data)
        for i in range(20):  # 40 ms apart: 0.76 s
            data = bytes(store.serialize_cdr(F64(data=float(i)), 'std_msgs/msg/Float64'))
            writer.write(fast, T0 + (i * 40 + 1) * MS, data)
            written['/fast'].append(data)
            if i % 10 == 0:
                data = bytes(store.serialize_cdr(F64(data=100.0 + i), 'std_msgs/msg/Float64'))
                writer.write(slow, T0 + (i * 40 + 2) * MS, data)
                written['/slow'].append(data)
        writer.write(thing, T0 + 3 * MS, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    return written


def test_plays_another_writers_bag_with_the_recorded_qos(ros_graph, tmp_path):
    bag = tmp_path / 'rosbags_mcap'
    written = write_rosbags_bag(bag)
    probe = ros_graph.probe
    inbox = {
        '/chatter': raw_inbox(probe, String, '/chatter',
                              request(ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)),
        '/fast': raw_inbox(probe, Float64, '/fast', request(ReliabilityPolicy.BEST_EFFORT)),
        '/slow': raw_inbox(probe, Float64, '/slow', request(ReliabilityPolicy.RELIABLE)),
    }
    player = ros_graph.launch('deap_bench', 'player', params={
        'bag': str(bag), 'wait_for_subscribers_s': 15.0, 'drain_timeout_s': 0.5})
    inbox['/chatter'].wait_count(1, timeout=30.0)
    offered = {t: probe.node.get_publishers_info_by_topic(t) for t in ('/chatter', '/fast', '/slow')}
    assert [i.qos_profile.durability for i in offered['/chatter']] == [DurabilityPolicy.TRANSIENT_LOCAL]
    assert [i.qos_profile.reliability for i in offered['/fast']] == [ReliabilityPolicy.BEST_EFFORT]
    assert [i.qos_profile.reliability for i in offered['/slow']] == [ReliabilityPolicy.RELIABLE]
    # a subscriber joining late still gets the latched message, as from the original
    late = raw_inbox(probe, String, '/chatter',
                     request(ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL))
    assert [cdr_string(m) for m in late.wait_count(1, timeout=10.0)] == ['hello']
    assert player.wait(30.0) == 0, player.output()
    # rosbags pads the String to 4 bytes, DDS delivers it without the padding: compare text
    assert [cdr_string(m) for m in inbox['/chatter'].snapshot()[0]] == ['hello']
    for topic in ('/fast', '/slow'):
        assert inbox[topic].wait_count(len(written[topic]), timeout=5.0) == written[topic], topic
    log = player.output()
    assert 'not playing /thing' in log and 'no_such_pkg/msg/Thing' in log
    assert 'played 23 messages' in log  # 1 + 20 + 2; /thing skipped


def test_loops_takes_a_live_rate_and_stops_on_sigint(ros_graph, tmp_path):
    bag = tmp_path / 'ticks'
    ticks = [float64_cdr(float(i)) for i in range(10)]
    with BagWriter(bag, fsync=False) as writer:
        writer.add_topic('/tick', 'std_msgs/msg/Float64')
        for i, data in enumerate(ticks):
            writer.write('/tick', data, T0 + i * 20 * MS)
    probe = ros_graph.probe
    inbox = raw_inbox(probe, Float64, '/tick', request(ReliabilityPolicy.RELIABLE))
    player = ros_graph.launch('deap_bench', 'player', params={
        'bag': str(bag), 'loop': True, 'wait_for_subscribers_s': 15.0})
    # each pass is the whole bag again, in order
    assert inbox.wait_count(25, timeout=30.0)[:25] == ticks + ticks + ticks[:5]
    result, = probe.set_parameters('/player', {'rate': '4.0'})
    assert result.successful, result.reason
    refused, = probe.set_parameters('/player', {'rate': '0.0'})
    assert not refused.successful and 'out of range' in refused.reason
    read_only, = probe.set_parameters('/player', {'bag': str(tmp_path)})
    assert not read_only.successful
    assert probe.get_parameters('/player', ['rate']) == {'rate': 4.0}
    count = len(inbox)
    inbox.wait_count(count + 30, timeout=10.0)
    assert player.alive()  # looping does not end by itself
    player.signal(signal.SIGINT)
    assert player.wait(10.0) == 0
    assert 'stopped before the end' in player.output()


def test_bad_arguments_exit_with_a_reason(ros_graph, tmp_path):
    not_a_bag = tmp_path / 'empty_dir'
    not_a_bag.mkdir()
    good = tmp_path / 'good'
    with BagWriter(good, fsync=False) as writer:
        writer.write('/a', float64_cdr(1.0), T0, msgtype='std_msgs/msg/Float64')
    runs = [
        ({}, 'bag is empty'),
        ({'bag': str(not_a_bag)}, 'is not a rosbag2 MCAP bag'),
        ({'bag': str(good), 'topics': ['/a', '/nope']}, "topics ['/nope'] are not in bag"),
    ]
    processes = [(ros_graph.launch('deap_bench', 'player', params=params), reason)
                 for params, reason in runs]
    for process, reason in processes:
        assert process.wait(30.0) == 1, process.output()
        assert reason in process.output(), process.output()


def test_publishes_the_bag_time_on_clock_when_asked(ros_graph, tmp_path):
    from rosgraph_msgs.msg import Clock
    bag = tmp_path / 'timed'
    with BagWriter(bag, fsync=False) as writer:
        for i in range(50):   # 20 ms apart: 0.98 s of bag time
            writer.write('/tick', float64_cdr(float(i)), T0 + i * 20 * MS, msgtype='std_msgs/msg/Float64')
    probe = ros_graph.probe
    clock = Inbox('/clock')
    probe.node.create_subscription(Clock, '/clock', clock._add,
                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    ticks = raw_inbox(probe, Float64, '/tick', request(ReliabilityPolicy.RELIABLE))
    player = ros_graph.launch('deap_bench', 'player', params={
        'bag': str(bag), 'clock_rate_hz': 100.0, 'wait_for_subscribers_s': 15.0, 'drain_timeout_s': 0.5})
    last_ns = T0 + 49 * 20 * MS

    def ns(m: Clock) -> int:
        return m.clock.sec * 1_000_000_000 + m.clock.nanosec

    # the last message's time once it is played
    clock.wait_for(lambda msgs: bool(msgs) and ns(msgs[-1]) == last_ns, 30.0, 'the last bag time on /clock')
    assert player.wait(30.0) == 0, player.output()
    assert len(ticks.wait_count(50, timeout=5.0)) == 50
    stamps = [ns(m) for m in clock.snapshot()[0]]
    assert stamps == sorted(stamps) and all(T0 <= t <= last_ns for t in stamps)
    assert len({t for t in stamps if T0 < t < last_ns}) >= 10   # it advanced while playing (100 Hz, ~1 s)
