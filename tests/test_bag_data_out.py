"""Data out of a bag as a user types it: ``ros2 run deap_bench info BAG`` and
``ros2 run deap_bench export BAG`` through the ament index (``ros2run`` on the PyPI path)."""

from __future__ import annotations

import csv
import shutil
import subprocess

from deap_bag import BagWriter, bench_typestore

STORE = bench_typestore()


def _ros2run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([shutil.which('ros2run') or 'ros2run', 'deap_bench', *argv],
                          capture_output=True, text=True, timeout=120)


def test_info_and_export_run_as_executables_of_deap_bench(tmp_path):
    bag = tmp_path / 'run'
    with BagWriter(bag, fsync=False) as w:
        for i in range(10):
            data = STORE.serialize_cdr(STORE.types['std_msgs/msg/Float64'](data=0.5 * i), 'std_msgs/msg/Float64')
            w.write('/force_setpoint', data, 1_798_084_800_000_000_000 + i * 10_000_000, msgtype='std_msgs/msg/Float64')
    info = _ros2run('info', str(bag))
    assert info.returncode == 0, info.stderr
    assert 'Topic information: Topic: /force_setpoint | Type: std_msgs/msg/Float64 | Count: 10 |' in info.stdout
    assert 'Duration:          0.090000000s' in info.stdout
    done = _ros2run('export', str(bag), '--format', 'csv')
    assert done.returncode == 0, done.stderr
    with open(tmp_path / 'run_export' / 'force_setpoint.csv', newline='') as f:
        assert [float(r['data']) for r in csv.DictReader(f)] == [0.5 * i for i in range(10)]
    bad = _ros2run('info', str(tmp_path / 'nothing'))
    assert bad.returncode == 1 and bad.stderr.strip().count('\n') == 0 and 'does not exist' in bad.stderr
