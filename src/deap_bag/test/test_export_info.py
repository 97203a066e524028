"""A bag's topics out as CSV, Parquet and pandas (deap_bag.export), and what it holds as
``ros2 bag info`` prints it (deap_bag.info)."""

from __future__ import annotations

import csv
import json
import re
import time

import pyarrow.parquet as pq
import pytest
import yaml

from deap_bag import BagReader, BagWriter, bench_typestore
from deap_bag.export import export, file_name, to_dataframe, topic_table
from deap_bag.export import main as export_main
from deap_bag.info import file_size_text, info_text, time_point_text
from deap_bag.info import main as info_main

STORE = bench_typestore()
T = STORE.types
T0 = 1_798_084_800_000_000_000  # 2026-12-24 04:00:00 UTC [ns]
N = 20


def _wrench(i: int):
    v3 = T['geometry_msgs/msg/Vector3']
    ns = T0 + i * 1_000_000 - 400_000   # stamped 0.4 ms before it is received
    return T['geometry_msgs/msg/WrenchStamped'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id='load_cell'),
        wrench=T['geometry_msgs/msg/Wrench'](force=v3(x=0.0, y=3.0 + 0.001 * i, z=0.0), torque=v3(x=0.0, y=0.0, z=0.0)))


def _diagnostics(i: int):
    kv = T['diagnostic_msgs/msg/KeyValue']
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](level=b'\x00'[0], name='hv_amplifier', message='ok',
                                                       hardware_id='sim', values=[kv(key='state', value='active')])
    return T['diagnostic_msgs/msg/DiagnosticArray'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id=''),
        status=[status] * (i % 2))


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run'
    with BagWriter(path, fsync=False) as w:
        for i in range(N):
            t = T0 + i * 1_000_000
            w.write('/load_cell/wrench', STORE.serialize_cdr(_wrench(i), 'geometry_msgs/msg/WrenchStamped'), t,
                    msgtype='geometry_msgs/msg/WrenchStamped')
            setpoint = T['std_msgs/msg/Float64'](data=3.0 + i)
            w.write('/force_setpoint', STORE.serialize_cdr(setpoint, 'std_msgs/msg/Float64'), t + 100,
                    msgtype='std_msgs/msg/Float64')
            if i % 5 == 0:
                w.write('/diagnostics', STORE.serialize_cdr(_diagnostics(i), 'diagnostic_msgs/msg/DiagnosticArray'),
                        t + 200, msgtype='diagnostic_msgs/msg/DiagnosticArray')
    return path


def test_a_topic_is_a_table_of_receive_time_stamp_and_flattened_fields(bag):
    with BagReader(bag) as reader:
        table = topic_table(reader, '/load_cell/wrench')
    assert table.column_names[:2] == ['log_time_ns', 'stamp_ns']
    assert {'header.frame_id', 'wrench.force.y', 'wrench.torque.z'} <= set(table.column_names)
    rows = table.to_pylist()
    assert [r['log_time_ns'] for r in rows] == [T0 + i * 1_000_000 for i in range(N)]
    assert all(r['log_time_ns'] - r['stamp_ns'] == 400_000 for r in rows)
    assert [r['wrench.force.y'] for r in rows] == [3.0 + 0.001 * i for i in range(N)]
    assert rows[0]['header.frame_id'] == 'load_cell'


def test_a_type_with_sequences_keeps_them_as_json(bag):
    with BagReader(bag) as reader:
        rows = topic_table(reader, '/diagnostics').to_pylist()
    assert len(rows) == 4 and rows[1]['stamp_ns'] == 5_000_000_000
    assert json.loads(rows[0]['status']) == []
    (status,) = json.loads(rows[1]['status'])
    assert status['name'] == 'hv_amplifier' and status['values'] == [{'key': 'state', 'value': 'active'}]


