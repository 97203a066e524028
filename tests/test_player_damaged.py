"""The player on damaged bags: it logs each damaged part in one line and plays the rest;
an unusable bag ends the process with one error line and exit status 1."""

from __future__ import annotations

import struct

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from deap_bag import BagReader, BagWriter
from deap_testing.rosgraph import Inbox

MS = 1_000_000
T0 = 1_700_000_000_000_000_000


def float64_cdr(value: float) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def test_plays_every_chunk_but_the_damaged_one_and_says_so(ros_graph, tmp_path):
    bag = tmp_path / 'ticks'
    ticks = [float64_cdr(float(i)) for i in range(60)]
    with BagWriter(bag, fsync=False) as writer:  # a chunk every 50 ms: 5 ticks each
        writer.add_topic('/tick', 'std_msgs/msg/Float64')
        for i, data in enumerate(ticks):
            writer.write('/tick', data, T0 + i * 10 * MS)
    with BagReader(bag) as r:
        seg = r.scans[0].segments[4]
    mcap = bag / 'ticks_0.mcap'
    raw = bytearray(mcap.read_bytes())
    raw[seg.data_start + seg.data_size - 2] ^= 0x01
    mcap.write_bytes(bytes(raw))
    expected = [d for i, d in enumerate(ticks) if not seg.start_ns <= T0 + i * 10 * MS <= seg.end_ns]
    assert 0 < len(ticks) - len(expected) < 10

    inbox = Inbox('/tick')
    ros_graph.probe.node.create_subscription(
        Float64, '/tick', inbox._add,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    player = ros_graph.launch('deap_bench', 'player', params={
        'bag': str(bag), 'wait_for_subscribers_s': 15.0, 'drain_timeout_s': 1.0})
    assert player.wait(60.0) == 0, player.output()
    assert inbox.wait_count(len(expected), timeout=5.0) == expected
    log = player.output()
    assert 'Traceback' not in log
    warnings = [line for line in log.splitlines() if 'WARN' in line and 'fails its CRC check' in line]
    assert len(warnings) == 1, log
    assert f'{mcap}: byte {seg.offset}: chunk fails its CRC check' in warnings[0]
    assert f'lost {len(ticks) - len(expected)} messages' in warnings[0]
    assert f'played {len(expected)} messages' in log


def test_an_unusable_bag_is_one_error_line_and_exit_1(ros_graph, tmp_path):
    bag = tmp_path / 'broken'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information: \xff\xfe\n')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'\x00' * 64)
    for path, reason in ((bag, 'is not UTF-8 text'), (garbage, 'bad magic')):
        player = ros_graph.launch('deap_bench', 'player', params={'bag': str(path)})
        assert player.wait(30.0) == 1, player.output()
        log = player.output()
        assert 'Traceback' not in log
        errors = [line for line in log.splitlines() if line.startswith('error:')]
        assert len(errors) == 1 and reason in errors[0], log
