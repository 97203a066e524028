"""BagWriter -> BagReader round trip, and the bag read independently by rosbags and mcap."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2 import Reader as RosbagsReader

from deap_bag import SENSOR_DATA_QOS, BagError, BagReader, BagWriter, QosProfile, bench_typestore
from deap_bag.columnar import UnsupportedLayout, decode_columns, header_stamp_ns, supports_columns

STORE = bench_typestore()
T = STORE.types
T0 = 1_700_000_000_000_000_000  # ns


def _stamp(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int, frame: str = 'load_cell'):
    return T['std_msgs/msg/Header'](stamp=_stamp(ns), frame_id=frame)


def sample(msgtype: str, i: int):
    """A message of each bench type whose values depend on i."""
    ns = T0 + i * 1_000_000
    if msgtype == 'std_msgs/msg/Float64':
        return T[msgtype](data=0.25 * i - 1.0)
    if msgtype == 'std_msgs/msg/String':
        return T[msgtype](data='é' * (i % 3) + f'msg {i}')
    if msgtype == 'geometry_msgs/msg/WrenchStamped':
        v3 = T['geometry_msgs/msg/Vector3']
        return T[msgtype](header=_header(ns), wrench=T['geometry_msgs/msg/Wrench'](
            force=v3(x=0.0, y=3.0 + 0.001 * i, z=-1.0), torque=v3(x=0.5, y=0.0, z=float(i))))
    if msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
        kv = T['diagnostic_msgs/msg/KeyValue']
        st = T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=bytes([i % 3])[0], name='hv_amplifier', message='ok' if i % 2 else 'stale load cell',
            hardware_id='hv0', values=[kv(key='voltage_v', value=str(100 * i))])
        return T[msgtype](header=_header(ns, ''), status=[st] * (i % 3))
    if msgtype == 'rcl_interfaces/msg/ParameterEvent':
        pv = T['rcl_interfaces/msg/ParameterValue'](
            type=3, bool_value=False, integer_value=0, double_value=0.1 * i, string_value='',
            byte_array_value=np.array([], dtype=np.uint8), bool_array_value=np.array([], dtype=bool),
            integer_array_value=np.array([], dtype=np.int64), double_array_value=np.array([], dtype=np.float64),
            string_array_value=[])
        return T[msgtype](stamp=_stamp(ns), node='/force_controller', new_parameters=[],
                          changed_parameters=[T['rcl_interfaces/msg/Parameter'](name='kp', value=pv)],
                          deleted_parameters=[])
    if msgtype == 'deap_msgs/msg/ControllerState':
        return T[msgtype](
            header=_header(ns), controller_type='pid' if i % 2 else 'nonlinear', setpoint_n=3.0,
            measured_force_n=3.0 + 0.01 * i, error_n=-0.01 * i, p_term_v=0.1, i_term_v=0.2 * i,
            d_term_v=-0.3, gain_factor=1.0 if i % 2 else 0.002, raw_gain_factor=math.nan,
            thickness_estimate_m=math.nan, electrostatic_force_estimate_n=math.nan,
            command_v=4.0 + i, saturated=bool(i % 3 == 0), fault=bool(i == 4),
            fault_reason='stale load cell' if i == 4 else '', actuator_live=i != 4,
            actuator_reason='hv_amplifier is inactive' if i == 4 else '', applied_v_sig_v=4.0 + i)
    if msgtype == 'deap_msgs/msg/ActuatorState':
        return T[msgtype](
            header=_header(ns, 'film'), voltage_v=100.0 * i, force_n=4.5 - 0.01 * i,
            load_cell_force_n=4.5 - 0.011 * i, electrostatic_force_n=0.01 * i, thickness_m=21.7e-6,
            stretch_x=5.0, stretch_y=4.6,
            electric_field_v_per_m=100.0 * i / 21.7e-6, maxwell_pressure_pa=1.5 * i, breakdown=i == 5)
    raise AssertionError(msgtype)


TOPICS = {
    '/force_setpoint': 'std_msgs/msg/Float64',
    '/notes': 'std_msgs/msg/String',
    '/load_cell/wrench': 'geometry_msgs/msg/WrenchStamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/controller/state': 'deap_msgs/msg/ControllerState',
    '/sim/actuator_state': 'deap_msgs/msg/ActuatorState',
}
CONFIG = {'controller': {'type': 'nonlinear', 'kp': 0.8, 'ti_s': 0.25, 'td_s': 0.0},
          'model': {'nu': 0.4999, 'layers': 2}, 'profile': [[1.0, 3.5], [4.0, 3.0]],
          'git_revision': 'abc123', 'armed': True}
N_PER_TOPIC = 12


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    """A bag with every bench type, interleaved; returns (path, [(topic, type, t, cdr)])."""
    path = tmp_path_factory.mktemp('bags') / 'run1'
    expected = []
    with BagWriter(path, config=CONFIG, fsync=False) as w:
        w.add_topic('/load_cell/wrench', TOPICS['/load_cell/wrench'], qos=SENSOR_DATA_QOS)
        for i in range(N_PER_TOPIC):
            for k, (topic, msgtype) in enumerate(TOPICS.items()):
                t = T0 + i * 1_000_000 + k * 1000
                data = STORE.serialize_cdr(sample(msgtype, i), msgtype)
                w.write(topic, data, t, msgtype=msgtype)
                expected.append((topic, msgtype, t, data))
        w.record_config_change({'controller': {'kp': 0.9}}, T0 + 5_000_000)
    return path, expected


def test_raw_round_trip_keeps_bytes_and_order(written):
    path, expected = written
    with BagReader(path) as r:
        got = [tuple(m) for m in r.iter_raw()]
    assert got == expected


def test_decoded_values_round_trip_for_every_type(written):
    path, _ = written
    with BagReader(path) as r:
        msgs = {}
        for m in r.iter_messages():
            msgs.setdefault(m.topic, []).append(m.msg)
    assert set(msgs) == set(TOPICS)
    assert all(len(v) == N_PER_TOPIC for v in msgs.values())
    i = 7
    assert msgs['/force_setpoint'][i].data == 0.25 * 7 - 1.0
    assert msgs['/notes'][i].data == 'é' + 'msg 7'
    w = msgs['/load_cell/wrench'][i]
    assert (w.wrench.force.y, w.wrench.torque.z, w.header.frame_id) == (3.0 + 0.007, 7.0, 'load_cell')
    assert w.header.stamp.nanosec == (T0 + 7_000_000) % 10**9
    d = msgs['/diagnostics'][i]
    assert len(d.status) == 1 and d.status[0].message == 'ok' and d.status[0].values[0].value == '700'
    pe = msgs['/parameter_events'][i]
    assert pe.changed_parameters[0].name == 'kp' and pe.changed_parameters[0].value.double_value == 0.1 * 7
    cs = msgs['/controller/state'][4]
    assert (cs.controller_type, cs.fault, cs.fault_reason, cs.command_v) == ('nonlinear', True, 'stale load cell', 8.0)
    assert math.isnan(cs.thickness_estimate_m)
    a = msgs['/sim/actuator_state'][5]
    assert (a.breakdown, a.voltage_v, a.header.frame_id) == (True, 500.0, 'film')


def test_reader_reports_counts_times_config(written):
    path, _ = written
    with BagReader(path) as r:
        assert r.complete and r.problems == []
        assert r.message_count == N_PER_TOPIC * len(TOPICS)
        assert r.start_ns == T0
        assert r.end_ns == T0 + (N_PER_TOPIC - 1) * 1_000_000 + (len(TOPICS) - 1) * 1000
        assert {t: i.msgtype for t, i in r.topics.items()} == TOPICS
        assert r.topics['/load_cell/wrench'].offered_qos_profiles == [SENSOR_DATA_QOS]
        assert r.config == CONFIG
        assert r.config_updates == [(T0 + 5_000_000, {'controller': {'kp': 0.9}})]


def test_rosbags_reads_the_bag_independently(written):
    path, expected = written
    with RosbagsReader(path) as r:
        assert r.message_count == len(expected)
        assert {c.topic: c.msgtype for c in r.connections} == TOPICS
        got = [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in r.messages()]
        assert r.storage.metadata.custom['controller.kp'] == '0.8'
        assert r.ros_distro == 'jazzy'
    assert got == expected


def test_mcap_library_reads_schemas_encodings_metadata(written):
    path, expected = written
    with open(path / 'run1_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == set(TOPICS.values())
        assert all(s.encoding == 'ros2msg' for s in schemas.values())
        ws = schemas['geometry_msgs/msg/WrenchStamped'].data.decode()
        assert ws.startswith('std_msgs/Header header\ngeometry_msgs/Wrench wrench\n')
        assert '=' * 80 + '\nMSG: geometry_msgs/Vector3\n' in ws
        assert 'string CONTROLLER_PID=pid' in schemas['deap_msgs/msg/ControllerState'].data.decode()
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['history'] == 'unknown'
        wrench = next(c for c in summary.channels.values() if c.topic == '/load_cell/wrench')
        assert yaml.safe_load(wrench.metadata['offered_qos_profiles'])[0]['reliability'] == 'best_effort'
        assert summary.statistics.message_count == len(expected)
        # rosbag2's own record: bag metadata at open and (final) at close
        records = [(m.name, m.metadata) for m in reader.iter_metadata()]
        rosbag2 = [md for name, md in records if name == 'rosbag2']
        assert len(rosbag2) == 2
        final = yaml.safe_load(rosbag2[-1]['serialized_metadata'])
        assert final['version'] == 9 and final['message_count'] == len(expected)
        assert [n for n, _ in records].count('deap_bench.config') == 1
        got = [(c.topic, s.name, m.log_time, m.data) for s, c, m in reader.iter_messages(log_time_order=True)]
    assert got == expected


def test_metadata_yaml_has_rosbag2_jazzy_fields(written):
    path, expected = written
    doc = yaml.safe_load((path / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                          'topics_with_message_count', 'compression_format', 'compression_mode',
                          'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run1_0.mcap']
    duration = expected[-1][2] - T0
    assert info['duration'] == {'nanoseconds': duration}
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert info['message_count'] == len(expected)
    assert info['files'] == [{'path': 'run1_0.mcap', 'starting_time': {'nanoseconds_since_epoch': T0},
                              'duration': {'nanoseconds': duration}, 'message_count': len(expected)}]
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['custom_data']['controller.type'] == 'nonlinear'
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TOPICS)
    meta = topics['/load_cell/wrench']['topic_metadata']
    assert meta['type'] == 'geometry_msgs/msg/WrenchStamped' and meta['serialization_format'] == 'cdr'
    # v9: a list of profiles with rmw's policy strings, infinite durations as rmw writes them
    assert meta['offered_qos_profiles'] == [{
        'history': 'unknown', 'depth': 0, 'reliability': 'best_effort', 'durability': 'volatile',
        'deadline': {'sec': 9223372036, 'nsec': 854775807}, 'lifespan': {'sec': 9223372036, 'nsec': 854775807},
        'liveliness': 'automatic', 'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
        'avoid_ros_namespace_conventions': False}]
    # hash rosidl generates for geometry_msgs/msg/WrenchStamped (Jazzy)
    assert meta['type_description_hash'] == (
        'RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77')
    assert all(t['message_count'] == N_PER_TOPIC for t in topics.values())


def test_metadata_yaml_exists_as_soon_as_the_bag_is_open(tmp_path):
    w = BagWriter(tmp_path / 'b', fsync=False)
    try:
        info = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert info['message_count'] == 0 and info['topics_with_message_count'] == []
        assert info['starting_time']['nanoseconds_since_epoch'] == 2**63 - 1  # rosbag2's empty value
        w.add_topic('/x', 'std_msgs/msg/Float64')
        info = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert [t['topic_metadata']['name'] for t in info['topics_with_message_count']] == ['/x']
    finally:
        w.close()


def test_flush_interval_closes_a_chunk_every_50ms_of_bench_time(tmp_path):
    data = STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')
    unflushed = []
    with BagWriter(tmp_path / 'b', fsync=False, clock=lambda: 0.0) as w:  # bench time only
        for i in range(1000):  # 1 s of bench time at 1 kHz
            w.write('/x', data, T0 + i * 1_000_000, msgtype='std_msgs/msg/Float64')
            unflushed.append(w.end_ns - (w.flushed_until_ns if w.flushed_until_ns is not None else T0))
        # a flush each time 50 ms of bench time have passed since the last one: at 50, 100, ... 950 ms
        assert w.flush_count == 19
    # what a SIGKILL would lose at any moment: less than 50 ms of bench time
    assert max(unflushed) == 49_000_000
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) == 20  # the 19 flushes and the rest at close
    assert [c.message_start_time - T0 for c in chunks[:3]] == [0, 51_000_000, 101_000_000]
    assert [c.message_end_time - T0 for c in chunks[:3]] == [50_000_000, 100_000_000, 150_000_000]


def test_fsync_runs_in_the_background(tmp_path):
    data = STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')
    w = BagWriter(tmp_path / 'b', clock=lambda: 0.0)  # fsync=True is the default
    for i in range(200):
        w.write('/x', data, T0 + i * 1_000_000, msgtype='std_msgs/msg/Float64')
    assert w.flush_count == 3
    w.close()
    assert w.fsync_count >= 1  # requests coalesce; the last one may be absorbed by close()'s own fsync
    with BagReader(tmp_path / 'b') as r:
        assert r.complete and r.message_count == 200


def test_wall_time_bounds_the_chunk_when_bench_time_stands_still(tmp_path):
    now = [100.0]
    data = STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')
    with BagWriter(tmp_path / 'b', fsync=False, clock=lambda: now[0]) as w:
        w.write('/x', data, T0, msgtype='std_msgs/msg/Float64')
        now[0] += 0.049
        w.write('/x', data, T0, msgtype='std_msgs/msg/Float64')  # e.g. sim time paused
        w.poll()
        assert w.flush_count == 0
        now[0] += 0.002  # 51 ms of wall time since the chunk opened
        w.poll()  # no message arrives: the recorder's timer flushes
        assert w.flush_count == 1 and w.flushed_until_ns == T0
        w.write('/x', data, T0, msgtype='std_msgs/msg/Float64')
        now[0] += 0.051
        w.write('/x', data, T0 + 1, msgtype='std_msgs/msg/Float64')  # flushed by write itself
        assert w.flush_count == 2 and w.flushed_until_ns == T0 + 1


def test_flush_bytes_bounds_the_chunk_size(tmp_path):
    data = b'\x00\x01\x00\x00' + struct.pack('<I', 996) + b'x' * 995 + b'\x00'  # a 1004-byte String
    with BagWriter(tmp_path / 'b', fsync=False, flush_bytes=10_000, clock=lambda: 0.0) as w:
        for i in range(100):  # all within 1 ms of bench time
            w.write('/s', data, T0 + i, msgtype='std_msgs/msg/String')
        assert w.flush_count == 10  # 1035 bytes per record: a flush every 10 messages


def test_unchanged_qos_and_type_hash_for_deap_msgs(tmp_path):
    with BagWriter(tmp_path / 'b', fsync=False) as w:
        w.add_topic('/controller/state', 'deap_msgs/msg/ControllerState')
        w.add_topic('/controller/state', 'deap_msgs/msg/ControllerState')  # again: no-op
        with pytest.raises(ValueError, match='was added with type'):
            w.add_topic('/controller/state', 'std_msgs/msg/Float64')
    with BagReader(tmp_path / 'b') as r:
        info = r.topics['/controller/state']
        # the hash rosidl generated for deap_msgs/msg/ControllerState at build time
        assert info.type_description_hash == _rosidl_hash('ControllerState')
        assert info.offered_qos_profiles == [QosProfile()]


def test_writer_error_paths(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'exists')
    with pytest.raises(ValueError, match='flush_interval_s'):
        BagWriter(tmp_path / 'a', flush_interval_s=0)
    with pytest.raises(ValueError, match='flush_bytes'):
        BagWriter(tmp_path / 'a', flush_bytes=0)
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'a', compression='bz2')
    assert not (tmp_path / 'a').exists()
    w = BagWriter(tmp_path / 'b', fsync=False)
    with pytest.raises(ValueError, match='was not added'):
        w.write('/nope', b'\x00\x01\x00\x00', T0)
    with pytest.raises(ValueError, match='absolute name'):
        w.add_topic('relative', 'std_msgs/msg/Float64')
    with pytest.raises(ValueError, match='pkg/msg/Type'):
        w.add_topic('/x', 'Float64')
    with pytest.raises(ValueError, match='not known'):
        w.add_topic('/x', 'nope_msgs/msg/Nope')
    with pytest.raises(ValueError, match='log_time_ns'):
        w.write('/x', b'\x00\x01\x00\x00' + bytes(8), -1, msgtype='std_msgs/msg/Float64')
    with pytest.raises(ValueError, match='strings'):
        w.add_metadata('m', {'a': 1})
    w.close()
    w.close()  # idempotent
    with pytest.raises(ValueError, match='closed'):
        w.write('/x', b'\x00\x01\x00\x00' + bytes(8), T0)


def test_zstd_chunks_read_back(tmp_path):
    data = STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=2.5), 'std_msgs/msg/Float64')
    with BagWriter(tmp_path / 'z', compression='zstd', fsync=False) as w:
        for i in range(200):
            w.write('/x', data, T0 + i * 1_000_000, msgtype='std_msgs/msg/Float64')
    with BagReader(tmp_path / 'z') as r:
        assert [m.msg.data for m in r.iter_messages()] == [2.5] * 200
    with RosbagsReader(tmp_path / 'z') as rr:
        assert rr.message_count == 200


def test_topic_filter_and_time_window(written):
    path, expected = written
    with BagReader(path) as r:
        got = list(r.iter_raw(['/force_setpoint'], start_ns=T0 + 2_000_000, stop_ns=T0 + 5_000_000))
        with pytest.raises(ValueError, match='not in bag'):
            list(r.iter_raw(['/missing']))
    want = [e for e in expected if e[0] == '/force_setpoint' and T0 + 2_000_000 <= e[2] < T0 + 5_000_000]
    assert [tuple(m) for m in got] == want and len(want) == 3


def test_columns_equal_per_message_deserialisation(written):
    path, _ = written
    with BagReader(path) as r:
        cols = r.read_columns(['/controller/state', '/load_cell/wrench', '/sim/actuator_state', '/missing'])
        msgs = [m.msg for m in r.iter_messages(['/controller/state'])]
    assert set(cols) == {'/controller/state', '/load_cell/wrench', '/sim/actuator_state'}
    cs = cols['/controller/state']
    assert list(cs.fields['controller_type']) == [m.controller_type for m in msgs]
    assert list(cs.fields['fault_reason']) == [m.fault_reason for m in msgs]
    assert np.array_equal(cs.fields['command_v'], [m.command_v for m in msgs])
    assert cs.fields['saturated'].dtype == bool and list(cs.fields['saturated']) == [m.saturated for m in msgs]
    assert np.all(np.isnan(cs.fields['thickness_estimate_m']))
    w = cols['/load_cell/wrench']
    assert np.allclose(w.fields['wrench.force.y'], 3.0 + 0.001 * np.arange(N_PER_TOPIC))
    assert list(w.log_time_ns) == [T0 + i * 1_000_000 + 2000 for i in range(N_PER_TOPIC)]


def test_columns_split_groups_on_string_length_and_fall_back_for_big_endian():
    msgtype = 'geometry_msgs/msg/WrenchStamped'
    v3 = T['geometry_msgs/msg/Vector3']
    frames = ['a', 'bb', 'a', '', 'ccc', 'b']  # 'a' and 'b': same length, different text
    msgs = [T[msgtype](header=_header(T0 + i, frames[i]), wrench=T['geometry_msgs/msg/Wrench'](
        force=v3(x=float(i), y=-float(i), z=0.5), torque=v3(x=0.0, y=0.0, z=0.0))) for i in range(6)]
    datas = [STORE.serialize_cdr(m, msgtype) for m in msgs]
    datas[2] = STORE.serialize_cdr(msgs[2], msgtype, little_endian=False)
    cols = decode_columns(STORE, msgtype, datas)
    assert list(cols['header.frame_id']) == frames
    assert list(cols['wrench.force.x']) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert list(cols['wrench.force.y']) == [0.0, -1.0, -2.0, -3.0, -4.0, -5.0]
    assert list(cols['header.stamp.nanosec']) == [(T0 + i) % 10**9 for i in range(6)]
    assert len(decode_columns(STORE, msgtype, [])['wrench.force.y']) == 0
    assert not supports_columns(STORE, 'diagnostic_msgs/msg/DiagnosticArray')
    with pytest.raises(UnsupportedLayout):
        decode_columns(STORE, 'diagnostic_msgs/msg/DiagnosticArray', [])


def _rosbag2_like_bag(path, *, split: bool = False):
    """A bag laid out as ``ros2 bag record -s mcap`` writes it (metadata v8, integer QoS,
    zstd chunks, the 'rosbag2' metadata record), including a type this project lacks."""
    path.mkdir()
    qos8 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n'
            '    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n'
            '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
            '  avoid_ros_namespace_conventions: false')
    point_def = 'float64 x\nfloat64 y\n'
    files = ['rec_0.mcap', 'rec_1.mcap'] if split else ['rec_0.mcap']
    expected = []
    for fi, name in enumerate(files):
        with open(path / name, 'wb') as fh:
            w = McapWriter(fh, compression=CompressionType.ZSTD)
            w.start(profile='ros2', library='libmcap 1.1.0')
            s1 = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
            s2 = w.register_schema('other_msgs/msg/Point2', 'ros2msg', point_def.encode())
            c1 = w.register_channel('/chatter', 'cdr', s1, {'offered_qos_profiles': qos8, 'topic_type_hash': ''})
            c2 = w.register_channel('/point', 'cdr', s2, {'offered_qos_profiles': qos8, 'topic_type_hash': ''})
            for i in range(5):
                t = T0 + (fi * 5 + i) * 10_000_000
                s = STORE.serialize_cdr(T['std_msgs/msg/String'](data=f'hello {fi * 5 + i}'), 'std_msgs/msg/String')
                p = b'\x00\x01\x00\x00' + struct.pack('<dd', float(i), 2.0 * i)
                w.add_message(c1, t, s, t)
                w.add_message(c2, t + 1, p, t + 1)
                expected += [('/chatter', t, s), ('/point', t + 1, p)]
            w.add_metadata('rosbag2', {'serialized_metadata': 'version: 8\nstorage_identifier: mcap\n'})
            w.finish()
    topics = [{'topic_metadata': {'name': n, 'type': t, 'serialization_format': 'cdr',
                                  'offered_qos_profiles': qos8, 'type_description_hash': ''},
               'message_count': 5 * len(files)} for n, t in (('/chatter', 'std_msgs/msg/String'),
                                                             ('/point', 'other_msgs/msg/Point2'))]
    info = {'version': 8, 'storage_identifier': 'mcap', 'duration': {'nanoseconds': expected[-1][1] - T0},
            'starting_time': {'nanoseconds_since_epoch': T0}, 'message_count': len(expected),
            'topics_with_message_count': topics, 'compression_format': '', 'compression_mode': '',
            'relative_file_paths': files, 'files': [], 'custom_data': None, 'ros_distro': 'jazzy'}
    (path / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    return expected


@pytest.mark.parametrize('split', [False, True])
def test_reads_bags_as_ros2_bag_record_writes_them(tmp_path, split):
    expected = _rosbag2_like_bag(tmp_path / 'rec', split=split)
    with RosbagsReader(tmp_path / 'rec') as rr:  # the fixture is a valid rosbag2 bag
        assert rr.message_count == len(expected)
    with BagReader(tmp_path / 'rec') as r:
        assert r.complete and r.message_count == len(expected)
        assert [(m.topic, m.log_time_ns, m.data) for m in r.iter_raw()] == expected
        assert r.topics['/chatter'].offered_qos_profiles[0].reliability == 'reliable'  # rmw 1 = reliable
        assert r.topics['/chatter'].offered_qos_profiles[0].durability == 'volatile'  # rmw 2 = volatile
        points = [m.msg for m in r.iter_messages(['/point'])]  # type registered from the bag's schema
        assert [(p.x, p.y) for p in points[:3]] == [(0.0, 0.0), (1.0, 2.0), (2.0, 4.0)]
        assert [m.msg.data for m in r.iter_messages(['/chatter'])][-1] == f'hello {len(expected) // 2 - 1}'


def test_reads_a_lone_mcap_file_and_unchunked_messages(tmp_path):
    f = tmp_path / 'loose.mcap'
    data = STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=7.0), 'std_msgs/msg/Float64')
    with open(f, 'wb') as fh:
        w = McapWriter(fh, use_chunking=False)
        w.start(profile='ros2', library='x')
        sid = w.register_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data\n')
        cid = w.register_channel('/x', 'cdr', sid, {})
        for i in (3, 1, 2):  # out of order: the reader sorts by log time
            w.add_message(cid, T0 + i, data, T0 + i)
        w.finish()
    with BagReader(f) as r:
        assert [m.log_time_ns for m in r.iter_raw()] == [T0 + 1, T0 + 2, T0 + 3]
        assert [m.log_time_ns for m in r.iter_raw(ordered=False)] == [T0 + 3, T0 + 1, T0 + 2]


def test_reader_error_paths(tmp_path):
    with pytest.raises(FileNotFoundError):
        BagReader(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a rosbag2 MCAP bag'):
        BagReader(tmp_path / 'empty')
    (tmp_path / 'note.txt').write_text('hi')
    with pytest.raises(BagError, match='neither'):
        BagReader(tmp_path / 'note.txt')
    (tmp_path / 'bad.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='bad magic'):
        BagReader(tmp_path / 'bad.mcap')
    (tmp_path / 'sq').mkdir()
    (tmp_path / 'sq' / 'metadata.yaml').write_text(yaml.safe_dump(
        {'rosbag2_bagfile_information': {'storage_identifier': 'sqlite3'}}))
    with pytest.raises(BagError, match='sqlite3'):
        BagReader(tmp_path / 'sq')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'metadata.yaml').write_text('- just a list')
    with pytest.raises(ValueError, match='rosbag2_bagfile_information'):
        BagReader(tmp_path / 'junk')


def _rosidl_hash(name: str) -> str:
    import json

    from ament_index_python.packages import get_package_share_directory
    path = Path(get_package_share_directory('deap_msgs')) / 'msg' / f'{name}.json'
    return json.loads(path.read_text())['type_hashes'][0]['hash_string']


def test_header_stamps_become_nanoseconds_without_losing_a_digit():
    fields = {'header.stamp.sec': np.array([1_798_118_375, 1_798_118_376], dtype=np.int32),
              'header.stamp.nanosec': np.array([999_999_999, 1], dtype=np.uint32), 'force.y': np.zeros(2)}
    assert header_stamp_ns(fields).tolist() == [1_798_118_375_999_999_999, 1_798_118_376_000_000_001]
    assert header_stamp_ns(fields).dtype == np.int64
    assert header_stamp_ns({'data': np.zeros(2)}) is None
    assert header_stamp_ns({'header.stamp.sec': [1]}) is None          # half a stamp is none
