"""The live view without a ROS graph: topics, schemas, decimation, the layout, the client.

The last tests run a bare foxglove-sdk server in this process (no rclpy) and
talk to it with :class:`deap_bench.live_client.FoxgloveClient`, so that the
graph tests' client is known to speak the protocol.
"""

from __future__ import annotations

import json
import re
import socket
import struct
import time
from pathlib import Path

import pytest
from rosbags.typesys import get_types_from_msg

from deap_bag.schemas import BENCH_TOPICS, bench_typestore
from deap_bench.live import (
    DEFAULT_PORT,
    LIVE_TOPICS,
    Decimator,
    LiveTopic,
    channel_schema,
    channel_schemas,
    layout_message_paths,
    message_path_error,
    port_in_use_message,
)
from deap_bench.live_client import FoxgloveClient, MessageData

ROOT = Path(__file__).resolve().parents[3]
LAYOUT = ROOT / 'src' / 'deap_bench' / 'config' / 'foxglove_layout.json'
MS = 1_000_000


# ---------------------------------------------------------------------------- topics and schemas
def test_the_issue_s_seven_topics_with_the_recorder_s_types():
    served = {t.topic: t.msgtype for t in LIVE_TOPICS}
    assert set(served) == {'/load_cell/wrench', '/force_setpoint', '/hv_amplifier/command',
                           '/hv_amplifier/voltage', '/controller/state', '/sim/actuator_state',
                           '/diagnostics'}
    recorded = {spec.topic: spec.msgtype for spec in BENCH_TOPICS.values()}
    assert all(recorded[topic] == msgtype for topic, msgtype in served.items())
    assert DEFAULT_PORT == 8765


@pytest.mark.parametrize('topic', LIVE_TOPICS, ids=lambda t: t.topic)
def test_every_channel_is_cdr_with_a_ros2msg_schema_that_parses_back(topic: LiveTopic):
    schema = channel_schema(topic)
    assert (schema.message_encoding, schema.schema_encoding) == ('cdr', 'ros2msg')
    assert schema.schema_name == topic.msgtype
    # what Foxglove does with it: parse the concatenated definition, dependencies included
    types = get_types_from_msg(schema.schema_text, topic.msgtype)
    store = bench_typestore()
    assert types[topic.msgtype] == store.fielddefs[topic.msgtype][:2]
    for dep in re.findall(r'^MSG: (\S+)$', schema.schema_text, re.M):
        pkg, name = dep.split('/')[0], dep.split('/')[-1]
        assert f'{pkg}/msg/{name}' in types, dep


def test_deap_msgs_schemas_carry_the_fields_the_layout_plots():
    schemas = channel_schemas()
    state = schemas['/controller/state'].schema_text
    for field in ('p_term_v', 'i_term_v', 'd_term_v', 'command_v', 'setpoint_n'):
        assert re.search(rf'^float64 {field}$', state, re.M), field
    assert 'MSG: std_msgs/Header' in state  # the dependency travels with the schema
    assert 'MSG: diagnostic_msgs/KeyValue' in schemas['/diagnostics'].schema_text


def test_unknown_type_is_refused_with_the_type_named():
    with pytest.raises(ValueError, match='nope_msgs/msg/Nope'):
        channel_schema(LiveTopic('/x', 'nope_msgs/msg/Nope'))


# ---------------------------------------------------------------------------- decimation
def test_only_the_streams_are_decimated():
    # /diagnostics has a publisher per node: two arrays can arrive within one 10 ms period
    assert {t.topic for t in LIVE_TOPICS if not t.decimated} == {'/force_setpoint', '/diagnostics'}


def test_a_1khz_stream_is_cut_to_the_rate_even_with_jitter():
    decimator = Decimator(100.0)
    arrivals = [k * MS + (300_000 if k % 3 == 0 else -200_000) for k in range(1, 2001)]  # 2 s
    sent = [t for t in arrivals if decimator.accept(t)]
    assert 199 <= len(sent) <= 201
    gaps = [b - a for a, b in zip(sent, sent[1:])]
    assert min(gaps) >= 9 * MS and max(gaps) <= 11 * MS
    assert decimator.accepted == len(sent) and decimator.dropped == 2000 - len(sent)


def test_sparse_messages_all_pass_and_a_pause_banks_no_burst():
    decimator = Decimator(100.0)
    # set points once a second: all pass
    assert all(decimator.accept(k * 1000 * MS) for k in range(5))
    # a 1 kHz stream after a pause: the first passes, the next only 10 ms later
    start = 10_000 * MS
    sent = [t for t in range(start, start + 30 * MS, MS) if decimator.accept(t)]
    assert sent == [start, start + 10 * MS, start + 20 * MS]


def test_rate_zero_passes_everything_and_bad_rates_are_refused():
    decimator = Decimator(0.0)
    assert all(decimator.accept(t) for t in range(0, 1000, 1))
    decimator.set_rate(10.0)
    assert decimator.rate_hz == pytest.approx(10.0)
    for bad in (-1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='rate_hz'):
            decimator.set_rate(bad)


def test_port_in_use_message_names_the_port_and_the_parameter():
    text = port_in_use_message('127.0.0.1', 8765, 'Address already in use')
    assert '127.0.0.1:8765' in text and 'port:=' in text and 'Address already in use' in text


