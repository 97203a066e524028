"""The ``ros2`` stand-in of the PyPI path (``bin/standin/ros2``, :mod:`deap_bench.ros2_standin`)
against ros2cli jazzy itself.

``tests/data/ros2cli/transcripts.json`` holds what the real CLI (with its daemon) printed,
typed one command after the other against ``ros2 run deap_driver hv_amplifier`` alone: the
stand-in must print the same on stdout and stderr and exit with the same status. Only what
differs from run to run is masked: endpoint GIDs, header stamps, ``hz``'s figures, how many
times "Waiting for ..." repeats, and whether ``service call`` waited for its service.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
STANDIN = REPO / 'bin' / 'standin' / 'ros2'
TRANSCRIPTS = json.loads((REPO / 'tests' / 'data' / 'ros2cli' / 'transcripts.json').read_text(encoding='utf-8'))


def _masked(text: str) -> str:
    text = text.replace('waiting for service to become available...\n', '')   # printed unless discovery was quick
    text = re.sub(r'GID: [0-9a-f.]+', 'GID: <gid>', text)
    text = re.sub(r'(?m)^(\s+)(sec|nanosec): \d+$', r'\1\2: <n>', text)
    lines = text.split('\n')
    kept = [line for k, line in enumerate(lines)
            if not (k and line == lines[k - 1] and line.startswith('Waiting for at least'))]
    return '\n'.join(kept)


def _env(graph) -> dict[str, str]:
    return {**os.environ, **graph.env}


def _ros2(graph, argv: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    assert argv[0] == 'ros2'
    return subprocess.run([str(STANDIN), *argv[1:]], env=_env(graph), capture_output=True, text=True,
                          timeout=timeout_s)


def _same(graph, entry: dict) -> None:
    done = _ros2(graph, entry['argv'])
    where = ' '.join(entry['argv'])
    assert _masked(done.stdout) == _masked(entry['stdout']), where
    assert _masked(done.stderr) == _masked(entry['stderr']), where
    assert done.returncode == entry['rc'], where


def _node(graph):
    node = graph.run('deap_driver', 'hv_amplifier')
    ready = _ros2(graph, ['ros2', 'param', 'get', '/hv_amplifier', 'backend', '--timeout', '60'])
    assert ready.stdout == 'String value is: sim\n', ready
    return node


#: The commands that change the node (its parameters, its lifecycle state), in the order typed;
#: the others read it and were typed before (``READ_FIRST``) or after them.
CHANGES = ('param_set', 'param_set_refused', 'param_set_type', 'param_describe', 'param_dump', 'param_load',
           'lifecycle_set', 'lifecycle_get2', 'lifecycle_set_bad', 'lifecycle_set_invalid')
READ_FIRST = ('node_list', 'node_info', 'param_list', 'param_get', 'param_get_int', 'param_get_missing',
              'param_get_node_missing', 'lifecycle_nodes', 'lifecycle_get')


def _all_same(graph, entries: list[dict]) -> None:
    """Each entry as :func:`_same`, four at a time (what they read does not change meanwhile)."""
    with ThreadPoolExecutor(4) as pool:
        for future in [pool.submit(_same, graph, entry) for entry in entries]:
            future.result()


#: The parameter file the transcript's ``ros2 param load`` loaded (its slew is in the status
#: echoed after it; the command timeout is the default), written afresh for each run.
LOADED_PARAMETERS = '/hv_amplifier:\n  ros__parameters:\n    slew_rate_v_per_s: 8.0\n    command_timeout_s: 0.5\n'


def _with_parameter_file(entry: dict, folder: Path) -> dict:
    """``entry`` (``ros2 param load NODE FILE``) with its file written into ``folder``."""
    path = folder / Path(entry['argv'][-1]).name
    path.write_text(LOADED_PARAMETERS, encoding='utf-8')
    return {**entry, 'argv': [*entry['argv'][:-1], str(path)]}


def test_every_command_on_a_node_prints_what_ros2cli_prints(ros_graph, tmp_path):
    """node, param, lifecycle, service and topic verbs on one node: those that change it in the
    order they were typed (its parameters set and loaded, then configured, as with the real CLI),
    those that read it before and after them; then, inactive, a refused activation, the other
    types of ``param get``, a service call, and ``topic hz`` until Ctrl-C."""
    _node(ros_graph)
    entries = {e['name']: e for e in TRANSCRIPTS['hv_amplifier']}
    entries['param_load'] = _with_parameter_file(entries['param_load'], tmp_path)
    _all_same(ros_graph, [entries[name] for name in READ_FIRST])
    for name in CHANGES:
        _same(ros_graph, entries[name])
    _all_same(ros_graph, [e for name, e in entries.items() if name not in CHANGES + READ_FIRST + ('topic_echo_once',)])
    _same(ros_graph, entries['topic_echo_once'])   # alone: its subscription would count in topic info
    inactive = {e['name']: e for e in TRANSCRIPTS['hv_amplifier_inactive']}
    _same(ros_graph, inactive['activate_refused'])   # (its 'configure' is the lifecycle_set above)
    _all_same(ros_graph, [e for name, e in inactive.items() if name not in ('configure', 'activate_refused')])
    _hz_until_ctrl_c(ros_graph)


def test_errors_without_a_node_print_what_ros2cli_prints(ros_graph):
    _all_same(ros_graph, TRANSCRIPTS['no_node'])


def test_pub_once_reaches_echo_once(ros_graph):
    pair = TRANSCRIPTS['pub_echo']
    echo = subprocess.Popen([str(STANDIN), *pair['echo']['argv'][1:]], env=_env(ros_graph),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pub = _ros2(ros_graph, pair['pub']['argv'])
        out, err = echo.communicate(timeout=60)
    finally:
        echo.kill()
    assert pub.returncode == 0 and _masked(pub.stdout).endswith(_masked(pair['pub']['stdout'])), pub
    assert (out, err, echo.returncode) == (pair['echo']['stdout'], pair['echo']['stderr'], pair['echo']['rc'])


def _hz_until_ctrl_c(ros_graph) -> None:
    """``topic hz`` prints the rate once a second, as ros2topic, and Ctrl-C ends it."""
    hz = subprocess.Popen([str(STANDIN), *TRANSCRIPTS['topic_hz']['argv'][1:]], env=_env(ros_graph),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        while len(lines) < 4:   # two reports; the status goes out once a second while not live
            line = hz.stdout.readline()
            assert line, hz.stderr.read()
            lines.append(line.rstrip('\n'))
        hz.send_signal(signal.SIGINT)
        rc = hz.wait(timeout=20)
    finally:
        hz.kill()
    real = TRANSCRIPTS['topic_hz']['stdout'].split('\n')
    shape = [re.sub(r'\d+\.\d+|\d+', 'N', line) for line in real[:4]]
    assert [re.sub(r'\d+\.\d+|\d+', 'N', line) for line in lines] == shape
    rate = float(lines[2].split(': ')[1])
    assert 0.8 < rate < 1.2, lines
    assert rc == 2   # ros2cli's status for Ctrl-C (signal.SIGINT), as the real CLI gave it here


def test_what_the_stand_in_lacks_says_what_to_use_and_a_daemon_is_not_needed(capsys):
    from deap_bench.ros2_standin.main import main
    assert main(['daemon', 'start']) == 0   # a script that starts the daemon first goes on
    assert 'no daemon' in capsys.readouterr().out
    assert main(['daemon', 'status']) == 0 and capsys.readouterr().out == 'The daemon is not running\n'
    assert main(['bag', 'record', '-a']) == 1
    err = capsys.readouterr().err
    assert err.startswith('ros2 bag: not in this ros2') and 'ros2 run deap_bench recorder' in err
    with pytest.raises(SystemExit) as usage:   # anything else: argparse's usage error, status 2 as ros2cli
        main(['nosuch'])
    assert usage.value.code == 2 and "invalid choice: 'nosuch'" in capsys.readouterr().err
