"""The loader and the ``analyze`` command on generated bags."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from deap_analysis import analyze_run, comparison_table_markdown, load_run
from deap_analysis.cli import load_model, main
from deap_analysis.synthetic import write_ramp_run, write_staircase_run
from deap_bag import BagWriter, bench_typestore

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
STEPS = ((1.0, 3.5), (3.0, 3.0))  # from 4 N: down to 3.5 N at 1 s, to 3 N at 3 s


def overshoot(zeta: float) -> float:
    return 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp('runs')
    pid = write_staircase_run(d / 'pid_run', duration_s=5.0, steps=STEPS, zeta=0.25, wn_rad_s=15.0,
                              controller_type='pid')
    nl = write_staircase_run(d / 'nl_run', duration_s=5.0, steps=STEPS, zeta=0.7, wn_rad_s=15.0,
                             controller_type='nonlinear', include_actuator=False)
    ramp = write_ramp_run(d / 'ramp_run', duration_s=4.0, rate_hz=200.0)
    return d, pid, nl, ramp


def test_loader_gives_aligned_arrays_per_topic(bags):
    _, pid, _, _ = bags
    run = load_run(pid)
    assert run.complete and run.controller_type == 'pid' and run.label == 'pid (pid_run)'
    n = 5000
    assert len(run.force) == len(run.setpoint) == len(run.command) == len(run.hv_voltage) == n
    assert len(run.controller) == len(run.actuator) == n
    assert run.setpoint.t_s[0] == 0.0 and run.force.t_s[0] == pytest.approx(10e-6)
    assert np.allclose(run.force.t_s, np.arange(n) / 1000 + 10e-6)
    assert np.allclose(run.force['stamp_s'], np.arange(n) / 1000)  # header stamps, same time base
    assert np.array_equal(run.force['force_n'], run.force['wrench.force.y'])
    assert list(np.unique(run.setpoint['setpoint_n'])) == [3.0, 3.5, 4.0]
    assert np.array_equal(run.controller['measured_force_n'], run.force['force_n'])
    assert set(run.controller['controller_type']) == {'pid'}
    assert run.actuator['breakdown'].dtype == bool and not run.actuator['breakdown'].any()
    assert run.config == {'controller': {'type': 'pid'}, 'source': 'synthetic'}
    assert run.duration_s == pytest.approx(4.999 + 50e-6)
    with pytest.raises(KeyError, match='no column'):
        run.force['nope']
    with pytest.raises(ValueError, match='unknown roles'):
        load_run(pid, topics={'load': '/x'})


def test_analyze_run_finds_the_steps_and_their_overshoot(bags):
    _, pid, nl, _ = bags
    a, b = analyze_run(load_run(pid)), analyze_run(load_run(nl))
    assert [(s.from_n, s.to_n) for s in a.steps] == [(4.0, 3.5), (3.5, 3.0)]
    # ζ = 0.25 overshoots by 44.4 %, ζ = 0.7 by 4.6 %; the first step has 2 s to settle
    assert a.steps[0].overshoot_pct == pytest.approx(overshoot(0.25), abs=0.05)
    assert b.steps[0].overshoot_pct == pytest.approx(overshoot(0.7), abs=0.05)
    # a spectral peak's frequency, within 1 % of the ring's ω_d
    assert a.steps[0].oscillation_frequency_hz == pytest.approx(15 * math.sqrt(1 - 0.25 ** 2) / (2 * math.pi),
                                                               rel=1e-2)
    table = comparison_table_markdown(a, b)
    assert table.count('\n| 0 |') == 2 and 'pid (pid_run)' in table and 'nonlinear (nl_run)' in table


def test_cli_writes_table_figures_and_json(bags, tmp_path, capsys):
    _, pid, nl, _ = bags
    out = tmp_path / 'fig'
    assert main([str(pid), '--compare', str(nl), '--out', str(out), '--json', str(tmp_path / 'm.json')]) == 0
    printed = capsys.readouterr().out
    assert '| step | t [s] | set point [N] | run |' in printed
    assert f'| {overshoot(0.25):.3g} |' in printed  # overshoot column of the PID's first step
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['comparison.png', 'nl_run_force_vs_voltage.png', 'nl_run_time.png',
                    'pid_run_force_vs_voltage.png', 'pid_run_time.png']
    for p in out.glob('*.png'):
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    doc = json.loads((tmp_path / 'm.json').read_text())
    runs = {r['controller_type']: r for r in doc['runs']}
    assert runs['pid']['steps'][0]['overshoot_pct'] == pytest.approx(overshoot(0.25), abs=0.05)
    assert runs['nonlinear']['summary']['steps'] == 2
    assert runs['pid']['band_basis'] == 'step' and runs['pid']['settling_band'] == 0.01


def test_cli_open_loop_with_a_model(bags, tmp_path, capsys):
    _, _, _, ramp = bags
    rc = main([str(ramp), '--out', str(tmp_path), '--json', str(tmp_path / 'ol.json'),
               '--model', 'deap_analysis.synthetic:toy_force_model'])
    assert rc == 0
    assert 'RMS error [mN] (paper: 10.5)' in capsys.readouterr().out
    ol = json.loads((tmp_path / 'ol.json').read_text())['runs'][0]['open_loop']
    assert ol['max_abs_error_n'] < 1e-3 and ol['samples'] == 799  # the first force sample has no voltage yet
    assert (tmp_path / 'ramp_run_force_vs_voltage.png').stat().st_size > 10_000


def test_cli_band_basis_changes_settling(bags, tmp_path, capsys):
    _, pid, _, _ = bags
    main([str(pid), '--no-plots', '--json', str(tmp_path / 's.json')])
    main([str(pid), '--no-plots', '--band-basis', 'setpoint', '--json', str(tmp_path / 'p.json')])
    capsys.readouterr()
    by_step = json.loads((tmp_path / 's.json').read_text())['runs'][0]['steps'][0]
    by_sp = json.loads((tmp_path / 'p.json').read_text())['runs'][0]['steps'][0]
    assert by_step['band_n'] == pytest.approx(0.005) and by_sp['band_n'] == pytest.approx(0.035)
    assert by_sp['settling_time_s'] < by_step['settling_time_s']
    assert not list(tmp_path.glob('*.png'))  # --no-plots


def test_cli_reads_an_unfinished_bag(tmp_path, capsys):
    store = bench_typestore()
    w = BagWriter(tmp_path / 'live', fsync=False)
    data = store.serialize_cdr(store.types['std_msgs/msg/Float64'](data=2.0), 'std_msgs/msg/Float64')
    for i in range(500):
        w.write('/force_setpoint', data, 10**18 + i * 10**6, msgtype='std_msgs/msg/Float64')
    w.flush()  # as if killed now: no summary, no footer yet
    try:
        assert main([str(tmp_path / 'live'), '--no-plots']) == 0
        captured = capsys.readouterr()
        assert 'unfinished' in captured.err and 'no set-point steps found' in captured.out
    finally:
        w.close()


def test_cli_error_paths(tmp_path, capsys):
    assert main([str(tmp_path / 'missing')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    (tmp_path / 'plain').mkdir()
    assert main([str(tmp_path / 'plain')]) == 1
    assert 'not a rosbag2 MCAP bag' in capsys.readouterr().err
    with BagWriter(tmp_path / 'other', fsync=False) as w:
        w.write('/chatter', b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00', 1, msgtype='std_msgs/msg/String')
    assert main([str(tmp_path / 'other')]) == 1
    assert 'none of the bench topics' in capsys.readouterr().err
    assert main([str(tmp_path / 'other'), '--band', '2']) == 2
    assert main([str(tmp_path / 'other'), '--model', 'nocolon']) == 2
    assert 'MODULE:CALLABLE' in capsys.readouterr().err
    with pytest.raises(ValueError, match='cannot import'):
        load_model('no_such_module_xyz:f')
    with pytest.raises(ValueError, match='no attribute'):
        load_model('math:no_such_function')
    with pytest.raises(ValueError, match='not callable'):
        load_model('math:pi')
    assert load_model('math:sqrt')(4.0) == 2.0
    with pytest.raises(SystemExit):
        main([])
