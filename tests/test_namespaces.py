"""Two simulated benches on one domain, each in its own namespace (``ros2 run deap_bench bench
--controller --ros-args -r __ns:=/bench1``): each holds its own set point, nothing crosses.

The nodes' topics are relative, so ``__ns`` moves the plant, both drivers and the controller
with their wires: ``/bench1/load_cell/wrench``, ``/bench1/force_setpoint``, ...; services are
the nodes' own (``/bench1/hv_amplifier/reset``). A recorder and a live view started with the
same ``__ns`` take that bench: the bag holds its topics and its nodes' parameters, and
``load_run`` reads it as a bench's run; the live view serves its stream under the root names.
"""

from __future__ import annotations

import signal
import socket
import time

from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.srv import GetState
from std_msgs.msg import Float64

from deap_analysis.loader import load_run
from deap_bag import BagReader
from deap_bench.live_client import FoxgloveClient, MessageData
from deap_common import cdr, rosutil

TARGETS_N = {'/bench1': 3.6, '/bench2': 4.2}


def test_two_benches_in_two_namespaces_hold_their_own_set_points(ros_graph, tmp_path):
    probe = ros_graph.probe
    forces, setpoints = {}, {}
    for ns in TARGETS_N:
        # a namespaced node's own parameters: a parameter file under its full name (``-p NODE:NAME``
        # names a node of the root namespace, and rcl takes no namespace there)
        params_file = tmp_path / f'bench{ns[1:]}.yaml'
        params_file.write_text(f'{ns}/hv_amplifier:\n  ros__parameters:\n    auto_activate: true\n')
        ros_graph.run('deap_bench', 'bench', '--controller', params_file=params_file, remap={'__ns': ns},
                      name=f'bench{ns[1:]}')
        forces[ns] = probe.subscribe_decoded(WrenchStamped, f'{ns}/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
        setpoints[ns] = probe.publisher(Float64, f'{ns}/force_setpoint', rosutil.RELIABLE_QOS)
    for ns in TARGETS_N:
        probe.wait_for_subscribers(setpoints[ns], 1, timeout=60.0)   # the controller of each bench

    def held() -> bool:
        for ns, target in TARGETS_N.items():
            setpoints[ns].publish(Float64(data=target))
        for ns, target in TARGETS_N.items():
            values = forces[ns].snapshot()[0][-500:]
            if len(values) < 500 or abs(sum(w.force_y_n for w in values) / len(values) - target) > 0.03:
                return False
        return True

    deadline = time.monotonic() + 90.0
    while not held():
        assert time.monotonic() < deadline, {ns: forces[ns].last() for ns in TARGETS_N}
        time.sleep(0.1)
    # each bench's nodes answer under its namespace; nothing is left in the root one
    for ns in TARGETS_N:
        state = probe.call(GetState, f'{ns}/hv_amplifier/get_state', GetState.Request())
        assert state.current_state.label == 'active'
    node = probe.node
    for topic in ('/load_cell/wrench', '/hv_amplifier/command', '/sim/amplifier_input_v', '/diagnostics'):
        assert node.count_publishers(topic) == 0, topic
    assert node.count_subscribers('/force_setpoint') == 0
    names = {(n, ns) for n, ns in node.get_node_names_and_namespaces()}
    for ns in TARGETS_N:
        assert {('plant', ns), ('load_cell', ns), ('hv_amplifier', ns), ('force_controller', ns)} <= names

    _recorder_and_live_view_follow_the_namespace(ros_graph, tmp_path, setpoints)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _live_force_n(port: int) -> float:
    """The mean force of 50 messages the live view on ``port`` serves on ``/load_cell/wrench``."""
    with FoxgloveClient('127.0.0.1', port).connect() as client:
        client.wait_channels(['/load_cell/wrench'], timeout_s=20.0)
        client.subscribe(['/load_cell/wrench'])
        forces: list[float] = []
        deadline = time.monotonic() + 30.0
        while len(forces) < 50:
            item = client.receive(deadline=deadline)
            if isinstance(item, MessageData):
                forces.append(cdr.decode_wrench_stamped(item.payload).force_y_n)
    return sum(forces) / len(forces)


def _recorder_and_live_view_follow_the_namespace(ros_graph, tmp_path, setpoints) -> None:
    probe = ros_graph.probe
    recorders, ports = {}, {}
    for ns in TARGETS_N:
        recorders[ns] = ros_graph.launch('deap_bench', 'recorder', params={'bag': str(tmp_path / ns[1:])},
                                         remap={'__ns': ns}, name=f'recorder{ns[1:]}')
        ports[ns] = _free_port()
        live = ros_graph.launch('deap_bench', 'live', params={'port': ports[ns]}, remap={'__ns': ns},
                                name=f'live{ns[1:]}')
        live.wait_output(f'ws://127.0.0.1:{ports[ns]}', timeout=60.0)
    for ns in TARGETS_N:
        recorders[ns].wait_output('configuration stored', timeout=30.0)
        # the recorder subscribes a topic once its graph poll finds a publisher: a set point sent
        # before its subscription matched would not reach it (volatile), so wait for it
        probe.wait_for_subscribers(setpoints[ns], 2, timeout=30.0)   # the controller's, the recorder's
        setpoints[ns].publish(Float64(data=TARGETS_N[ns]))   # one set point recorded per bench
    for ns, target in TARGETS_N.items():
        assert abs(_live_force_n(ports[ns]) - target) < 0.03, ns
    for ns in TARGETS_N:
        recorders[ns].signal(signal.SIGINT)
        assert recorders[ns].wait(20.0) == 0, recorders[ns].output()[-2000:]
    for ns, target in TARGETS_N.items():
        with BagReader(tmp_path / ns[1:]) as reader:
            topics = set(reader.topics)
        assert f'{ns}/load_cell/wrench' in topics and '/parameter_events' in topics, topics
        assert all(t.startswith(ns + '/') or t == '/parameter_events' for t in topics), topics
        run = load_run(tmp_path / ns[1:])
        assert run.config['recorder']['namespace'] == ns
        assert sorted(run.config['nodes']) == sorted(f'{ns}/{n}' for n in
                                                     ('plant', 'load_cell', 'hv_amplifier', 'force_controller'))
        assert run.config['controller'] == {'type': 'pid'} and len(run.force) > 500
        assert abs(float(run.force.columns['force_n'][-500:].mean()) - target) < 0.03, ns
        assert target in set(run.setpoint.columns['setpoint_n'].tolist())
