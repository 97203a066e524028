"""``ros2 run deap_bench live`` against the running bench, seen from a Foxglove client.

The client is :class:`deap_bench.live_client.FoxgloveClient` (standard library).
The first test checks what Foxglove would get: the seven channels with their
ROS 2 schemas, and messages whose CDR decodes (rosbags) to exactly what the
bench published, at the decimated rate. The second one: a client that
vanishes leaves the bench untouched (the live view drops its subscriptions),
and a second live view on a taken port exits 1 with the reason while the bench
and the first live view go on.
"""

from __future__ import annotations

import socket
import time

from std_msgs.msg import Float64

from deap_bag.schemas import bench_typestore
from deap_bench.live import LIVE_TOPICS, channel_schema
from deap_bench.live_client import FoxgloveClient, MessageData
from deap_common import rosutil
from deap_msgs.msg import ControllerState
from deap_testing.benchgraph import CONTROLLER_TEST_DEFAULTS, start_sim_bench
from deap_testing.rosgraph import Inbox

ALL_TOPICS = [t.topic for t in LIVE_TOPICS]
TYPES = {t.topic: t.msgtype for t in LIVE_TOPICS}
SETPOINT_N = 4.0


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def start_live(graph, port: int, **params):
    live = graph.launch('deap_bench', 'live', params={'port': port, **params})
    live.wait_output(f'ws://127.0.0.1:{port}', timeout=60.0)
    return live


def collect(client: FoxgloveClient, until, timeout_s: float, tick=None) -> dict[str, list[MessageData]]:
    """Read messages per topic until ``until(messages)`` holds; ``tick()`` every 0.2 s."""
    got: dict[str, list[MessageData]] = {t: [] for t in client.subscriptions.values()}
    deadline = time.monotonic() + timeout_s
    next_tick = 0.0
    while not until(got):
        now = time.monotonic()
        if now > deadline:
            counts = {t: len(m) for t, m in got.items()}
            raise AssertionError(f'timed out after {timeout_s:g} s; messages so far: {counts}')
        if tick is not None and now >= next_tick:
            tick()
            next_tick = now + 0.2
        try:
            item = client.receive(deadline=min(deadline, now + 0.2))
        except TimeoutError:
            continue
        if isinstance(item, MessageData):
            got[client.subscriptions[item.subscription_id]].append(item)
    return got


def live_subscribes(graph, topic: str) -> bool:
    return any(info.node_name == 'live'
               for info in graph.probe.node.get_subscriptions_info_by_topic(topic))


def raw_inbox(probe, msg_type, topic: str, qos) -> Inbox:
    """An inbox of the CDR bytes of ``topic`` (a light 1 kHz observer; decoded afterwards)."""
    inbox = Inbox(topic)
    probe.node.create_subscription(msg_type, topic, inbox._add, qos, raw=True)
    return inbox