def test_export_writes_one_file_per_topic_in_both_formats(bag, tmp_path):
    lines: list[str] = []
    paths = export(bag, tmp_path / 'csv', 'csv', say=lambda *a, **k: lines.append(' '.join(map(str, a))))
    assert sorted(p.name for p in paths) == ['diagnostics.csv', 'force_setpoint.csv', 'load_cell__wrench.csv']
    with open(tmp_path / 'csv' / 'force_setpoint.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert [float(r['data']) for r in rows] == [3.0 + i for i in range(N)]
    assert '/force_setpoint: 20 messages, 2 columns' in '\n'.join(lines)
    (path,) = export(bag, tmp_path / 'pq', 'parquet', ['/load_cell/wrench'], say=lambda *a, **k: None)
    assert path.name == file_name('/load_cell/wrench', 'parquet') == 'load_cell__wrench.parquet'
    assert pq.read_table(path).column('wrench.force.y').to_pylist()[-1] == pytest.approx(3.0 + 0.001 * (N - 1))


def test_to_dataframe_is_indexed_by_receive_time(bag):
    frame = to_dataframe(bag, '/load_cell/wrench')
    assert frame.index.name == 'log_time_ns' and len(frame) == N
    assert frame['wrench.force.y'].iloc[-1] == pytest.approx(3.0 + 0.001 * (N - 1))


def test_the_export_command_says_what_is_wrong_in_one_line(bag, tmp_path, capsys):
    assert export_main([str(bag), '--topics', '/nope', '-o', str(tmp_path / 'x')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no topic /nope' in err[0] and '/load_cell/wrench' in err[0]
    assert export_main([str(tmp_path / 'missing')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    assert export_main([str(bag), '--format', 'parquet', '-o', str(tmp_path / 'ok')]) == 0
    assert (tmp_path / 'ok' / 'diagnostics.parquet').is_file()


def test_info_prints_what_ros2_bag_info_prints(bag, capsys):
    assert info_main([str(bag)]) == 0
    out = capsys.readouterr().out
    lines = out.split('\n')
    assert lines[0] == ''
    assert lines[1] == 'Files:             run_0.mcap'
    assert re.fullmatch(r'Bag size:          \d+\.\d KiB', lines[2])
    assert lines[3:6] == ['Storage id:        mcap', 'ROS Distro:        jazzy', 'Duration:          0.019000100s']
    assert lines[6] == 'Start:             ' + time_point_text(T0)
    assert lines[9] == ('Topic information: Topic: /load_cell/wrench | Type: geometry_msgs/msg/WrenchStamped | '
                        'Count: 20 | Serialization Format: cdr')
    assert lines[10].startswith(' ' * 19 + 'Topic: /force_setpoint | Type: std_msgs/msg/Float64 | Count: 20 |')
    assert lines[8] == 'Messages:          44'
    assert lines[-3:] == ['Service:           0', 'Service information: ', '']


def test_the_time_and_size_texts_are_rosbag2s():
    local = time.localtime(T0 // 10**9)
    assert time_point_text(T0 + 5) == (time.strftime('%b %e %Y %H:%M:%S', local) + '.000000005 '
                                       '(1798084800.000000005)')
    assert [file_size_text(n) for n in (512, 1536, 5 * 1024**2)] == ['512 B', '1.5 KiB', '5.0 MiB']


def test_info_of_a_killed_recording_counts_the_files_and_says_the_metadata_disagrees(bag, tmp_path, capsys):
    import shutil
    killed = tmp_path / 'killed'
    shutil.copytree(bag, killed)
    meta_path = killed / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    meta['rosbag2_bagfile_information']['message_count'] = 0
    meta_path.write_text(yaml.safe_dump(meta))
    assert info_main([str(killed), '--qos']) == 0
    captured = capsys.readouterr()
    assert 'Messages:          44' in captured.out
    assert 'metadata.yaml says 0 messages, the files hold 44' in captured.err
    with BagReader(killed) as reader:
        assert 'Messages:          44' in info_text(reader)
    assert info_main([str(killed), '-t']) == 0
    assert capsys.readouterr().out.split() == ['/load_cell/wrench', '/force_setpoint', '/diagnostics']