# ---------------------------------------------------------------------------- the layout
def test_layout_is_installed_with_the_config_files():
    setup = (ROOT / 'src' / 'deap_bench' / 'setup.py').read_text()
    assert "glob('config/*.json')" in setup
    assert "'live = deap_bench.live_node:main'" in setup


def test_layout_has_the_operator_s_panels_on_what_the_panel_allows():
    from deap_bench.live_operator import OPERATOR_SERVICES, SETPOINT_TOPIC, SETPOINT_TYPE
    configs = json.loads(LAYOUT.read_text())['configById']
    publish = [c for k, c in configs.items() if k.startswith('Publish!')]
    assert [(c['topicName'], c['datatype']) for c in publish] == [(f'/{SETPOINT_TOPIC}', SETPOINT_TYPE)]
    assert json.loads(publish[0]['value'])['data'] == 3.5
    calls = [c['serviceName'] for k, c in configs.items() if k.startswith('CallService!')]
    assert calls == ['/hv_amplifier/reset'] and all(c.lstrip('/') in OPERATOR_SERVICES for c in calls)
    assert any(k.startswith('Parameters!') for k in configs)


def test_layout_has_the_paper_s_views_on_served_topics():
    layout = json.loads(LAYOUT.read_text())
    configs = layout['configById']
    # every panel of the mosaic is configured, and every configured panel is shown
    shown = set(re.findall(r'"([A-Za-z]+![A-Za-z_]+)"', json.dumps(layout['layout'])))
    assert shown == set(configs)
    paths = layout_message_paths(layout)
    problems = [p for p in map(message_path_error, paths) if p]
    assert problems == []
    by_title = {c['foxglovePanelTitle']: c for c in configs.values()}

    def series(title_start: str) -> set[str]:
        config = next(c for t, c in by_title.items() if t.startswith(title_start))
        return {s['value'] for s in config['paths']}

    assert {'/load_cell/wrench.wrench.force.y', '/force_setpoint.data'} <= series('Force and set point')
    assert '/hv_amplifier/voltage.data' in series('High voltage')
    assert {f'/controller/state.{t}_term_v' for t in 'pid'} <= series('Controller terms')
    xy = next(c for t, c in by_title.items() if t.startswith('Force [N] against'))
    assert xy['xAxisVal'] == 'custom' and xy['xAxisPath']['value'] == '/hv_amplifier/voltage.data'
    hv = next(c for t, c in by_title.items() if t.startswith('HV driver state'))
    assert any('fault_code' in s['value'] for s in hv['paths'])
    # receive time: a live stream and a bag (log time = receive time) plot alike
    assert all(s.get('timestampMethod') == 'receiveTime'
               for c in configs.values() for s in c.get('paths', []))


def test_message_path_checker_catches_typos():
    assert message_path_error('/load_cell/wrench.wrench.force.y') is None
    assert 'no field' in message_path_error('/load_cell/wrench.wrench.force.q')
    assert 'not a served topic' in message_path_error('/load_cell/wrenches.data')
    assert 'filter' in message_path_error('/diagnostics.status[:]{nam=="x"}.message')


# ---------------------------------------------------------------------------- the client, on a bare server
@pytest.fixture
def bare_server():
    import foxglove
    context = foxglove.Context()
    server = foxglove.start_server(host='127.0.0.1', port=0, context=context, name='test')
    channel = foxglove.Channel('/force_setpoint', message_encoding='cdr', context=context,
                               schema=foxglove.Schema(name='std_msgs/msg/Float64',
                                                      encoding='ros2msg', data=b'float64 data\n'))
    try:
        yield server, channel
    finally:
        server.stop()


def test_client_reads_advertisements_and_messages(bare_server):
    server, channel = bare_server
    with FoxgloveClient('127.0.0.1', server.port, timeout_s=10.0) as client:
        assert client.server_info['name'] == 'test'
        ch = client.wait_channels(['/force_setpoint'])['/force_setpoint']
        assert (ch.encoding, ch.schema_name, ch.schema_encoding) == ('cdr', 'std_msgs/msg/Float64', 'ros2msg')
        sub = client.subscribe(['/force_setpoint'])['/force_setpoint']
        payload = b'\x00\x01\x00\x00' + struct.pack('<d', 4.25)
        received = []
        # the server learns of the subscription asynchronously: log until one arrives (10 s)
        for _ in range(200):
            channel.log(payload, log_time=123_456_789)
            try:
                item = client.receive(deadline=time.monotonic() + 0.05)
            except TimeoutError:
                continue
            if isinstance(item, MessageData):
                received.append(item)
                break
        assert received, 'no message arrived on the subscription'
        message = received[0]
        assert (message.subscription_id, message.log_time_ns, message.payload) == (sub, 123_456_789, payload)


def test_client_refuses_a_server_that_is_not_foxglove():
    with socket.socket() as listener:
        listener.bind(('127.0.0.1', 0))
        listener.listen()
        port = listener.getsockname()[1]
        client = FoxgloveClient('127.0.0.1', port, timeout_s=0.5)
        with pytest.raises(TimeoutError):
            client.connect()
        client.close(abrupt=True)
