"""The fake board's command line and helpers (deap_driver.fake_board)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import deap_driver
from deap_driver.backends.serial_amplifier import SerialAmplifier, SerialAmplifierSettings
from deap_driver.backends.serial_load_cell import SerialLoadCell, SerialLoadCellSettings
from deap_driver.fake_board import FakeBoard, FakeLoadCell, LoadCellCalibration
from deap_driver.protocol import VoltageCommand

#: the fake board's threads share this process: no full collection may stop them (conftest)
pytestmark = pytest.mark.usefixtures('frozen_heap')

TIMEOUT_S = 10.0
SRC = str(Path(deap_driver.__file__).resolve().parents[1])


def run_cli(*args, **kwargs):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [SRC] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    return subprocess.Popen([sys.executable, '-m', 'deap_driver.fake_board', *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def test_cli_help():
    proc = run_cli('--help')
    out, _ = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 0
    for option in ('--rate-hz', '--link-dir', '--garbage-every', '--truncated-every',
                   '--out-of-order-every', '--unplug-after'):
        assert option in out


def test_cli_serves_the_backends_and_exits_on_sigterm(tmp_path):
    proc = run_cli('--link-dir', str(tmp_path), '--rate-hz', '500', '--force-n', '1.0')
    try:
        first = proc.stdout.readline()
        second = proc.stdout.readline()
        assert first.startswith(f'load_cell: {tmp_path}/load_cell (/dev/pts/')
        assert second.startswith(f'hv_amplifier: {tmp_path}/hv_amplifier (/dev/pts/')
        lc = SerialLoadCell(SerialLoadCellSettings(port=str(tmp_path / 'load_cell')))
        amp = SerialAmplifier(SerialAmplifierSettings(port=str(tmp_path / 'hv_amplifier')))
        try:
            assert lc.wait_until(lambda: lc.stats()['samples'] >= 50, TIMEOUT_S)
            c2 = 3.0e-3 / 22.24
            forces = [s.signal_v / c2 for s in lc.read_available()]
            assert all(abs(f - 1.0) < 1e-3 for f in forces)
            assert amp.wait_until(lambda: amp.read_monitor() is not None, TIMEOUT_S)
        finally:
            lc.close()
            amp.close()
        proc.terminate()
        out, _ = proc.communicate(timeout=TIMEOUT_S)
        assert proc.returncode == 0 and 'load-cell lines' in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_counts_for_force_by_hand():
    cal = LoadCellCalibration()
    # 1 N -> 3 mV / 22.24 = 0.1348921 mV; x 128 / (2.5 V / 2^23) = 57935.9 counts
    assert cal.counts_for_force(1.0) == 57936
    assert cal.counts_for_force(0.0) == 0
    assert cal.counts_for_force(1e9) == 2 ** 23 - 1        # saturates like the ADC
    assert cal.counts_for_force(-1e9) == -2 ** 23


def test_unknown_fault_kind(tmp_path):
    fake = FakeLoadCell(str(tmp_path / 'lc'))
    try:
        with pytest.raises(ValueError, match='unknown fault kind'):
            fake.inject('smoke')
        with pytest.raises(ValueError, match='unknown fault kind'):
            fake.fault_bytes('smoke', 0, 0)
        with pytest.raises(ValueError, match='rate_hz'):
            fake.start_streaming(0.0, lambda t: 0.0)
    finally:
        fake.close()


def test_replug_repoints_the_symlink_and_close_removes_it(tmp_path):
    with FakeBoard(link_dir=str(tmp_path)) as board:
        port = board.load_cell.port
        before = port.path
        assert os.path.realpath(port.link_path) == before
        port.replug()
        assert os.path.realpath(port.link_path) == port.path
        assert port.plugged and port.path  # a fresh pty (the number may be reused)
    assert not os.path.lexists(tmp_path / 'load_cell')


def test_board_logs_commands_in_order(tmp_path):
    with FakeBoard(link_dir=str(tmp_path)) as board:
        amp = SerialAmplifier(SerialAmplifierSettings(port=board.amplifier.port.host_path))
        try:
            amp.write(0.25)
            assert board.amplifier.wait_for(lambda: len(board.amplifier.log) >= 3, TIMEOUT_S)
            assert board.amplifier.commands()[2] == VoltageCommand(250)
        finally:
            amp.close()
