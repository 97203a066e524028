"""``ros2 run deap_bench bench``: the simulated bench's nodes in one process, one executor.

Each node keeps its own name, parameters (per-node sections of a
``--params-file``), services, lifecycle and topics, so the CLI and the
recorder see the same graph as with one process per node.
"""

from __future__ import annotations

import math
import signal

import pytest
import yaml
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState

from deap_common import rosutil, wires
from deap_msgs.msg import WireSample
from deap_testing.benchgraph import start_sim_bench

NODES = ('plant', 'load_cell', 'hv_amplifier', 'force_controller', 'recorder')


def _node_names(probe) -> set[str]:
    return {name for name, _ns in probe.node.get_node_names_and_namespaces()}


def test_composed_bench_is_the_same_graph(ros_graph, tmp_path):
    bag = tmp_path / 'bag'
    params = {
        'plant': {'seed': 7},
        'load_cell': {'frame_id': 'composed_load_cell'},
        'hv_amplifier': {'auto_activate': True, 'sensor_timeout_s': 0.3},
        'force_controller': {'pid.kp': 2.0},
        'recorder': {'bag': str(bag)},
    }
    params_file = tmp_path / 'bench.yaml'
    params_file.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                           for node, values in params.items()}))
    bench_process = ros_graph.launch('deap_bench', 'bench', '--controller', '--recorder',
                                     params_file=params_file)
    probe = ros_graph.probe
    probe.wait_until(lambda: set(NODES) <= _node_names(probe), 60.0, 'the five nodes')
    # each node got its own section, and only its own
    assert probe.get_parameters('/plant', ['seed']) == {'seed': 7}
    assert probe.get_parameters('/load_cell', ['frame_id']) == {'frame_id': 'composed_load_cell'}
    assert probe.get_parameters('/hv_amplifier', ['sensor_timeout_s']) == {'sensor_timeout_s': 0.3}
    assert probe.get_parameters('/force_controller', ['pid.kp', 'sensor_timeout_s']) == {
        'pid.kp': 2.0, 'sensor_timeout_s': 0.15}
    assert probe.get_parameters('/recorder', ['bag']) == {'bag': str(bag)}
    # live changes and refusals, node by node, as `ros2 param set` sends them
    ok, = probe.set_parameters('/force_controller', {'pid.kp': '2.5'})
    assert ok.successful
    refused, = probe.set_parameters('/hv_amplifier', {'sensor_timeout_s': '.nan'})
    assert not refused.successful and refused.reason
    assert probe.get_parameters('/hv_amplifier', ['sensor_timeout_s']) == {'sensor_timeout_s': 0.3}
    # the HV driver's lifecycle, armed by auto_activate once the plant streams through the load cell
    probe.wait_until(lambda: probe.call(GetState, '/hv_amplifier/get_state', GetState.Request())
                     .current_state.id == State.PRIMARY_STATE_ACTIVE, 30.0, 'hv_amplifier ACTIVE')
    bench_process.wait_output('ARMED')
    # SIGINT: the HV driver ramps down, the recorder closes its bag, the process exits 0
    bench_process.signal(signal.SIGINT)
    assert bench_process.wait(30.0) == 0, bench_process.tail(20)
    assert (bag / 'metadata.yaml').is_file()
    assert 'output ramped to 0 V' in bench_process.output()


def test_composed_bench_wrench_stream(ros_graph):
    """The load cell streams the plant's samples in the composed bench too, stamps increasing."""
    bench = start_sim_bench(ros_graph, composed=True)
    messages = bench.wrench.wait_count(len(bench.wrench) + 500, timeout=30.0)[-500:]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in messages]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(math.isfinite(m.wrench.force.y) and 4.0 < m.wrench.force.y < 5.0 for m in messages)
    assert bench.hv_fault() is None


#: The wires each node of the simulated bench takes in, with one process per node.
WIRE_READERS = {wires.LOAD_CELL_BRIDGE: ['load_cell'], wires.AMPLIFIER_INPUT: ['plant'],
                wires.AMPLIFIER_ENABLE: ['plant'], wires.HV_MONITOR: ['hv_amplifier'],
                wires.CURRENT_MONITOR: ['hv_amplifier'], wires.AMPLIFIER_WATCHDOG: ['hv_amplifier']}


@pytest.mark.parametrize('composed', [pytest.param(True, id='composed'), pytest.param(False, id='processes')])
def test_the_composed_bench_hands_the_wires_over_by_call(ros_graph, composed):
    """In one process the plant and the drivers' sim backends call each other: no node of the
    bench subscribes to a wire topic, and a watched wire still carries its signal. With one
    process per node the wires are the topics."""
    bench = start_sim_bench(ros_graph, composed=composed)   # armed, the DAC and enable watched
    probe = ros_graph.probe
    bridge = probe.subscribe(WireSample, wires.LOAD_CELL_BRIDGE, rosutil.SENSOR_PUB_QOS)
    bridge.wait_count(200, timeout=30.0)                     # watched: published
    bench.dac.wait_count(len(bench.dac) + 200, timeout=30.0)
    own = probe.node.get_name()
    readers = {topic: sorted(i.node_name for i in probe.node.get_subscriptions_info_by_topic(topic)
                             if i.node_name != own) for topic in WIRE_READERS}
    assert readers == ({topic: [] for topic in WIRE_READERS} if composed else WIRE_READERS)
    # the loop runs through them: the load cell streams the plant's samples, armed, no fault
    messages = bench.wrench.wait_count(len(bench.wrench) + 500, timeout=30.0)[-500:]
    assert all(4.0 < m.wrench.force.y < 5.0 for m in messages)
    assert bench.enable.last().data > wires.ENABLE_THRESHOLD_V and bench.hv_fault() is None


def test_composed_bench_refuses_one_name_for_all(ros_graph):
    process = ros_graph.launch('deap_bench', 'bench', name='renamed')
    assert process.wait(30.0) == 2
    assert '__node remapping is refused' in process.output()
