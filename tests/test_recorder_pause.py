"""The recorder's ``~/pause`` and ``~/resume`` services, called over DDS as ``ros2 service call`` does."""

from __future__ import annotations

import signal
import time

from rclpy.duration import Duration
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_bag import BagReader
from deap_bag.run_config import CONFIG_UPDATE_RECORD, LOG_TIME_KEY, config_from_record
from deap_common import cdr, rosutil


def _send(pub, first: int, count: int) -> None:
    """Publish ``first``.. and return once the recorder's reader has every one of them: the
    recorder's executor takes events in the order they came, so a service call sent after
    this is handled after these messages."""
    for k in range(first, first + count):
        pub.publish(Float64(data=float(k)))
        time.sleep(0.002)   # pacing of a 500 Hz stream, not synchronisation
    assert pub.wait_for_all_acked(Duration(seconds=10.0)), f'messages {first}.. not acknowledged'


def test_paused_messages_are_counted_not_written_and_each_pause_is_timed(ros_graph, tmp_path):
    probe = ros_graph.probe
    bag = tmp_path / 'paused'
    recorder = ros_graph.launch('deap_bench', 'recorder', params={
        'bag': str(bag), 'topics': ['/stream'], 'nodes': ['/absent'], 'config_timeout_s': 0.0,
        'start_paused': True})
    recorder.wait_output('paused: ros2 service call /recorder/resume std_srvs/srv/Trigger', timeout=30.0)
    pub = probe.publisher(Float64, '/stream', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(pub, 1, timeout=20.0)
    _send(pub, 0, 50)                                  # paused from the start: none of these
    resumed = probe.call(Trigger, '/recorder/resume', Trigger.Request())
    assert resumed.success and resumed.message.startswith('recording: '), resumed
    _send(pub, 50, 100)                                # written
    paused = probe.call(Trigger, '/recorder/pause', Trigger.Request())
    assert paused.success and paused.message.startswith('paused: '), paused
    again = probe.call(Trigger, '/recorder/pause', Trigger.Request())
    assert not again.success and again.message == 'already paused'
    _send(pub, 150, 50)                                # paused again: none of these
    probe.call(Trigger, '/recorder/resume', Trigger.Request())
    _send(pub, 200, 50)
    recorder.signal(signal.SIGINT)
    assert recorder.wait(15.0) == 0, recorder.output()[-3000:]

    with BagReader(bag) as reader:
        written = list(reader.iter_raw(['/stream']))
        records = list(reader.metadata_records)
    got = [cdr.decode_float64(m.data) for m in written]
    assert got == [float(k) for k in range(50, 150)] + [float(k) for k in range(200, 250)], got[:5]
    stats = next(config_from_record(d) for n, d in records if n == 'deap_bench.recorder_stats')
    assert stats['topics']['/stream']['paused'] == 100 and stats['topics']['/stream']['received'] == 150
    updates = [(int(d[LOG_TIME_KEY]), config_from_record(d)['recorder']['paused'])
               for n, d in records if n == CONFIG_UPDATE_RECORD and 'recorder.paused' in d]
    assert [p for _t, p in updates] == [False, True, False], updates
    stamps = [m.log_time_ns for m in written]
    assert updates[0][0] <= stamps[0] and stamps[99] <= updates[1][0] <= updates[2][0] <= stamps[100]
