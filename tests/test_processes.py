"""The process manager (deap_bench.processes): resolution, argument building, stop escalation.

The children are small Python scripts that install their signal handlers, then
say ``ready``; the tests wait for that line in the child's log before
signalling it (a wait on the child's own output, not a sleep).
"""

import contextlib
import os
import signal
import sys
import textwrap
import time
from pathlib import Path

import pytest

from deap_bench.processes import (
    DDS_MODES,
    DDS_PROFILE_VAR,
    SETPRIV,
    DomainLease,
    NodeProcess,
    ProcessGroup,
    dds_env,
    dds_profile_dir,
    resolve_executable,
    ros_args,
    ros_env,
    yaml_scalar,
)


def child(tmp_path: Path, name: str, body: str) -> list[str]:
    """argv of a Python child that runs ``body`` after its imports, then says ready and waits."""
    script = tmp_path / f'{name}.py'
    script.write_text(textwrap.dedent('''\
        import os, signal, sys, time
        def log(text):
            print(text, flush=True)
        ''') + textwrap.dedent(body) + textwrap.dedent('''\
        log('ready')
        while True:
            time.sleep(0.05)
        '''))
    return [sys.executable, str(script)]


@contextlib.contextmanager
def sigint_handler(handler):
    """``handler`` for SIGINT in this process while the block runs."""
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def alive_pid(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purposes
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(')')[-1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def test_resolve_executable_like_ros2_run():
    from ament_index_python.packages import get_package_prefix
    path = resolve_executable('deap_bench', 'experiment')
    assert path == os.path.join(get_package_prefix('deap_bench'), 'lib', 'deap_bench', 'experiment')
    assert os.access(path, os.X_OK)
    with pytest.raises(LookupError, match="package 'no_such_pkg' not found"):
        resolve_executable('no_such_pkg', 'x')
    with pytest.raises(FileNotFoundError, match="no executable 'nope' in package 'deap_bench'"):
        resolve_executable('deap_bench', 'nope')


def test_ros_args_and_scalars():
    assert ros_args() == []
    args = ros_args(params={'v_kv_max_v': 10000.0, 'auto_activate': True, 'n': 3, 'type': 'pid',
                            'path': '/tmp/a b.yaml', 'levels': [1.0, 2.0], 'empty': ''},
                    params_file='/x/p.yaml', remap={'/a': '/b'}, node_name='hv')
    assert args == ['--ros-args', '-r', '__node:=hv', '-r', '/a:=/b', '--params-file', '/x/p.yaml',
                    '-p', 'v_kv_max_v:=10000.0', '-p', 'auto_activate:=true', '-p', 'n:=3', '-p', 'type:=pid',
                    '-p', "path:='/tmp/a b.yaml'", '-p', 'levels:=[1.0,2.0]', '-p', "empty:=''"]
    assert yaml_scalar(False) == 'false' and yaml_scalar(0.5) == '0.5' and yaml_scalar("it's: x") == "'it''s: x'"


def test_every_float_stays_a_double_on_the_command_line():
    """YAML 1.1 (rcl's parser) reads ``1e-05`` as a string: a mantissa with a dot is a double."""
    assert yaml_scalar(1e-05) == '1.0e-05' and yaml_scalar(2.5e-12) == '2.5e-12'
    assert yaml_scalar(1e+300) == '1.0e+300' and yaml_scalar(-3e-07) == '-3.0e-07'
    assert yaml_scalar(float('inf')) == '.inf' and yaml_scalar(float('-inf')) == '-.inf'
    assert yaml_scalar(float('nan')) == '.nan'
    import yaml
    for value in (1e-05, 2.5e-12, 1e+300, 1e-12, 10000.0):
        assert yaml.safe_load(yaml_scalar(value)) == value


def test_ros_env():
    env = ros_env(7, base={'PATH': '/bin'}, EXTRA='1')
    assert env['ROS_DOMAIN_ID'] == '7' and env['PATH'] == '/bin' and env['EXTRA'] == '1'
    assert env['PYTHONUNBUFFERED'] == '1'
    # the project's profile: UDP on localhost, applied as it is (not LOCALHOST, which adds SHM)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert Path(env[DDS_PROFILE_VAR]).name == 'fastdds_localhost.xml'
    assert Path(env[DDS_PROFILE_VAR]).is_file()
    kept = ros_env(None, base={'ROS_DOMAIN_ID': '3', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert kept['ROS_DOMAIN_ID'] == '3' and kept['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'


def test_dds_modes(tmp_path):
    network = dds_env({'DEAP_DDS': 'network'})
    assert network['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert Path(network[DDS_PROFILE_VAR]).name == 'fastdds_network.xml'
    assert dds_env({'DEAP_DDS': 'user', DDS_PROFILE_VAR: '/x.xml'}) == {}
    own = tmp_path / 'mine.xml'
    own.write_text('<profiles/>')
    # a profile of the user's own is kept, unless a mode is asked for
    assert dds_env({DDS_PROFILE_VAR: str(own)}) == {}
    assert Path(dds_env({DDS_PROFILE_VAR: str(own), 'DEAP_DDS': 'localhost'})[DDS_PROFILE_VAR]
                ).name == 'fastdds_localhost.xml'
    with pytest.raises(ValueError, match='DEAP_DDS'):
        dds_env({'DEAP_DDS': 'shm'})


@pytest.mark.parametrize('name', sorted(name for name, _ in DDS_MODES.values()))
def test_dds_profiles_turn_shared_memory_off(name):
    """Each profile replaces the builtin transports (UDPv4 and SHM) with one UDPv4 transport."""
    import xml.etree.ElementTree as ET
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(dds_profile_dir() / name).getroot()
    kinds = [t.findtext('p:type', namespaces=ns) for t in root.iterfind('.//p:transport_descriptor', ns)]
    assert kinds == ['UDPv4']
    participant = root.find('p:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    assert participant.findtext('p:rtps/p:useBuiltinTransports', namespaces=ns) == 'false'
    if name == 'fastdds_localhost.xml':
        white = [a.text for a in root.iterfind('.//p:interfaceWhiteList/p:address', ns)]
        assert white == ['127.0.0.1']


def test_sigint_is_enough_for_a_well_behaved_node(tmp_path):
    p = NodeProcess(child(tmp_path, 'nice', '''
        signal.signal(signal.SIGINT, lambda *_: (log('clean shutdown'), sys.exit(7)))
        '''), None, tmp_path / 'nice.log')
    p.wait_output('ready')
    assert p.alive() and p.returncode is None
    start = time.monotonic()
    assert p.stop(timeout=5.0) == 7
    assert time.monotonic() - start < 4.0  # no escalation
    assert 'clean shutdown' in p.output()
    assert not p.alive() and p.returncode == 7
    assert p.stop() == 7  # stopping again only reports


def test_escalates_to_sigterm_when_sigint_is_ignored(tmp_path):
    p = NodeProcess(child(tmp_path, 'deaf', '''
        signal.signal(signal.SIGINT, lambda *_: log('SIGINT ignored'))
        signal.signal(signal.SIGTERM, lambda *_: (log('SIGTERM'), sys.exit(5)))
        '''), None, tmp_path / 'deaf.log')
    p.wait_output('ready')
    start = time.monotonic()
    assert p.stop(timeout=0.5) == 5
    took = time.monotonic() - start
    assert took >= 0.5  # it waited out the SIGINT stage
    out = p.output()
    assert out.index('SIGINT ignored') < out.index('SIGTERM')


def test_escalates_to_sigkill_of_the_whole_group(tmp_path):
    pid_file = tmp_path / 'grandchild.pid'
    p = NodeProcess(child(tmp_path, 'stubborn', f'''
        import subprocess
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, _f: log(f'ignored {{signum}}'))
        g = subprocess.Popen([sys.executable, '-c', 'import time\\nwhile True: time.sleep(1)'])
        open({str(pid_file)!r}, 'w').write(str(g.pid))
        '''), None, tmp_path / 'stubborn.log')
    p.wait_output('ready')
    grandchild = int(pid_file.read_text())
    assert alive_pid(grandchild)
    assert p.stop(timeout=0.3) == -signal.SIGKILL
    out = p.output()
    assert f'ignored {int(signal.SIGINT)}' in out and f'ignored {int(signal.SIGTERM)}' in out
    # the grandchild shared the session: killed with it (reaped by init)
    deadline = time.monotonic() + 5.0
    while alive_pid(grandchild) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not alive_pid(grandchild)


def test_child_runs_in_its_own_session(tmp_path):
    p = NodeProcess(child(tmp_path, 'session', 'log(f"sid {os.getsid(0)} pgid {os.getpgid(0)}")\n'), None,
                    tmp_path / 'session.log', name='session')
    p.wait_output('ready')
    assert f'sid {p.pid} pgid {p.pid}' in p.output()
    assert os.getsid(0) != p.pid
    assert repr(p).startswith(f'<NodeProcess session pid {p.pid} running')
    p.stop(timeout=2.0)


@pytest.mark.skipif(not SETPRIV, reason='util-linux setpriv is not installed')
def test_children_get_sigterm_when_the_parent_is_killed(tmp_path):
    marker = tmp_path / 'terminated'
    node = child(tmp_path, 'orphan', f'''
        def bye(*_):
            open({str(marker)!r}, 'w').write('SIGTERM')
            sys.exit(0)
        signal.signal(signal.SIGTERM, bye)
        ''')
    # a parent that starts the node, says its pid, and is then killed with SIGKILL
    parent = NodeProcess([sys.executable, '-c', textwrap.dedent(f'''
        import sys, time
        from deap_bench.processes import NodeProcess
        p = NodeProcess({node!r}, None, {str(tmp_path / 'orphan.log')!r})
        print(p.pid, flush=True)
        while True:
            time.sleep(1)
        ''')], None, tmp_path / 'parent.log', parent_death_signal=None)
    deadline = time.monotonic() + 10.0
    while not (tmp_path / 'orphan.log').exists() or 'ready' not in (tmp_path / 'orphan.log').read_text():
        assert time.monotonic() < deadline and parent.alive(), parent.output()
        time.sleep(0.01)
    node_pid = int(parent.output().split()[0])
    assert alive_pid(node_pid)
    parent.signal(signal.SIGKILL)
    assert parent.wait(10.0) == -signal.SIGKILL
    # the child creates the file, then writes it: wait for the text, not the file
    while not (marker.exists() and marker.read_text()) and time.monotonic() < deadline + 10.0:
        time.sleep(0.01)
    assert marker.read_text() == 'SIGTERM'


def test_wait_and_signal(tmp_path):
    p = NodeProcess([sys.executable, '-c', 'import sys; print("bye"); sys.exit(3)'], None, tmp_path / 'w.log')
    assert p.wait(10.0) == 3
    assert p.output() == 'bye\n'
    p.signal(signal.SIGINT)  # an ended process: nothing happens
    long = NodeProcess([sys.executable, '-c', 'import time; time.sleep(30)'], None, tmp_path / 'l.log')
    assert long.wait(0.05) is None
    long.signal(signal.SIGKILL)
    assert long.wait(10.0) == -signal.SIGKILL
    with pytest.raises(ValueError, match='argv'):
        NodeProcess([], None, tmp_path / 'x.log')
    with pytest.raises(ValueError, match='timeout'):
        p.stop(timeout=-1.0)


def test_group_stops_all_newest_first_on_an_exception(tmp_path):
    order = tmp_path / 'order.txt'
    body = '''
        def done(*_):
            with open({order!r}, 'a') as f:
                f.write(NAME + '\\n')
            sys.exit(0)
        signal.signal(signal.SIGINT, done)
        '''
    started = []
    with pytest.raises(RuntimeError, match='boom'):
        with ProcessGroup(tmp_path / 'logs', env={**os.environ, 'X': '1'}) as group:
            for name in ('first', 'second', 'third'):
                argv = child(tmp_path, name, f'NAME = {name!r}\n' + textwrap.dedent(body.format(order=str(order))))
                started.append(group.start(argv, name=name))
            for p in started:
                p.wait_output('ready')
            assert [p.name for p in group.alive()] == ['first', 'second', 'third']
            raise RuntimeError('boom')
    assert not any(p.alive() for p in started)
    assert order.read_text().split() == ['third', 'second', 'first']
    assert [p.log_path.name for p in started] == ['00-first.log', '01-second.log', '02-third.log']


def test_stop_all_defers_a_second_ctrl_c_until_everything_is_stopped(tmp_path):
    # each child, when asked to stop, sends SIGINT back to this process (a user
    # pressing Ctrl-C again): stop_all must still stop both, then raise it
    body = '''
        def bye(*_):
            os.kill(os.getppid(), signal.SIGINT)
            sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        '''
    group = ProcessGroup(tmp_path / 'logs')
    procs = [group.start(child(tmp_path, n, body), name=n) for n in ('a', 'b')]
    for p in procs:
        p.wait_output('ready')
    # SIGINT raises KeyboardInterrupt here, however the suite was started: under nohup or
    # `cmd &` in a script this process inherits SIGINT ignored, and stop_all then rightly
    # hands the deferred SIGINT to that disposition (test below)
    with sigint_handler(signal.default_int_handler), pytest.raises(KeyboardInterrupt):
        group.stop_all(timeout=5.0)
    assert [p.returncode for p in procs] == [0, 0]


def test_stop_all_leaves_an_ignored_sigint_ignored(tmp_path):
    """The deferral is transparent: a SIGINT this process ignores is still ignored after the stop."""
    body = '''
        def bye(*_):
            os.kill(os.getppid(), signal.SIGINT)
            sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        '''
    group = ProcessGroup(tmp_path / 'logs')
    procs = [group.start(child(tmp_path, n, body), name=n) for n in ('a', 'b')]
    for p in procs:
        p.wait_output('ready')
    with sigint_handler(signal.SIG_IGN):
        group.stop_all(timeout=5.0)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert [p.returncode for p in procs] == [0, 0]


def test_stop_all_reports_codes(tmp_path):
    group = ProcessGroup(tmp_path / 'logs')
    p = group.start([sys.executable, '-c', 'import sys; sys.exit(4)'], name='quick')
    assert p.wait(10.0) == 4
    assert group.stop_all() == {f'quick ({p.pid})': 4}
    assert group.alive() == []


def test_consecutive_domain_leases_take_different_ids(tmp_path):
    ids = []
    for _ in range(3):
        with DomainLease(ids=[5, 6, 7], lock_dir=tmp_path) as lease:
            ids.append(lease.domain_id)
    assert ids[0] != ids[1] != ids[2] and len(set(ids)) == 3


def test_domain_leases_are_exclusive(tmp_path):
    a = DomainLease(ids=[5, 6], lock_dir=tmp_path)
    b = DomainLease(ids=[5, 6], lock_dir=tmp_path)
    assert {a.domain_id, b.domain_id} == {5, 6}
    with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID among 5-6'):
        DomainLease(ids=[5, 6], lock_dir=tmp_path)
    freed = a.domain_id
    a.release()
    with DomainLease(ids=[5, 6], lock_dir=tmp_path) as c:
        assert c.domain_id == freed
    b.release()
    with pytest.raises(ValueError, match='ids'):
        DomainLease(ids=[], lock_dir=tmp_path)


def test_process_state_tells_a_spinning_process_from_a_sleeping_one(tmp_path):
    """deap_testing.rosgraph.process_state, the failure message of a wait on a silent node."""
    from deap_testing.rosgraph import process_state
    spin = NodeProcess([sys.executable, '-c', 'print("ready", flush=True)\nwhile True: pass'], None,
                       tmp_path / 'spin.log')
    idle = NodeProcess([sys.executable, '-c', 'import time; print("ready", flush=True); time.sleep(60)'], None,
                       tmp_path / 'idle.log')
    try:
        spin.wait_output('ready')
        idle.wait_output('ready')
        busy_line = process_state(spin.pid, stacks=False)
        idle_line = process_state(idle.pid, stacks=False)
    finally:
        spin.stop()
        idle.stop()
    assert busy_line.startswith(f'pid {spin.pid}: state R'), busy_line
    assert float(busy_line.split(', ')[1].split()[0]) > 0.3, busy_line   # about 1.0 on a free core
    assert idle_line.startswith(f'pid {idle.pid}: state S'), idle_line
    assert float(idle_line.split(', ')[1].split()[0]) < 0.1, idle_line
    assert 'no state' in process_state(2 ** 22 + 1)
