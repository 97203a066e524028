"""The recorder node against publishers the test controls: drop accounting, QoS, late nodes, bad parameters."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray, String

from deap_bag import BagReader
from deap_bag.run_config import config_from_record
from deap_common import rosutil
from deap_testing.rosgraph import process_state

PEER = """
import time, rclpy
from rclpy.executors import SingleThreadedExecutor
rclpy.init()
node = rclpy.create_node('late_peer')
node.declare_parameter('gain', 2.5)
executor = SingleThreadedExecutor()
executor.add_node(node)
while rclpy.ok():
    executor.spin_once(timeout_sec=0.1)
"""


def has_record(bag: Path, name: str) -> bool:
    """Whether the (unfinished) bag holds a metadata record ``name`` yet."""
    try:
        with BagReader(bag) as reader:
            return any(n == name for n, _ in reader.metadata_records)
    except (OSError, ValueError):
        return False


def stats_of(bag: Path) -> dict:
    with BagReader(bag) as reader:
        for name, data in reader.metadata_records:
            if name == 'deap_bench.recorder_stats':
                return config_from_record(data)
    raise AssertionError(f'{bag} has no recorder_stats record')


def recorder_qos(probe, topic: str):
    """The QoS the recorder's subscription on ``topic`` requests (None if none yet)."""
    for info in probe.node.get_subscriptions_info_by_topic(topic):
        if info.node_name == 'recorder':
            return info.qos_profile
    return None


def stop(process) -> None:
    process.signal(signal.SIGINT)
    assert process.wait(15.0) == 0, process.output()[-3000:]


#: Doubles in each message of the burst: 8 KB, so that the 1500 sent while the recorder is frozen
#: (12 MB) overflow its socket's receive buffer (the profile's 4 MiB, 8 MiB as the kernel counts
#: it) as well as the publisher's history of 100.
BURST_DOUBLES = 1000


def test_drops_are_counted_against_the_publisher(ros_graph, tmp_path):
    """A recorder frozen (SIGSTOP) while a depth-100 reliable publisher sends 1500 messages
    cannot take or acknowledge them: what neither the publisher's history (100) nor the
    transport's queue holds is dropped, and DDS reports each as lost to the recorder.
    received + lost is what the publisher sent, and received is what the bag holds."""
    probe = ros_graph.probe
    bag = tmp_path / 'drops'
    recorder = ros_graph.launch('deap_bench', 'recorder', params={
        'bag': str(bag), 'topics': ['/burst'], 'nodes': ['/absent'], 'config_timeout_s': 0.0})
    pub = probe.publisher(Float64MultiArray, '/burst', rosutil.SENSOR_PUB_QOS)  # keep last 100, reliable
    probe.wait_for_subscribers(pub, 1, timeout=20.0)
    sent = 0
    msg = Float64MultiArray(data=[0.0] * BURST_DOUBLES)

    def send(count: int) -> None:
        nonlocal sent
        for _ in range(count):
            msg.data[0] = float(sent)
            pub.publish(msg)
            sent += 1
            time.sleep(0.0005)  # pacing of a 2 kHz stream, not synchronisation

    send(200)
    recorder.signal(signal.SIGSTOP)
    try:
        send(1500)
    finally:
        recorder.signal(signal.SIGCONT)
    send(200)
    # a failure here (once in about ten suites, never alone) found the recorder silent after
    # SIGCONT; say what it was doing
    assert pub.wait_for_all_acked(Duration(seconds=15)), process_state(recorder.pid)
    stop(recorder)
    stats = stats_of(bag)['topics']['/burst']
    with BagReader(bag) as reader:
        values = [deserialize_message(m.data, Float64MultiArray).data[0] for m in reader.iter_raw(['/burst'])]
    assert stats['received'] == len(values)
    assert stats['lost'] > 0
    assert stats['received'] + stats['lost'] == sent == 1900
    assert values == sorted(values) and len(set(values)) == len(values)
    assert values[:200] == [float(i) for i in range(200)]
    assert values[-200:] == [float(i) for i in range(1700, 1900)]
    assert 'lost so far' in recorder.output()


