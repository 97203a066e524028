"""The bench spread over two hosts: ``DEAP_DDS=network`` between two network namespaces.

Two private network namespaces, joined by a veth pair, stand for the bench PC
(plant, load_cell, hv_amplifier) and a second host (force_controller and an
observer). No traffic leaves them: the addresses live only on the veth pair.

* With ``DEAP_DDS=network`` (UDP on every interface, discovery on the subnet)
  the loop closes across the pair: the controller on host B drives the HV
  driver on host A to the set point.
* With the default ``DEAP_DDS=localhost`` the same two hosts do not see each
  other: the profile keeps every participant on its own machine's loopback.

Needs root (``ip netns``), as CI and the developers' machines have.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import uuid

import pytest

from deap_bench.processes import NodeProcess, resolve_executable, ros_args, ros_env

pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                reason='network namespaces need root and iproute2')

#: The two hosts' addresses, on the veth pair only (inside the test's namespaces).
HOST_A, HOST_B = '10.213.7.1', '10.213.7.2'
SETPOINT_N = 4.2

OBSERVER = textwrap.dedent(f'''
    import sys, time, rclpy
    from deap_msgs.msg import ControllerState
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    wait_s = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('observer')
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    wrenches, states = [], []
    node.create_subscription(WrenchStamped, '/load_cell/wrench', wrenches.append, reliable)
    node.create_subscription(ControllerState, '/controller/state', states.append, reliable)
    pub = node.create_publisher(Float64, '/force_setpoint', reliable)
    end = time.monotonic() + wait_s
    while time.monotonic() < end and not wrenches:
        rclpy.spin_once(node, timeout_sec=0.05)
    print('wrenches', len(wrenches), flush=True)
    if not wrenches:
        sys.exit(3)
    end = time.monotonic() + 60.0
    while time.monotonic() < end:
        pub.publish(Float64(data={SETPOINT_N!r}))
        for _ in range(10):
            rclpy.spin_once(node, timeout_sec=0.01)
        if states and states[-1].setpoint_n == {SETPOINT_N!r} and states[-1].command_v > 0.5 \\
                and abs(wrenches[-1].wrench.force.y - {SETPOINT_N!r}) < 0.05:
            print('closed loop', states[-1].command_v, wrenches[-1].wrench.force.y, flush=True)
            sys.exit(0)
    print('no closed loop', states[-1] if states else None, flush=True)
    sys.exit(4)
''')


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=10)


@pytest.fixture
def two_hosts():
    """Namespaces (a, b) joined by a veth pair; removed at the end."""
    tag = uuid.uuid4().hex[:6]
    a, b = f'deap-a-{tag}', f'deap-b-{tag}'
    try:
        _ip('netns', 'add', a)
        _ip('netns', 'add', b)
        _ip('link', 'add', f'va-{tag}', 'netns', a, 'type', 'veth', 'peer', 'name', f'vb-{tag}', 'netns', b)
        for ns, dev, addr in ((a, f'va-{tag}', HOST_A), (b, f'vb-{tag}', HOST_B)):
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', dev)
            _ip('-n', ns, 'link', 'set', dev, 'up', 'multicast', 'on')
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)  # SUBNET discovery's multicast
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True, timeout=10)


def _in(ns: str, argv: list[str], env: dict[str, str], log, processes: list[NodeProcess]) -> NodeProcess:
    process = NodeProcess(['ip', 'netns', 'exec', ns, *argv], env, log)
    processes.append(process)
    return process


def _node(package: str, executable: str, params: dict | None = None) -> list[str]:
    return [resolve_executable(package, executable), *ros_args(params=params)]


@pytest.mark.parametrize('mode', ['network', 'localhost'])
def test_bench_over_two_hosts(two_hosts, tmp_path, mode):
    a, b = two_hosts
    env = ros_env(17, base={**os.environ, 'DEAP_DDS': mode})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == ('SUBNET' if mode == 'network' else 'SYSTEM_DEFAULT')
    processes: list[NodeProcess] = []
    try:
        _in(a, _node('deap_sim', 'plant'), env, tmp_path / 'plant.log', processes)
        _in(a, _node('deap_driver', 'load_cell'), env, tmp_path / 'load_cell.log', processes)
        _in(a, _node('deap_driver', 'hv_amplifier', {'auto_activate': True}), env,
            tmp_path / 'hv.log', processes)
        processes[-1].wait_output('ARMED', timeout=60.0)  # host A's own loop runs either way
        _in(b, _node('deap_control', 'force_controller'), env, tmp_path / 'controller.log', processes)
        observer = _in(b, [sys.executable, '-c', OBSERVER, '20' if mode == 'network' else '8'], env,
                       tmp_path / 'observer.log', processes)
        code = observer.wait(120.0)
        if mode == 'network':
            assert code == 0, observer.output() + processes[2].tail(5)
            assert 'closed loop' in observer.output()
            assert 'FAULT' not in processes[2].output()
        else:
            assert code == 3, observer.output()  # host B never saw host A's load cell
            assert 'wrenches 0' in observer.output()
    finally:
        for process in reversed(processes):
            process.stop()
