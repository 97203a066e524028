"""Crash safety: a writer killed with SIGKILL, truncated and corrupted files, recovery."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as RosbagsReader

import deap_bench
from deap_bag import BagError, BagReader, BagWriter, bench_typestore
from deap_bag.recover import main as recover_main
from deap_bag.recover import recover_bag

STORE = bench_typestore()
F64 = STORE.types['std_msgs/msg/Float64']
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
SRC = str(Path(deap_bench.__file__).resolve().parents[1])

# Writes `n` ticks of 1 ms of bench time on three topics, as fast as it can, prints the
# stamp of the last message written, then waits to be killed.
CHILD = r'''
import sys
from deap_bag import BagWriter, bench_typestore
store = bench_typestore()
F64 = store.types['std_msgs/msg/Float64']
bag, n = sys.argv[1], int(sys.argv[2])
w = BagWriter(bag, config={'controller': {'type': 'pid', 'kp': 1.5}})
topics = ['/force_setpoint', '/hv_amplifier/command', '/hv_amplifier/voltage']
for t in topics:
    w.add_topic(t, 'std_msgs/msg/Float64')
last = None
for i in range(n):
    for k, t in enumerate(topics):
        last = 1_700_000_000_000_000_000 + i * 1_000_000 + k * 1000
        w.write(t, store.serialize_cdr(F64(data=float(i)), 'std_msgs/msg/Float64'), last)
print('WROTE', last, flush=True)
sys.stdin.read()
'''


def _run_and_kill(bag: Path, n: int) -> int:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get('PYTHONPATH', '')]))
    proc = subprocess.Popen([sys.executable, '-c', CHILD, str(bag), str(n)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()  # the child has written everything: the event we wait on
        assert line.startswith('WROTE'), line
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return int(line.split()[1])


@pytest.mark.parametrize('ticks', [1000, 1234])
def test_sigkill_loses_less_than_the_flush_interval(tmp_path, ticks):
    bag = tmp_path / 'killed'
    last_written = _run_and_kill(bag, ticks)
    assert last_written == T0 + (ticks - 1) * MS + 2000

    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    # rewritten at most every 5 s after a flush, never at close: the writer was killed
    assert info['message_count'] < 3 * ticks
    with pytest.raises(Exception):  # noqa: B017 - rosbags needs the footer a killed writer never wrote
        with RosbagsReader(bag) as rr:
            list(rr.messages())

    with BagReader(bag) as r:
        assert not r.complete
        assert 'without summary or footer' in r.problems[0]
        stamps = [m.log_time_ns for m in r.iter_raw()]
        values = [m.msg.data for m in r.iter_messages(['/force_setpoint'])]
        assert r.config == {'controller': {'type': 'pid', 'kp': 1.5}}
    # what was read is exactly the start of what was written ...
    expected = [T0 + i * MS + k * 1000 for i in range(ticks) for k in range(3)]
    assert stamps == expected[:len(stamps)]
    assert values == [float(i) for i in range(len(values))]
    # ... and it ends less than 50 ms of bench time before the last message written
    loss_ns = last_written - stamps[-1]
    assert 0 <= loss_ns < 50 * MS

    report = recover_bag(bag)
    assert report.output == tmp_path / 'killed_recovered'
    assert not report.was_complete
    assert report.messages == len(stamps)
    assert report.per_topic == {'/force_setpoint': len(values), '/hv_amplifier/command': len(stamps) // 3
                                + (len(stamps) % 3 > 1), '/hv_amplifier/voltage': len(stamps) // 3}
    assert report.duration_s == pytest.approx((stamps[-1] - T0) * 1e-9)
    with RosbagsReader(report.output) as rr:  # the recovered bag is a finished rosbag2 bag
        assert rr.message_count == len(stamps)
        assert [t for _, t, _ in rr.messages()] == stamps
    with BagReader(report.output) as r:
        assert r.complete and r.config == {'controller': {'type': 'pid', 'kp': 1.5}}
    info = yaml.safe_load((report.output / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(stamps)
    # the run's configuration, and that the source was unfinished: not a complete recording
    assert info['custom_data'] == {'controller.type': 'pid', 'controller.kp': '1.5',
                                   'deap_bench.recovery.complete': 'false',
                                   'deap_bench.recovery.lost_messages': '0',
                                   'deap_bench.recovery.lost_spans_ns': '',
                                   'deap_bench.recovery.lost_after_ns': info['custom_data'][
                                       'deap_bench.recovery.lost_after_ns']}
    with BagReader(report.output) as r:
        assert any('was recovered from an incomplete bag' in w for w in r.warnings)


def _finished_bag(path: Path, n: int = 300) -> Path:
    data = STORE.serialize_cdr(F64(data=1.0), 'std_msgs/msg/Float64')  # 12 bytes
    with BagWriter(path, fsync=False) as w:
        for i in range(n):
            w.write('/x', data, T0 + i * MS, msgtype='std_msgs/msg/Float64')
    return path / f'{path.name}_0.mcap'


def test_complete_messages_of_a_chunk_cut_short_are_salvaged(tmp_path):
    mcap = _finished_bag(tmp_path / 'b')
    with open(mcap, 'rb') as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    # flushes at 50, 100, ... 250 ms: chunks [0, 50], [51, 100], ... [251, 299] ms
    last = chunks[-1]  # holds messages 251..299, nothing else
    assert last.message_start_time == T0 + 251 * MS
    records_start = last.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + 8  # uncompressed, '' compression
    record = 9 + 22 + 12  # one Float64 message record
    cut = records_start + 17 * record + 20  # 17 whole records and part of the 18th
    data = mcap.read_bytes()[:cut]
    mcap.write_bytes(data)
    with BagReader(tmp_path / 'b') as r:
        assert not r.complete and 'needs' in r.problems[0]
        assert r.salvaged_message_count() == 17
        stamps = [m.log_time_ns for m in r.iter_raw()]
    assert stamps == [T0 + i * MS for i in range(251 + 17)]
    report = recover_bag(tmp_path / 'b', tmp_path / 'out')
    assert (report.messages, report.salvaged_messages) == (268, 17)
    assert report.lost_until_ns == T0 + 299 * MS  # the cut chunk's header says where it ended
    assert report.discarded_bytes == cut - last.chunk_start_offset


def test_zero_filled_tail_stops_the_scan_cleanly(tmp_path):
    mcap = _finished_bag(tmp_path / 'b')
    with open(mcap, 'rb') as fh:
        end_of_data = make_reader(fh).get_summary().chunk_indexes[-1].chunk_start_offset
    mcap.write_bytes(mcap.read_bytes()[:end_of_data] + bytes(4096))  # as after a power cut
    with BagReader(tmp_path / 'b') as r:
        assert 'invalid opcode 0x00' in r.problems[0]
        assert r.message_count == 251


def test_corrupted_chunk_fails_its_crc_and_costs_that_chunk_only(tmp_path):
    mcap = _finished_bag(tmp_path / 'b')
    with open(mcap, 'rb') as fh:
        second = make_reader(fh).get_summary().chunk_indexes[1]  # messages 51..100 ms
    data = bytearray(mcap.read_bytes())
    data[second.chunk_start_offset + second.chunk_length - 3] ^= 0xFF  # inside a message's payload
    mcap.write_bytes(bytes(data))
    with BagReader(tmp_path / 'b') as r:
        stamps = [m.log_time_ns for m in r.iter_raw()]
        (line,) = r.damage_lines()
    assert stamps == [T0 + i * MS for i in range(300) if not 51 <= i <= 100]
    assert f'byte {second.chunk_start_offset}: chunk fails its CRC check' in line
    assert 'lost 50 messages received 0.051 to 0.100 s into the bag (/x 50)' in line
    report = recover_bag(tmp_path / 'b', tmp_path / 'out')
    assert (report.messages, report.lost_messages) == (250, 50)
    assert report.lost_spans_ns == [(T0 + 51 * MS, T0 + 100 * MS)]
    assert not report.lossless and 'damaged: 1 part(s), 50 messages lost' in report.summary()


def test_recovering_a_complete_bag_copies_it(tmp_path):
    _finished_bag(tmp_path / 'b', n=40)
    report = recover_bag(tmp_path / 'b', tmp_path / 'copy')
    assert report.was_complete and report.messages == 40 and report.salvaged_messages == 0
    assert report.discarded_bytes == 0 and report.lost_until_ns is None
    with BagReader(tmp_path / 'copy') as a, BagReader(tmp_path / 'b') as b:
        assert list(a.iter_raw()) == list(b.iter_raw())


def test_topics_without_schema_are_reported_not_copied(tmp_path):
    from mcap.writer import Writer as McapWriter

    (tmp_path / 'b').mkdir()
    with open(tmp_path / 'b' / 'b_0.mcap', 'wb') as fh:
        w = McapWriter(fh)
        w.start(profile='ros2', library='x')
        sid = w.register_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data\n')
        good = w.register_channel('/good', 'cdr', sid, {})
        bare = w.register_channel('/bare', 'cdr', 0, {})  # schemaless
        data = STORE.serialize_cdr(F64(data=3.0), 'std_msgs/msg/Float64')
        for i in range(4):
            w.add_message(good, T0 + i, data, T0 + i)
            w.add_message(bare, T0 + i, b'raw', T0 + i)
        w.finish()
    report = recover_bag(tmp_path / 'b')
    assert report.per_topic == {'/good': 4}
    assert report.problems == ['topic /bare has no schema; not copied']


def test_recover_cli_reports_and_refuses_to_overwrite(tmp_path, capsys):
    _finished_bag(tmp_path / 'b', n=1001)
    assert recover_main([str(tmp_path / 'b'), '-o', str(tmp_path / 'r')]) == 0
    out = capsys.readouterr().out
    assert 'recovered:  1001 messages, 1.000 s of bench time' in out
    assert recover_main([str(tmp_path / 'b'), '-o', str(tmp_path / 'r')]) == 1
    assert 'exists' in capsys.readouterr().err
    assert recover_main([str(tmp_path / 'b'), '-o', str(tmp_path / 'r'), '--force']) == 0
    assert recover_main([str(tmp_path / 'nothing')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    (tmp_path / 'precious').mkdir()
    (tmp_path / 'precious' / 'thesis.txt').write_text('do not delete')
    with pytest.raises(FileExistsError, match='not a bag folder'):
        recover_bag(tmp_path / 'b', tmp_path / 'precious', overwrite=True)
    assert (tmp_path / 'precious' / 'thesis.txt').exists()
    (tmp_path / 'plain').mkdir()
    with pytest.raises(BagError):
        recover_bag(tmp_path / 'plain')


def test_recover_runs_as_a_module(tmp_path):
    _finished_bag(tmp_path / 'b', n=10)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get('PYTHONPATH', '')]))
    out = subprocess.run([sys.executable, '-m', 'deap_bag.recover', str(tmp_path / 'b')],
                         capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'recovered:  10 messages' in out.stdout
    assert 'RuntimeWarning' not in out.stderr
    assert (tmp_path / 'b_recovered' / 'metadata.yaml').exists()
