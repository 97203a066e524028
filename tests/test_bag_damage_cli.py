"""``analyze``, ``recover`` and ``identify`` on damaged bags and broken ``metadata.yaml``: one clear
line per problem, no traceback; exit 0 with a warning when data was skipped, 1 when the input
is unusable.

Two tests run the commands as a user runs them (``ros2run deap_analysis analyze``,
``python -m deap_bag.recover``), in processes of their own; the others call the same
entry points in the test's process (a process costs 2-3 s of start-up here), output captured.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import subprocess
import sys
import traceback
from pathlib import Path

import numpy as np
import pytest
import yaml

from deap_bag import BagReader, BagWriter, bench_typestore

STORE = bench_typestore()
F64 = STORE.types['std_msgs/msg/Float64']
T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def _wrench(t_ns: int, force_n: float) -> bytes:
    g = STORE.types
    msg = g['geometry_msgs/msg/WrenchStamped'](
        header=g['std_msgs/msg/Header'](stamp=g['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                                              nanosec=t_ns % 10**9),
                                        frame_id='load_cell'),
        wrench=g['geometry_msgs/msg/Wrench'](force=g['geometry_msgs/msg/Vector3'](x=0.0, y=force_n, z=0.0),
                                             torque=g['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)))
    return STORE.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped')


def bench_bag(path: Path, *, finish: bool = True, duration_s: float = 3.0) -> Path:
    """A step 4 N -> 3.5 N at 1 s: set point, load-cell force (first order, 50 ms) and HV
    monitor at 1 kHz. ``finish=False`` leaves the bag as a killed recorder does."""
    w = BagWriter(path, fsync=False, config={'controller': {'type': 'pid'}})
    w.add_topic('/force_setpoint', 'std_msgs/msg/Float64')
    w.add_topic('/load_cell/wrench', 'geometry_msgs/msg/WrenchStamped')
    w.add_topic('/hv_amplifier/voltage', 'std_msgs/msg/Float64')
    for i in range(int(duration_s * 1000)):
        t = i * 1e-3
        sp = 4.0 if t < 1.0 else 3.5
        force = 4.0 if t < 1.0 else 3.5 + 0.5 * np.exp(-(t - 1.0) / 0.05)
        ns = T0 + i * MS
        w.write('/force_setpoint', STORE.serialize_cdr(F64(data=sp), 'std_msgs/msg/Float64'), ns)
        w.write('/load_cell/wrench', _wrench(ns, force), ns + 10_000)
        w.write('/hv_amplifier/voltage', STORE.serialize_cdr(F64(data=3000.0 + 100 * force),
                                                              'std_msgs/msg/Float64'), ns + 20_000)
    w.flush()
    if not finish:
        snapshot = path.with_name(path.name + '_killed')
        shutil.copytree(path, snapshot)
        w.close()
        shutil.rmtree(path)
        snapshot.rename(path)
        return path
    w.close()
    return path


def damage_chunk(bag: Path, index: int) -> tuple[int, int]:
    """Flip a byte inside the records of chunk ``index``; return its offset and message count."""
    with BagReader(bag) as r:
        seg = r.scans[0].segments[index]
        counts = sum((seg.index_counts or {}).values())
    mcap = bag / f'{bag.name}_0.mcap'
    data = bytearray(mcap.read_bytes())
    data[seg.data_start + seg.data_size // 2] ^= 0x40
    mcap.write_bytes(bytes(data))
    return seg.offset, counts


def run_process(*argv: str) -> subprocess.CompletedProcess:
    """The command in a process of its own, as a user types it."""
    cmd = list(argv)
    if cmd[0] in ('analyze', 'identify'):
        cmd = [shutil.which('ros2run') or 'ros2run', 'deap_analysis', *cmd]
    elif cmd[0] == 'recover':
        cmd = [sys.executable, '-m', 'deap_bag.recover', *cmd[1:]]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def run(*argv: str) -> subprocess.CompletedProcess:
    """The command's entry point in this process, its output captured; an exception that
    escapes it is printed as the traceback a user would see."""
    from deap_analysis import cli, identify_cli
    from deap_bag import recover
    main = {'analyze': cli.main, 'identify': identify_cli.main, 'recover': recover.main}[argv[0]]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv[1:]))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except Exception:
            traceback.print_exc()
            code = 1
    return subprocess.CompletedProcess(list(argv), code, out.getvalue(), err.getvalue())


def lines_of(text: str, prefix: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(prefix)]


def no_traceback(p: subprocess.CompletedProcess) -> None:
    assert 'Traceback' not in p.stderr and 'Traceback' not in p.stdout, p.stderr


def test_analyze_a_finished_bag_with_a_bad_chunk_warns_once_and_exits_0(tmp_path):
    bag = bench_bag(tmp_path / 'run')
    offset, lost = damage_chunk(bag, 30)
    assert lost > 100
    p = run_process('analyze', str(bag), '--no-plots')
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    warnings = lines_of(p.stderr, 'analyze: warning:')
    assert len(warnings) == 1, p.stderr
    assert f'{bag / "run_0.mcap"}: byte {offset}: chunk fails its CRC check' in warnings[0]
    assert f'lost {lost} messages received' in warnings[0] and 's into the bag' in warnings[0]
    assert '| step |' in p.stdout  # the table of the rest


def test_analyze_an_unfinished_bag_with_a_bad_chunk(tmp_path):
    bag = bench_bag(tmp_path / 'run', finish=False)
    offset, lost = damage_chunk(bag, 5)
    p = run('analyze', str(bag), '--no-plots')
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    (warning,) = lines_of(p.stderr, 'analyze: warning:')
    assert f'byte {offset}:' in warning and f'lost {lost} messages' in warning
    assert 'unfinished' in p.stderr


def test_a_bag_with_nothing_readable_is_one_error_line_and_exit_1(tmp_path):
    bag = tmp_path / 'tiny'
    with BagWriter(bag, fsync=False) as w:
        for i in range(10):  # one chunk
            w.write('/force_setpoint', STORE.serialize_cdr(F64(data=1.0), 'std_msgs/msg/Float64'),
                    T0 + i * MS, msgtype='std_msgs/msg/Float64')
    offset, lost = damage_chunk(bag, 0)
    for cmd in (('analyze', str(bag), '--no-plots'), ('recover', str(bag), '-o', str(tmp_path / 'out'))):
        p = run_process(*cmd)
        no_traceback(p)
        assert p.returncode == 1, p.stderr
        (error,) = [line for line in p.stderr.splitlines() if line.strip()]
        assert error.startswith(f'{cmd[0]}: error:') and f'byte {offset}' in error and f'lost {lost}' in error
    assert not (tmp_path / 'out').exists()

def test_the_deprecated_deap_bench_analyze_names_the_new_command_and_still_works(tmp_path):
    bag = tmp_path / 'tiny'
    with BagWriter(bag, fsync=False) as w:
        for i in range(10):  # one chunk
            w.write('/force_setpoint', STORE.serialize_cdr(F64(data=1.0), 'std_msgs/msg/Float64'),
                    T0 + i * MS, msgtype='std_msgs/msg/Float64')
    offset, lost = damage_chunk(bag, 0)
    p = subprocess.run([shutil.which('ros2run') or 'ros2run', 'deap_bench', 'analyze', str(bag), '--no-plots'],
                       capture_output=True, text=True, timeout=180)
    no_traceback(p)
    assert p.returncode == 1, p.stderr
    note, error = [line for line in p.stderr.splitlines() if line.strip()]
    assert note == 'note: `ros2 run deap_bench analyze` is deprecated; use `ros2 run deap_analysis analyze`'
    assert error.startswith('analyze: error:') and f'byte {offset}' in error




def test_recover_reports_the_loss_and_writes_it_into_the_recovered_bag(tmp_path):
    bag = bench_bag(tmp_path / 'run')
    with BagReader(bag) as r:
        total = r.message_count
    offset, lost = damage_chunk(bag, 12)
    out = tmp_path / 'fixed'
    p = run('recover', str(bag), '-o', str(out))
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    assert f'recovered:  {total - lost} messages' in p.stdout
    assert 'complete' not in p.stdout
    assert f'source:     {bag} (finished; damaged: 1 part(s), {lost} messages lost)' in p.stdout
    (damaged,) = lines_of(p.stdout, 'damaged:')
    assert f'byte {offset}: chunk fails its CRC check' in damaged
    (warning,) = lines_of(p.stderr, 'recover: warning:')
    assert f'{lost} messages lost' in warning
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == total - lost
    custom = info['custom_data']
    assert custom['deap_bench.recovery.complete'] == 'false'
    assert custom['deap_bench.recovery.lost_messages'] == str(lost)
    a, b = map(int, custom['deap_bench.recovery.lost_spans_ns'].split('-'))
    assert T0 < a < b < T0 + 3 * 10**9
    with BagReader(out) as r:
        assert r.complete and r.message_count == total - lost and r.verify() == []
        record = dict(r.metadata_records)['deap_bench.recovery']
        assert record['complete'] == 'false' and record['lost_messages'] == str(lost)
        assert any(f'{lost} messages of damaged parts lost' in w for w in r.warnings)
    # analysing the recovered bag still says what its source lost
    p = run('analyze', str(out), '--no-plots')
    assert p.returncode == 0 and any(f'{lost} messages of damaged parts lost' in line
                                     for line in lines_of(p.stderr, 'analyze: warning:')), p.stderr
    # an intact source gives a recovered bag that says it is complete
    clean = bench_bag(tmp_path / 'clean', duration_s=0.5)
    p = run('recover', str(clean), '-o', str(tmp_path / 'clean_copy'))
    assert p.returncode == 0 and not p.stderr.strip(), p.stderr
    info = yaml.safe_load((tmp_path / 'clean_copy' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['custom_data']['deap_bench.recovery.complete'] == 'true'


@pytest.mark.parametrize('offsets', [(0.3, 0.31), (0.6,), (0.97,), (0.999,)],
                         ids=['two flips', 'middle', 'summary', 'footer'])
def test_cli_lines_for_flips_across_the_file(tmp_path, offsets):
    bag = bench_bag(tmp_path / 'run', duration_s=1.0)
    mcap = bag / 'run_0.mcap'
    data = bytearray(mcap.read_bytes())
    for f in offsets:
        data[int(f * len(data))] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with BagReader(bag) as r:
        expected = len(r.verify())
    assert expected >= 1
    for cmd in (('analyze', str(bag), '--no-plots'), ('recover', str(bag), '-o', str(tmp_path / 'out'))):
        p = run(*cmd)
        no_traceback(p)
        assert p.returncode == 0, p.stderr
        if cmd[0] == 'analyze':
            assert len(lines_of(p.stderr, 'analyze: warning:')) == expected, p.stderr
        else:
            assert len(lines_of(p.stdout, 'damaged:')) == expected, p.stdout


BROKEN_METADATA = {
    'not YAML': b'rosbag2_bagfile_information: {version: 9, storage_identifier: [mcap\n',
    'not UTF-8': b'rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mc\xe9ap\n',
    'wrong type': None,  # relative_file_paths: 5
    'missing key': None,  # no storage_identifier
}


def _broken(bag: Path, case: str) -> str:
    path = bag / 'metadata.yaml'
    if BROKEN_METADATA[case] is not None:
        path.write_bytes(BROKEN_METADATA[case])
        return {'not YAML': 'is not valid YAML', 'not UTF-8': 'is not UTF-8'}[case]
    doc = yaml.safe_load(path.read_text())
    info = doc['rosbag2_bagfile_information']
    if case == 'wrong type':
        info['relative_file_paths'] = 5
        reason = 'relative_file_paths must be a list of file names, got int 5'
    else:
        del info['storage_identifier']
        reason = 'has no storage_identifier'
    path.write_text(yaml.safe_dump(doc))
    return reason


@pytest.mark.parametrize('case', list(BROKEN_METADATA))
def test_a_broken_metadata_yaml_is_a_warning_when_the_mcap_is_readable(tmp_path, case):
    bag = bench_bag(tmp_path / 'run', duration_s=1.5)
    reason = _broken(bag, case)
    p = run('analyze', str(bag), '--no-plots')
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    (warning,) = lines_of(p.stderr, 'analyze: warning:')
    assert f'{bag / "metadata.yaml"}' in warning and reason in warning
    assert 'reading the .mcap file(s) in the folder instead (run_0.mcap)' in warning
    p = run('recover', str(bag), '-o', str(tmp_path / 'out'))
    assert p.returncode == 0 and 'Traceback' not in p.stderr and reason in p.stdout, p.stdout + p.stderr
    # without the .mcap file: unusable, one error line
    (bag / 'run_0.mcap').unlink()
    p = run('analyze', str(bag), '--no-plots')
    no_traceback(p)
    assert p.returncode == 1
    (error,) = [line for line in p.stderr.splitlines() if line.strip()]
    assert error.startswith('analyze: error:') and reason in error and 'holds no .mcap file' in error


def test_identify_reads_a_damaged_ramp_and_says_what_it_skipped(tmp_path):
    from deap_analysis.synthetic import simulated_voltage_ramp, write_voltage_ramp_run
    ramp = simulated_voltage_ramp(duration_s=20.0)
    bag = write_voltage_ramp_run(tmp_path / 'ramp', ramp, include_actuator=False)
    offset, lost = damage_chunk(bag, 10)
    p = run('identify', str(bag), '-o', str(tmp_path / 'film.yaml'))
    no_traceback(p)
    (warning,) = lines_of(p.stderr, 'identify: warning:')
    assert f'byte {offset}: chunk fails its CRC check' in warning and f'lost {lost} messages' in warning
    assert p.returncode == 0, p.stderr
    assert (tmp_path / 'film.yaml').exists()
    (bag / 'ramp_0.mcap').write_bytes(b'garbage, not MCAP')
    p = run('identify', str(bag), '-o', str(tmp_path / 'film2.yaml'))
    no_traceback(p)
    assert p.returncode == 1
    (error,) = [line for line in p.stderr.splitlines() if line.strip()]
    assert error.startswith('identify: error:') and 'bad magic' in error
    assert not (tmp_path / 'film2.yaml').exists()