def test_live_serves_the_bench_with_schemas_and_the_published_values(ros_graph):
    probe = ros_graph.probe
    store = bench_typestore()
    # the probe takes the 1 kHz streams raw: on two cores, objects would make it fall behind
    commands = raw_inbox(probe, Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    states = raw_inbox(probe, ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
    # the composed bench with its controller: one process, lighter on two cores than four
    bench = start_sim_bench(ros_graph, composed=True, controller_params=dict(CONTROLLER_TEST_DEFAULTS),
                            wrench_decoded=True, watch_dac=False)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    states.wait_count(100, timeout=60.0)
    port = free_port()
    live = start_live(ros_graph, port)
    # nothing is subscribed while no client watches
    assert not any(live_subscribes(ros_graph, t) for t in ALL_TOPICS)

    with FoxgloveClient('127.0.0.1', port, timeout_s=30.0) as client:
        assert not client.server_info.get('capabilities'), client.server_info   # read-only by default
        channels = client.wait_channels(ALL_TOPICS)
        for topic, channel in channels.items():
            expected = channel_schema(next(t for t in LIVE_TOPICS if t.topic == topic))
            assert (channel.encoding, channel.schema_name, channel.schema_encoding) == (
                'cdr', TYPES[topic], 'ros2msg'), topic
            assert channel.schema == expected.schema_text, topic
        client.subscribe(ALL_TOPICS)
        got = collect(client, lambda g: all(g.values()) and len(g['/load_cell/wrench']) >= 300,
                      timeout_s=60.0, tick=lambda: setpoint.publish(Float64(data=SETPOINT_N)))
        probe.wait_until(lambda: all(live_subscribes(ros_graph, t) for t in ALL_TOPICS), 20.0,
                         'the probe to see the live view subscribed to every topic')

    def decoded(topic: str) -> list:
        return [store.deserialize_cdr(m.payload, TYPES[topic]) for m in got[topic]]

    def key(stamp) -> tuple[int, int]:
        return stamp.sec, stamp.nanosec

    # the set point: exactly what the test published
    assert {m.data for m in decoded('/force_setpoint')} == {SETPOINT_N}
    # stamped streams: what the live view sent is what the bench published, bit for bit
    live_wrenches = decoded('/load_cell/wrench')
    last = key(live_wrenches[-1].header.stamp)
    bench.wrench.wait_for(lambda msgs: bool(msgs) and (msgs[-1].sec, msgs[-1].nanosec) >= last,
                          20.0, 'the probe to catch up with the live view')
    wrenches = {(w.sec, w.nanosec): w.force_y_n for w in bench.wrench.snapshot()[0]}
    matched = [w for w in live_wrenches if key(w.header.stamp) in wrenches]
    assert len(matched) >= len(live_wrenches) // 2
    assert all(wrenches[key(w.header.stamp)] == w.wrench.force.y for w in matched)
    assert len({w.wrench.force.y for w in live_wrenches}) > 1  # a live signal, not one value
    probe_states = {key(s.header.stamp): s for s in
                    (store.deserialize_cdr(d, TYPES['/controller/state']) for d in states.snapshot()[0])}
    live_states = [s for s in decoded('/controller/state') if key(s.header.stamp) in probe_states]
    assert len(live_states) >= 10
    for state in live_states:
        ours = probe_states[key(state.header.stamp)]
        assert (state.p_term_v, state.i_term_v, state.d_term_v, state.command_v, state.setpoint_n) == (
            ours.p_term_v, ours.i_term_v, ours.d_term_v, ours.command_v, ours.setpoint_n)
    assert any(s.setpoint_n == SETPOINT_N for s in live_states)
    actuator = {key(a.header.stamp): a.force_n for a in bench.actuator.snapshot()[0]}
    matched = [a for a in decoded('/sim/actuator_state') if key(a.header.stamp) in actuator]
    assert len(matched) >= 10 and all(actuator[key(a.header.stamp)] == a.force_n for a in matched)
    # unstamped Float64 streams: values the bench published
    hv_values = {m.data for m in bench.hv_voltage.snapshot()[0]}
    live_hv = [m.data for m in decoded('/hv_amplifier/voltage')]
    assert sum(v in hv_values for v in live_hv) >= len(live_hv) // 2 and max(live_hv) > 100.0
    command_values = {store.deserialize_cdr(d, 'std_msgs/msg/Float64').data for d in commands.snapshot()[0]}
    live_commands = [m.data for m in decoded('/hv_amplifier/command')]
    assert sum(v in command_values for v in live_commands) >= len(live_commands) // 2
    diagnostics = [s for a in decoded('/diagnostics') for s in a.status]
    assert any(s.name == 'hv_amplifier' and {kv.key for kv in s.values} >= {'state', 'fault_code'}
               for s in diagnostics)
    # decimation: 1 kHz in, at most 100 per second out (log times are the live view's receive times)
    times = [m.log_time_ns for m in got['/load_cell/wrench']]
    span_s = (times[-1] - times[0]) * 1e-9
    assert 50.0 <= (len(times) - 1) / span_s <= 110.0, (len(times), span_s)
    assert live.alive()


def test_a_vanished_client_and_a_taken_port_leave_the_bench_running(ros_graph):
    bench = start_sim_bench(ros_graph, wrench_decoded=True, watch_dac=False)
    port = free_port()
    live = start_live(ros_graph, port)

    vanishing = FoxgloveClient('127.0.0.1', port, timeout_s=30.0).connect()
    vanishing.wait_channels(['/load_cell/wrench'])
    vanishing.subscribe(['/load_cell/wrench'])
    collect(vanishing, lambda g: len(g['/load_cell/wrench']) >= 20, timeout_s=30.0)
    # the probe learns of the live view's reader by discovery, a little after the messages flow
    ros_graph.probe.wait_until(lambda: live_subscribes(ros_graph, '/load_cell/wrench'), 20.0,
                               'the probe to see the live view subscribed')
    vanishing.close(abrupt=True)  # a TCP reset, no WebSocket close: the browser tab died
    # the live view lets go of the topic, the bench streams on
    live.wait_output('/load_cell/wrench: no client watches any more', timeout=20.0)
    ros_graph.probe.wait_until(lambda: not live_subscribes(ros_graph, '/load_cell/wrench'),
                               20.0, 'the live view to unsubscribe /load_cell/wrench')
    streamed = len(bench.wrench)
    bench.wrench.wait_count(streamed + 500, timeout=30.0)

    # a second live view on the same port: exit 1, the reason, no traceback
    second = ros_graph.launch('deap_bench', 'live', params={'port': port}, name='live_second')
    assert second.wait(timeout=60.0) == 1, second.output()
    output = second.output()
    assert f'cannot serve Foxglove on 127.0.0.1:{port}' in output
    assert 'Address already in use' in output and 'port:=' in output
    assert 'Traceback' not in output

    # the bench, the first live view and a new client are unaffected
    assert bench.plant.alive() and bench.load_cell.alive() and bench.hv.alive() and live.alive()
    with FoxgloveClient('127.0.0.1', port, timeout_s=30.0) as client:
        client.wait_channels(['/load_cell/wrench'])
        client.subscribe(['/load_cell/wrench'])
        got = collect(client, lambda g: len(g['/load_cell/wrench']) >= 20, timeout_s=30.0)
    store = bench_typestore()
    forces = [store.deserialize_cdr(m.payload, 'geometry_msgs/msg/WrenchStamped').wrench.force.y
              for m in got['/load_cell/wrench']]
    assert all(isinstance(f, float) for f in forces) and len(forces) >= 20
    streamed = len(bench.wrench)
    bench.wrench.wait_count(streamed + 500, timeout=30.0)
    assert bench.hv_fault() is None
