"""QoS serialisation, bag metadata, run-config records and schemas of deap_bag."""

from __future__ import annotations

import math

import pytest

from deap_bag.bag_metadata import TopicRecordInfo, bag_metadata_dict, read_metadata_file
from deap_bag.qos import (
    INFINITE_DURATION_NS,
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    QosProfile,
    parse_qos_profiles,
    qos_profiles_to_yaml,
)
from deap_bag.run_config import (
    config_from_record,
    config_record,
    config_update_record,
    flatten_config,
)
from deap_bag.schemas import (
    MSGDEF_SEPARATOR,
    bench_typestore,
    find_deap_msgs_dir,
    message_definition,
    new_bench_typestore,
    register_schema,
)


def test_qos_v9_strings_and_v8_integers():
    q = QosProfile(history='keep_last', depth=10, reliability='best_effort', durability='transient_local',
                   deadline_ns=1_500_000_000)
    v9 = q.to_dict(9)
    assert (v9['history'], v9['reliability'], v9['durability'], v9['liveliness']) == (
        'keep_last', 'best_effort', 'transient_local', 'automatic')
    assert v9['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert v9['lifespan'] == {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE
    v8 = q.to_dict(8)  # rmw enum values: keep_last 1, best_effort 2, transient_local 1, automatic 1
    assert (v8['history'], v8['reliability'], v8['durability'], v8['liveliness']) == (1, 2, 1, 1)
    assert QosProfile.from_dict(v8) == q == QosProfile.from_dict(v9)


def test_qos_yaml_string_is_block_style_and_parses_back():
    text = qos_profiles_to_yaml([RELIABLE_QOS, SENSOR_DATA_QOS])
    assert text.startswith('- history: unknown\n  depth: 0\n  reliability: reliable\n')
    assert not text.endswith('\n')
    assert parse_qos_profiles(text) == [RELIABLE_QOS, SENSOR_DATA_QOS]
    assert qos_profiles_to_yaml([]) == '' and parse_qos_profiles('') == [] and parse_qos_profiles(None) == []
    assert INFINITE_DURATION_NS == 9_223_372_036 * 10**9 + 854_775_807


def test_qos_rejects_bad_values():
    with pytest.raises(ValueError, match='reliability'):
        QosProfile(reliability='sometimes')
    with pytest.raises(ValueError, match='history integer 7'):
        QosProfile(history=7)
    with pytest.raises(ValueError, match='depth'):
        QosProfile(depth=-1)
    with pytest.raises(ValueError, match='lacks key'):
        QosProfile.from_dict({'depth': 1})
    with pytest.raises(ValueError, match='must be a list'):
        parse_qos_profiles('history: keep_last')


def test_qos_from_rclpy_profile():
    qos = pytest.importorskip('rclpy.qos')
    q = QosProfile.from_rclpy(qos.qos_profile_sensor_data)
    assert (q.history, q.depth, q.reliability, q.durability) == ('keep_last', 5, 'best_effort', 'volatile')
    assert q.deadline_ns == 0  # rclpy's default: unspecified


def test_empty_bag_metadata_as_rosbag2_writes_it():
    md = bag_metadata_dict(relative_file='b_0.mcap', topics=[TopicRecordInfo('/x', 'std_msgs/msg/Float64')],
                           start_ns=None, end_ns=None, message_count=0)
    assert md['starting_time'] == {'nanoseconds_since_epoch': 2**63 - 1}
    assert md['duration'] == {'nanoseconds': 0}
    assert md['custom_data'] is None and md['ros_distro'] == 'jazzy'
    assert md['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'] == []
    old = bag_metadata_dict(relative_file='b_0.mcap', topics=[TopicRecordInfo('/x', 't/msg/T', [RELIABLE_QOS])],
                            start_ns=5, end_ns=9, message_count=2, version=8)
    assert isinstance(old['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'], str)
    assert old['duration'] == {'nanoseconds': 4}
    with pytest.raises(ValueError, match='message_count'):
        bag_metadata_dict(relative_file='b', topics=[], start_ns=0, end_ns=0, message_count=-1)


def test_read_metadata_file(tmp_path):
    assert read_metadata_file(tmp_path) is None
    (tmp_path / 'metadata.yaml').write_text(': : :')
    with pytest.raises(ValueError, match='not valid YAML'):
        read_metadata_file(tmp_path)


CONFIG = {'controller': {'type': 'pid', 'kp': 0.5, 'gains': {'ti_s': 0.2}}, 'profile': [1, 2.5],
          'armed': False, 'note': None, 'thickness_m': math.nan}


def test_config_is_flattened_for_readers_and_kept_whole_as_json():
    flat = flatten_config(CONFIG)
    assert flat == {'controller.type': 'pid', 'controller.kp': '0.5', 'controller.gains.ti_s': '0.2',
                    'profile': '[1, 2.5]', 'armed': 'false', 'note': 'null', 'thickness_m': 'nan'}
    rec = config_record(CONFIG)
    back = config_from_record(rec)
    assert math.isnan(back.pop('thickness_m'))
    assert back == {k: v for k, v in CONFIG.items() if k != 'thickness_m'}
    # without the JSON entry, the flattened entries are read back
    rec.pop('__json__')
    assert config_from_record(rec)['controller'] == {'type': 'pid', 'kp': 0.5, 'gains': {'ti_s': 0.2}}


def test_config_update_record_and_errors():
    rec = config_update_record({'controller': {'kp': 0.9}}, 123)
    assert rec['__log_time_ns__'] == '123' and rec['controller.kp'] == '0.9'
    with pytest.raises(ValueError, match='log_time_ns'):
        config_update_record({'a': 1}, -5)
    with pytest.raises(ValueError, match='non-empty strings'):
        flatten_config({1: 'x'})
    with pytest.raises(ValueError, match='mapping'):
        config_record(['a'])


def test_schemas_of_every_bench_type():
    store = bench_typestore()
    f64 = message_definition('std_msgs/msg/Float64', store)
    assert f64 == ('ros2msg', 'float64 data\n',
                   'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a')
    act = message_definition('deap_msgs/msg/ActuatorState', store)
    sections = act.text.split(MSGDEF_SEPARATOR)
    assert sections[0].startswith('std_msgs/Header header\nfloat64 voltage_v\n')
    assert [s.split('\n', 1)[0] for s in sections[1:]] == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    # rosidl's hash of deap_msgs/msg/ActuatorState (rosidl_generator_type_description)
    assert act.type_hash == 'RIHS01_8f48fb9757a7d07cb7f1ef3a5c3ddd98ced07f8cccfa98403199c43c69909074'
    assert (find_deap_msgs_dir() / 'ControllerState.msg').is_file()
    with pytest.raises(ValueError, match='not known'):
        message_definition('nope_msgs/msg/Nope', store)


def test_register_schema_from_a_bag():
    store = new_bench_typestore()
    text = ('geometry_msgs/Point p\nstring label\n' + MSGDEF_SEPARATOR
            + 'MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n')
    assert register_schema(store, 'my_msgs/msg/Labelled', 'ros2msg', text)
    assert [name for name, _ in store.fielddefs['my_msgs/msg/Labelled'][1]] == ['p', 'label']
    assert not register_schema(store, 'my_msgs/msg/Bad', 'ros2msg', 'uint8[ x')
    assert not register_schema(store, 'my_msgs/msg/Other', 'jsonschema', '{}')
    assert register_schema(store, 'std_msgs/msg/Float64', 'ros2msg', '')  # known already
    assert 'my_msgs/msg/Labelled' not in bench_typestore().fielddefs  # the shared store is untouched


def test_metadata_yaml_follows_what_the_file_holds_at_most_every_interval(tmp_path):
    from deap_bag import BagWriter, bench_typestore
    store = bench_typestore()
    data = store.serialize_cdr(store.types['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')
    now = [0.0]
    path = tmp_path / 'run'
    w = BagWriter(path, fsync=False, clock=lambda: now[0], metadata_interval_s=5.0)

    def said() -> int:
        return read_metadata_file(path)['message_count']

    def write(n: int) -> None:
        for _ in range(n):
            w.write('/x', data, 1_000 + w.message_count, msgtype='std_msgs/msg/Float64')

    write(10)
    w.flush()
    assert said() == 0                  # within 5 s of the last write of metadata.yaml
    now[0] = 5.0
    w.poll()                            # nothing pending: the counts of the file
    assert said() == 10
    write(5)
    now[0] = 6.0
    w.flush()
    assert said() == 10                 # 1 s later: not yet
    write(1)
    now[0] = 11.0
    w.poll()                            # a chunk open 5 s: flushed, then metadata.yaml
    assert said() == 16 and read_metadata_file(path)['topics_with_message_count'][0]['message_count'] == 16
    w.close()
    assert said() == 16
    with pytest.raises(ValueError, match='metadata_interval_s'):
        BagWriter(tmp_path / 'bad', metadata_interval_s=0.0)