def test_qos_follows_the_publishers_and_late_nodes_are_stored(ros_graph, tmp_path):
    probe = ros_graph.probe
    bag = tmp_path / 'qos'
    latched = probe.publisher(String, '/latched', rosutil.LATCHED_QOS)
    latched.publish(String(data='hello'))
    best_effort = probe.publisher(Float64, '/best_effort', qos_profile_sensor_data)
    reliable = probe.publisher(Float64, '/mixed', rosutil.RELIABLE_QOS)
    recorder = ros_graph.launch('deap_bench', 'recorder', params={
        'bag': str(bag), 'topics': ['/latched', '/best_effort', '/mixed', '/parameter_events'],
        'nodes': ['/absent', '/late_peer'], 'config_timeout_s': 0.5})
    probe.wait_until(lambda: all(recorder_qos(probe, t) is not None
                                 for t in ('/latched', '/best_effort', '/mixed')),
                     20.0, 'the recorder subscribed')
    assert recorder_qos(probe, '/latched').durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert recorder_qos(probe, '/best_effort').reliability == ReliabilityPolicy.BEST_EFFORT
    assert recorder_qos(probe, '/mixed').reliability == ReliabilityPolicy.RELIABLE
    probe.wait_for_subscribers(best_effort, 1)
    probe.wait_for_subscribers(reliable, 1)
    for i in range(5):
        best_effort.publish(Float64(data=float(i)))
    # a best-effort publisher appears on a topic recorded reliably: it cannot match
    late_best_effort = probe.publisher(Float64, '/mixed', qos_profile_sensor_data)
    probe.wait_until(lambda: 'incompatible QoS' in recorder.output(), 20.0,
                     'the recorder to report the incompatible publisher', poll_s=0.05)
    for _ in range(3):
        late_best_effort.publish(Float64(data=-1.0))
    reliable.publish(Float64(data=10.0))
    reliable.publish(Float64(data=11.0))
    # a bench node started after the configuration record was written
    probe.wait_until(lambda: has_record(bag, 'deap_bench.config'), 20.0,
                     'the configuration record', poll_s=0.05)
    ros_graph.launch_python(PEER, name='late_peer')
    probe.wait_until(lambda: 'parameters of /late_peer stored' in recorder.output(), 20.0,
                     'the late node parameters', poll_s=0.05)
    reliable.wait_for_all_acked(Duration(seconds=10))
    best_effort.wait_for_all_acked(Duration(seconds=1))
    stop(recorder)

    with BagReader(bag) as reader:
        topics = reader.topics
        data = {t: [m.msg.data for m in reader.iter_messages([t])]
                for t in ('/latched', '/best_effort', '/mixed')}
        config, updates = reader.config, reader.config_updates
    assert data['/latched'] == ['hello']
    assert data['/best_effort'] == [0.0, 1.0, 2.0, 3.0, 4.0]  # best effort, but on one machine
    assert data['/mixed'] == [10.0, 11.0]  # nothing from the incompatible publisher
    assert [p.durability for p in topics['/latched'].offered_qos_profiles] == ['transient_local']
    assert [p.reliability for p in topics['/best_effort'].offered_qos_profiles] == ['best_effort']
    assert [p.reliability for p in topics['/mixed'].offered_qos_profiles] == ['reliable']
    stats = stats_of(bag)['topics']
    assert stats['/mixed']['incompatible'] == 1 and stats['/mixed']['lost'] == 0
    assert stats['/best_effort']['reliability'] == 'best_effort'
    assert stats['/latched']['durability'] == 'transient_local'
    # configuration: written after 0.5 s without the absent nodes; the late one is an update
    assert config['nodes'] == {} and config['nodes_missing'] == ['/absent', '/late_peer']
    assert 'profile' not in config and 'controller' not in config
    late = [u['nodes']['/late_peer'] for _, u in updates if '/late_peer' in u.get('nodes', {})]
    assert any(values.get('gain') == 2.5 for values in late)


def test_bad_parameters_stop_the_recorder_with_a_reason(ros_graph, tmp_path):
    existing = tmp_path / 'exists'
    existing.mkdir()
    runs = [
        (ros_graph.launch('deap_bench', 'recorder', params={'bag': str(existing)}),
         'exists already'),
        (ros_graph.launch('deap_bench', 'recorder', params={
            'bag': str(tmp_path / 'a'), 'topics': ['load cell/wrench']}), 'names like "x/y" or "/x/y"'),
        (ros_graph.launch('deap_bench', 'recorder', params={
            'bag': str(tmp_path / 'b'), 'compression': 'bz2'}), 'compression must be one of'),
    ]
    for process, reason in runs:
        assert process.wait(30.0) == 1, process.output()
        assert reason in process.output()
    assert not (tmp_path / 'a').exists() and not (tmp_path / 'b').exists()
