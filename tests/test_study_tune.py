"""``tune`` on a bag: ``ros2run deap_bench tune`` identifies the film of a simulated open-loop ramp,
searches the nonlinear law's gains over a small cloud on a LocalCluster and prints them as
``ros2 param set`` lines and a params file, with the predicted metrics; bad input is one line and
exit 1, with nothing written.

One test runs the command as a user types it, in a process of its own (a tiny search: 1 grid
point, 1 round of 6 neighbours, 3 draws, a 1.2 s profile, one worker); the bad-input tests call
the entry point in the test's process, output captured (they end before any cluster starts).
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import traceback
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from deap_analysis.synthetic import simulated_voltage_ramp, write_voltage_ramp_run
from deap_bag import BagReader, BagWriter, bench_typestore
from deap_model import DEFAULT_PARAMETERS, load_parameters_yaml
from deap_study.targets import case_cost, parse_targets, quantile
from deap_study.tune import param_value

TARGETS = 'overshoot<=1%,settling<=0.5s'
TINY = ['--draws', '3', '--points', '1', '--rounds', '1', '--levels', '4.3,4.0', '--dwell', '0.6',
        '--lead-in', '0.6', '--workers', '1']


@pytest.fixture(scope='module')
def ramp_bag(tmp_path_factory) -> Path:
    """An open-loop ramp of the default plant, V_sig 0 -> 8 V over 12 s, to breakdown (~3 s to make)."""
    ramp = simulated_voltage_ramp(DEFAULT_PARAMETERS, duration_s=12.0)
    return write_voltage_ramp_run(tmp_path_factory.mktemp('ramp') / 'open_loop', ramp)


def test_tune_prints_the_gains_their_spread_and_writes_what_it_printed(ramp_bag, tmp_path):
    out = tmp_path / 'tuned'
    cmd = [shutil.which('ros2run') or 'ros2run', 'deap_bench', 'tune', str(ramp_bag), '--law', 'nonlinear',
           '--target', TARGETS, *TINY, '-o', str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert 'Traceback' not in p.stderr + p.stdout, p.stderr
    assert p.returncode == 0, p.stderr
    text = p.stdout
    assert 'C10 =' in text and 'creep fraction' in text          # identify's summary
    summary = json.loads((out / 'tune.json').read_text())
    assert summary['law'] == 'nonlinear' and summary['draws'] == 3 and summary['candidates'] == 7
    gains = summary['gains']
    for name in ('kp', 'ti_s', 'td_s', 'derivative_filter_s'):
        assert f'ros2 param set /force_controller nonlinear.{name} {param_value(gains[name])}\n' in text
    assert ('MET at p90' in text) == summary['met'] and ('NOT MET' in text) == (not summary['met'])
    # the params file printed is the one written, and the controller reads its film file
    snippet = (out / 'force_controller.yaml').read_text()
    assert snippet in text
    params = yaml.safe_load(snippet)['force_controller']['ros__parameters']
    assert params['nonlinear'] == gains and params['controller_type'] == 'nonlinear'
    film = load_parameters_yaml(params['film_params_file'])
    assert params['amplifier_offset_c11_v'] == pytest.approx(film.amplifier_offset_c11_v, rel=1e-5)
    assert film.amplifier_offset_c11_v == pytest.approx(DEFAULT_PARAMETERS.amplifier_offset_c11_v, rel=0.05)
    # two rounds of the sweep: the defaults, then their 6 neighbours, each over the same 3 draws
    round0 = pq.read_table(out / 'round-0' / 'results.parquet').to_pylist()
    round1 = pq.read_table(out / 'round-1' / 'results.parquet').to_pylist()
    assert len(round0) == 3 and len(round1) == 18
    assert {r['draw'] for r in round1} == {0, 1, 2}
    # the predicted spread printed is that of the chosen gains' rows
    own = [r for r in round0 + round1 if r['law'] == summary['label']]
    assert len(own) == 3
    spec = yaml.safe_load((out / f'round-{summary["label"].split("-")[0][1:]}' / 'spec.yaml').read_text())
    (law,) = [law for law in spec['laws'] if law['label'] == summary['label']]
    assert {g: law['params'][f'nonlinear.{g}'] for g in gains} == gains
    values = sorted(r['settling_time_s_max'] for r in own)
    assert summary['predicted']['settling_time_s_max']['median'] == pytest.approx(values[1])
    costs = [case_cost(r, parse_targets(TARGETS)) for r in own]
    assert summary['met'] == (quantile(costs, 0.9) <= 1.0)
    assert 'median' in text and 'p90' in text and 'settling_time_s_max [s]' in text


# --------------------------------------------------------------------------- bad input
@pytest.fixture
def no_cluster(monkeypatch):
    """Bad input ends before any cluster starts: connecting fails the test."""
    from deap_study import runner

    def refuse(*args, **kwargs):
        raise AssertionError('tune connected to a cluster on bad input')
    monkeypatch.setattr(runner, 'connected', refuse)


def run_tune(*argv: str) -> tuple[int, str, str]:
    """The entry point in this process; an exception that escapes it is printed as a user would see it."""
    from deap_study.tune import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except Exception:
            traceback.print_exc()
            code = 1
    return code, out.getvalue(), err.getvalue()


def one_error(code: int, out: str, err: str) -> str:
    assert 'Traceback' not in out + err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 1 and len(lines) == 1, err
    assert lines[0].startswith('tune: error: ')
    return lines[0]


def _damaged_bag(path: Path) -> Path:
    """A bag of one chunk with a byte flipped inside it: nothing readable."""
    store = bench_typestore()
    f64 = store.types['std_msgs/msg/Float64']
    with BagWriter(path, fsync=False) as w:
        for i in range(10):
            w.write('/hv_amplifier/voltage', store.serialize_cdr(f64(data=1.0), 'std_msgs/msg/Float64'),
                    10**18 + i * 10**6, msgtype='std_msgs/msg/Float64')
    with BagReader(path) as r:
        seg = r.scans[0].segments[0]
    mcap = path / f'{path.name}_0.mcap'
    data = bytearray(mcap.read_bytes())
    data[seg.data_start + seg.data_size // 2] ^= 0x40
    mcap.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize(('args', 'says'), [
    (['--law', 'nope'], "no control law 'nope'"),
    (['--law', 'nonlinear', '--target', 'overshoot<1%'], '--target: target'),
    (['--law', 'nonlinear', '--target', 'rise<=0.1s'], "unknown name 'rise'"),
    (['--law', 'nonlinear', '--draws', '0'], '--draws must be >= 1'),
    (['--law', 'nonlinear', '--levels', '4.3,x'], '--levels'),
    (['--law', 'nonlinear', '--scheduler', 'no-port'], '--scheduler no-port: not a scheduler address'),
])
def test_bad_options_are_one_line_before_the_bag_is_read(ramp_bag, tmp_path, no_cluster, args, says):
    out = tmp_path / 'out'
    argv = [str(ramp_bag), '--target', TARGETS, *args, '-o', str(out)]
    if '--target' in args:
        argv = [str(ramp_bag), *args, '-o', str(out)]
    line = one_error(*run_tune(*argv))
    assert says in line
    assert not out.exists()


def test_a_law_without_the_pid_gains_is_refused(ramp_bag, tmp_path, monkeypatch, no_cluster):
    from deap_control import settings
    from deap_control.laws import LawRegistry, PidController

    class Gainless(PidController):
        controller_type = 'gainless'

        @classmethod
        def param_specs(cls):
            return ()

    monkeypatch.setattr(settings, 'LAWS', LawRegistry.of({'pid': PidController, 'gainless': Gainless}))
    line = one_error(*run_tune(str(ramp_bag), '--law', 'gainless', '--target', TARGETS, '-o', str(tmp_path / 'o')))
    assert "law 'gainless' has no PID gains to tune" in line
    assert not (tmp_path / 'o').exists()


def test_a_missing_damaged_or_wrong_bag_is_one_line_and_nothing_is_written(tmp_path, no_cluster):
    out = tmp_path / 'out'
    line = one_error(*run_tune(str(tmp_path / 'missing'), '--law', 'nonlinear', '--target', TARGETS, '-o', str(out)))
    assert 'does not exist' in line
    line = one_error(*run_tune(str(_damaged_bag(tmp_path / 'damaged')), '--law', 'nonlinear', '--target', TARGETS,
                               '-o', str(out)))
    assert 'no /load_cell/wrench' in line and 'the bag was damaged' in line and 'fails its CRC check' in line
    flat = simulated_voltage_ramp(DEFAULT_PARAMETERS, v_sig_to_v=0.0, duration_s=3.0)   # V_sig held at 0
    not_a_ramp = write_voltage_ramp_run(tmp_path / 'flat', flat)
    line = one_error(*run_tune(str(not_a_ramp), '--law', 'nonlinear', '--target', TARGETS, '-o', str(out)))
    assert 'the high voltage never rises' in line
    assert not out.exists()
