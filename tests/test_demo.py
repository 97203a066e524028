"""The one-command demo: its report's definitions (pure) and the demo end to end.

The end-to-end test runs ``ros2 run deap_bench demo --quick`` as a process on
the test's domain and checks the report it writes, and that none of the
processes it started outlives it -- also when it is interrupted.
"""

import json
import math
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from deap_analysis import StepMetrics, open_loop_error
from deap_analysis.paper_comparison import (
    comparison_rows,
    consistency,
    lowest_setpoint_n,
    reached_without_oscillation,
    rows_markdown,
)


def step(to_n: float, overshoot_pct: float, settling_time_s: float, index: int = 0,
         oscillation_n: float = 0.0) -> StepMetrics:
    return StepMetrics(index=index, t_start_s=float(index), from_n=to_n + 0.3, to_n=to_n, rise_time_s=0.05,
                       overshoot_pct=overshoot_pct, settling_time_s=settling_time_s, steady_state_error_n=0.0,
                       iae_n_s=0.01, oscillation_amplitude_n=oscillation_n,
                       oscillation_frequency_hz=math.nan if oscillation_n == 0.0 else 1.5,
                       peak_n=to_n, band_n=0.003)


# ---------------------------------------------------------------- definitions (pure)
def test_reached_without_oscillation():
    assert reached_without_oscillation(step(4.0, 0.0, 0.2))
    assert reached_without_oscillation(step(4.0, 40.0, 0.2))  # overshoot alone is not an oscillation
    assert not reached_without_oscillation(step(4.0, 1.0, 0.2, oscillation_n=0.06))  # decays, but oscillated
    assert not reached_without_oscillation(step(4.0, 0.5, math.nan))  # never settled: oscillates on


def test_lowest_setpoint_walks_down_until_the_first_failure():
    steps = [step(4.0, 0.1, 0.2, 0), step(3.7, 8.0, 0.2, 1), step(3.4, 12.0, 0.3, 2, oscillation_n=0.05),
             step(3.1, 0.2, 0.2, 3), step(2.8, 30.0, math.nan, 4)]
    assert lowest_setpoint_n(steps) == 3.7  # 3.4 oscillates; 3.1 does not count after a failure
    assert lowest_setpoint_n(steps, require_no_oscillation=False) == 3.1  # merely settled; 2.8 never settles
    assert lowest_setpoint_n(list(reversed(steps))) == 3.7  # ordered by set point, not by list order
    assert lowest_setpoint_n([step(4.0, 2.0, 0.2, oscillation_n=0.01)]) is None
    assert lowest_setpoint_n([]) is None


def test_consistency():
    c = consistency([step(4.0, 0.1, 0.20), step(3.7, 0.6, 0.25), step(3.4, 0.3, math.nan)])
    assert (c.steps, c.settled_steps) == (3, 2)
    assert c.max_overshoot_pct == 0.6
    assert (c.settling_min_s, c.settling_max_s) == (0.20, 0.25)
    assert c.settling_spread_s == pytest.approx(0.05)
    empty = consistency([])
    assert empty.steps == 0 and math.isnan(empty.max_overshoot_pct)
    assert empty.to_dict()['settling_spread_s'] is None


def test_comparison_rows_put_the_paper_beside_ours():
    # a model 30 mN off everywhere except one sample 40 mN off at 7 kV (F = 2.7 N there)
    v = [1000.0, 4000.0, 7000.0]
    f = [4.0, 3.5, 2.7]
    model = {1000.0: 3.97, 4000.0: 3.47, 7000.0: 2.66}
    err = open_loop_error(v, f, lambda x: model[float(x)])
    rows = comparison_rows(ogden_max_error=0.0115, open_loop=err, breakdown_v=7480.0,
                           pid_steps=[step(4.0, 0.1, 0.2), step(3.7, 11.0, 0.3, oscillation_n=0.02)],
                           nonlinear_steps=[step(4.0, 0.1, 0.2), step(3.7, 0.2, 0.21)])
    table = {r.quantity.split(' (')[0]: r for r in rows}
    ogden = table['Ogden fit']
    assert (ogden.paper, ogden.ours, ogden.difference) == ('3.7 %', '1.15 %', '-2.55 pp')
    max_abs = table['Open loop: max absolute force error']
    assert (max_abs.ours, max_abs.difference) == ('40.0 mN', '+13.3 mN (+50%)')
    rel = table['Open loop: that error relative to the force']
    assert rel.ours == f'{0.04 / 2.7 * 100:.2f} %'
    rms = table['Open loop: "mean square error"']
    assert rms.ours == f'{math.sqrt((0.03**2 + 0.03**2 + 0.04**2) / 3) * 1e3:.1f} mN'
    assert table['Open loop: breakdown voltage'].ours == '7.48 kV'
    pid = table['PID: lowest set point reached without oscillation']
    assert (pid.paper, pid.ours, pid.difference) == ('≈ 3100 mN', '4000 mN', '+900 mN (+29%)')
    assert table['PID: lowest set point it settles at'].ours == '3700 mN'
    nl = table['Nonlinear: max overshoot; settling time range over the steps']
    assert nl.ours == '0.20 %; 0.200–0.210 s (spread 0.010 s)'
    text = rows_markdown(rows)
    assert text.splitlines()[0] == '| quantity | paper | ours | difference (ours − paper) |'
    assert len(text.splitlines()) == 2 + len(rows)
    assert comparison_rows() == []


def test_no_clean_pid_step_is_said_so():
    rows = comparison_rows(pid_steps=[step(4.0, 5.0, 0.2, oscillation_n=0.03)])
    assert rows[0].ours == 'none of the steps' and rows[0].difference == '—'


def test_stretch_fit_recovers_the_material():
    from deap_analysis.stretch_fit import figure_stretch_fit, run_stretch_fit
    from deap_model import DEFAULT_PARAMETERS, ogden_model
    result = run_stretch_fit()
    # the fit reproduces the simulated material's relaxed curve within the noise
    truth = ogden_model(DEFAULT_PARAMETERS).nominal_stress_pa(result.stretch)
    fitted = result.fitted_stress_pa(result.stretch)
    big = truth > 0.05 * truth.max()
    assert float(abs(fitted[big] - truth[big]).max() / truth[big].max()) < 0.01
    assert 0.0 < result.max_relative_error < 0.037
    assert len(result.stretch) >= 20
    assert len(figure_stretch_fit(result).axes) == 2


# ---------------------------------------------------------------- the report, from synthetic bags
def test_report_from_synthetic_runs(tmp_path):
    from deap_analysis.synthetic import write_ramp_run, write_staircase_run
    from deap_bench.report_writer import ReportInputs, RunRecord, write_report
    from deap_model import static_force_n
    steps = ((1.0, 4.0), (2.0, 3.7), (3.0, 3.4))
    # "pid": second order, zeta 0.3: overshoot exp(-0.3 pi / sqrt(1 - 0.09)) = 37.2 % on every step
    pid = write_staircase_run(tmp_path / 'pid', duration_s=4.0, rate_hz=500.0, initial_n=4.3, steps=steps,
                              kind='second_order', zeta=0.3, wn_rad_s=2 * math.pi * 5.0)
    # "nonlinear": first order, tau 50 ms: no overshoot, 1 % settling after tau ln(100) = 0.230 s
    nonlinear = write_staircase_run(tmp_path / 'nonlinear', duration_s=4.0, rate_hz=500.0, initial_n=4.3,
                                    steps=steps, kind='first_order', tau_s=0.05, controller_type='nonlinear')
    ramp = write_ramp_run(tmp_path / 'open_loop', duration_s=10.0, rate_hz=100.0, v_max_v=7000.0)
    out = tmp_path / 'report'
    report = write_report(out, ReportInputs(
        open_loop=RunRecord('open_loop', ramp, note='breakdown at 7 kV'), pid=RunRecord('pid', pid),
        nonlinear=RunRecord('nonlinear', nonlinear), meta={'what': 'synthetic'}, phases=[('x', 1.5)]))
    rows = {r.quantity.split(' (')[0]: r for r in report.rows}

    assert rows['PID: lowest set point reached without oscillation'].ours == 'none of the steps'
    assert rows['PID: lowest set point it settles at'].ours == '3400 mN'  # it does settle, late
    pid_overshoot = float(rows['PID: max overshoot; settling time range over the steps'].ours.split(' %')[0])
    assert pid_overshoot == pytest.approx(100 * math.exp(-0.3 * math.pi / math.sqrt(1 - 0.09)), abs=0.3)
    nl = report.metrics['nonlinear']
    assert [s['overshoot_pct'] for s in nl['steps']] == [0.0, 0.0, 0.0]
    assert all(s['settling_time_s'] == pytest.approx(0.05 * math.log(100), abs=0.003) for s in nl['steps'])
    assert nl['consistency']['settling_spread_s'] < 0.003

    # the toy ramp (F = 4.5 N - 3 N (V / 7.5 kV)^2) against deap_sim's static model, by hand
    v = np.arange(1000) / 100.0 * 700.0
    toy = 4.5 - 3.0 * (v / 7500.0) ** 2
    err = toy - np.array([static_force_n(float(x)) for x in v])
    ol = report.metrics['open_loop']
    assert ol['max_abs_error_n'] == pytest.approx(float(np.max(np.abs(err))), rel=1e-3)
    assert ol['rmse_n'] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-3)
    assert ol['breakdown_v'] == pytest.approx(v[-1], abs=1.0)
    assert rows['Open loop: breakdown voltage'].ours == f'{v[-1] / 1000:.2f} kV'

    readme = report.path.read_text()
    assert report.path == out / 'README.md'
    assert '- what: synthetic' in readme and 'x 1.5 s' in readme and 'Ended: breakdown at 7 kV.' in readme
    assert readme.count('| step | t [s] | set point [N] |') == 3  # PID, nonlinear, both
    assert {p.name for p in report.figures} == {'open_loop_time.png', 'open_loop_force_vs_voltage.png',
                                                'pid.png', 'nonlinear.png', 'pid_vs_nonlinear.png', 'pid_poles.png'}
    assert all(p.stat().st_size > 10_000 for p in report.figures)
    assert json.loads((out / 'metrics.json').read_text())['table'][0]['paper'] == '26.7 mN'


def test_report_puts_the_laws_side_by_side_offline_and_on_the_graph(tmp_path):
    from deap_analysis.synthetic import write_staircase_run
    from deap_bench.report_writer import ReportInputs, RunRecord, write_report
    from deap_sim.closed_loop import Staircase
    steps = ((1.0, 4.0), (2.0, 3.7))
    runs = {name: RunRecord(name, write_staircase_run(tmp_path / name, duration_s=3.0, rate_hz=500.0,
                                                      initial_n=4.3, steps=steps, kind='first_order',
                                                      tau_s=tau, controller_type=name))
            for name, tau in (('pid', 0.1), ('nonlinear', 0.05), ('feedforward', 0.02))}
    report = write_report(tmp_path / 'report', ReportInputs(
        pid=runs['pid'], nonlinear=runs['nonlinear'], laws={'feedforward': runs['feedforward']},
        offline_staircase=Staircase((4.3, 4.0, 3.7), 1.0, 1.0), offline_hold_s=1.0))
    rows = report.metrics['laws']
    assert [(r['law'], r['source']) for r in rows] == [
        (law, where) for law in ('pid', 'nonlinear', 'feedforward') for where in ('offline', 'graph')]
    graph = {r['law']: r for r in rows if r['source'] == 'graph'}
    # first order: 1 % settling after tau ln(100), the same on every level
    for law, tau in (('pid', 0.1), ('nonlinear', 0.05), ('feedforward', 0.02)):
        assert graph[law]['mean_settling_s'] == pytest.approx(tau * math.log(100), abs=0.004), law
        assert graph[law]['levels'] == 2 and graph[law]['max_overshoot_pct'] == pytest.approx(0.0, abs=0.01)
    offline = [r for r in rows if r['source'] == 'offline']
    assert all(r['levels'] == 2 and r['hold_i_term_drift_mv'] is not None for r in offline)
    readme = report.path.read_text()
    assert '### The control laws side by side, offline and on the graph' in readme
    assert readme.count('| feedforward | ') == 2 and '### feedforward' in readme
    assert 'feedforward.png' in {p.name for p in report.figures}
    assert '- feedforward: `' in readme  # listed with the runs


def test_report_judges_the_pid_row_on_its_levels_held_offline(tmp_path, monkeypatch):
    import dataclasses

    from deap_analysis.synthetic import write_staircase_run
    from deap_bench import report_writer
    from deap_bench.report_writer import ReportInputs, RunRecord, write_report
    calls = []

    def held(params, levels_n, *, hold_s, delay_samples=0):
        calls.append((tuple(levels_n), hold_s, delay_samples))
        grows = {3.4: 0.53} if delay_samples == 0 else {}
        return [dataclasses.replace(step(f, 1.0, 0.2), hold_s=hold_s - 0.6, ring_frequency_hz=39.6,
                                    ring_growth_per_s=grows.get(f, -0.02), ring_growth_stderr_per_s=0.01,
                                    ring_verdict='growing' if f in grows else 'steady',
                                    ring_envelope_variation=0.5) for f in levels_n[1:]]
    monkeypatch.setattr(report_writer, 'pid_hold_steps', held)
    steps = ((1.0, 4.0), (2.0, 3.7), (3.0, 3.4))
    pid = write_staircase_run(tmp_path / 'pid', duration_s=4.0, rate_hz=500.0, initial_n=4.3, steps=steps,
                              kind='first_order', tau_s=0.05)
    report = write_report(tmp_path / 'r', ReportInputs(pid=RunRecord('pid', pid), pid_hold_s=25.0))
    assert calls == [((4.3, 4.0, 3.7, 3.4), 25.0, 0), ((4.3, 4.0, 3.7, 3.4), 25.0, 1)]  # the levels recorded
    # with its profile known, every level of it is held, also those a run cut short did not reach
    from deap_bench.profiles import profile_from_mapping
    profile = profile_from_mapping({'name': 's', 'type': 'staircase', 'levels_n': [4.3, 4.0, 3.7, 3.4, 3.1],
                                    'dwell_s': 1.0})
    calls.clear()
    write_report(tmp_path / 'r2', ReportInputs(pid=RunRecord('pid', pid, profile=profile), pid_hold_s=25.0))
    assert calls[0] == ((4.3, 4.0, 3.7, 3.4, 3.1), 25.0, 0)
    rows = {r.quantity.split(' (')[0]: r for r in report.rows}
    held_row = rows['PID: lowest set point without oscillation']
    assert held_row.ours.startswith('3700 mN') and '3.40 N: growing (σ +0.53/s)' in held_row.ours
    assert 'held 25 s in the offline closed loop' in held_row.quantity
    assert rows['PID: lowest set point reached without oscillation'].ours == '3400 mN'  # 1 s steps: no growth seen
    readme = report.path.read_text()
    assert 'The standard PID held at each level: does its ring grow?' in readme
    assert '| 3.40 | 24.4 | 39.6 | +0.530 ± 0.010 |' in readme
    assert report.metrics['pid_hold']['delay_samples'] == 0
    assert [s['stability'] for s in report.metrics['pid_hold']['steps']] == ['stable', 'stable', 'growing']


def test_report_says_what_is_missing(tmp_path):
    from deap_bench.report_writer import ReportInputs, RunRecord, write_report
    report = write_report(tmp_path / 'r', ReportInputs(pid=RunRecord('pid', tmp_path / 'no_such_bag')))
    readme = report.path.read_text()
    assert '**Problems:**' in readme and 'pid: cannot read' in readme
    assert report.rows == [] and '(nothing measured)' in readme


def test_breakdown_cuts_the_run():
    from deap_analysis import RunData, Signal
    from deap_bench.report_writer import breakdown_time_s, truncated
    t = np.arange(10) * 0.1
    empty = Signal.empty()
    run = RunData(path=Path('x'), start_ns=0, complete=True, config=None, config_updates=[],
                  setpoint=Signal(t, {'setpoint_n': np.full(10, 4.0)}), force=Signal(t, {'force_n': np.ones(10)}),
                  command=empty, hv_voltage=empty, controller=empty,
                  actuator=Signal(t, {'breakdown': np.array([False] * 6 + [True] * 4),
                                      'force_n': np.ones(10)}))
    assert breakdown_time_s(run) == pytest.approx(0.6)
    cut = truncated(run, 0.6)
    assert len(cut.setpoint) == len(cut.force) == len(cut.actuator) == 6
    assert not cut.actuator['breakdown'].any()
    intact = truncated(run, 0.55)
    assert breakdown_time_s(intact) is None


def test_demo_refuses_bad_laws_before_starting_anything(capsys):
    from deap_bench.demo import main
    assert main(['--laws', 'pid,bogus']) == 2
    assert 'unknown law bogus; installed: pid, nonlinear' in capsys.readouterr().err
    assert main(['--laws', 'pid,pid']) == 2
    assert 'named twice' in capsys.readouterr().err
    assert main(['--laws', ' , ']) == 2
    assert main(['--thread-priority', '120']) == 2
    assert '--thread-priority: a SCHED_FIFO priority is 0-99 or auto' in capsys.readouterr().err


def test_the_offline_law_runs_play_the_demo_staircase():
    from deap_bench.demo_args import profile_args
    from deap_bench.demo_report import offline_staircase
    stairs = offline_staircase(profile_args('staircase', 1.0)[0])
    assert stairs.levels_n == (4.3, 4.0, 3.7, 3.4, 3.1, 2.8)
    assert (stairs.dwell_s, stairs.lead_in_s) == (5.0, 5.0)
    quick = offline_staircase(profile_args('staircase', 0.25)[0])
    assert (quick.dwell_s, quick.lead_in_s) == (1.25, 1.25)
    assert offline_staircase(profile_args('voltage_ramp', 1.0)[0]) is None


# ---------------------------------------------------------------- end to end
def processes_on_domain(domain_id: int) -> list[int]:
    """PIDs of live processes (not this one) whose environment has ROS_DOMAIN_ID=domain_id."""
    needle = f'ROS_DOMAIN_ID={domain_id}\0'.encode()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle in (entry / 'environ').read_bytes():
                state = (entry / 'stat').read_text().rsplit(')', 1)[1].split()[0]
                if state != 'Z':
                    found.append(int(entry.name))
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return found


def test_demo_quick_writes_the_report_and_leaves_no_process(ros_graph, tmp_path):
    out, runs = tmp_path / 'report', tmp_path / 'runs'
    demo = ros_graph.launch('deap_bench', 'demo', '--quick', '--out', str(out), '--runs', str(runs))
    code = demo.wait(300.0)  # about 90 s on an idle 2-core machine; the cap leaves room for a busy one
    log = demo.output()
    assert code == 0, log
    assert processes_on_domain(ros_graph.domain_id) == []

    # one progress line per phase, with the elapsed time
    for phase in ('bench up', '(a) open-loop ramp: breakdown', '(b) standard PID staircase',
                  '(c) nonlinear staircase', '(e) feedforward staircase', '(e) creep_compensated staircase',
                  '(d) Ogden fit', 'report written'):
        assert re.search(r'\[demo +\d+\.\d s\] ' + re.escape(phase), log), phase

    readme = (out / 'README.md').read_text()
    assert '| quantity | paper | ours | difference (ours − paper) |' in readme
    for paper in ('3.7 %', '26.7 mN', '10.5 mN', '≈ 7.5 kV', '≈ 3100 mN', '"consistent step response" (no number)'):
        assert f'| {paper} |' in readme, paper
    assert '**Problems:**' not in readme
    # per-step tables of both controllers, and every figure it links exists and is a PNG
    assert readme.count('| step | t [s] | set point [N] |') >= 2
    links = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', readme)
    names = {Path(link).name for link in links}
    assert {'ogden_fit.png', 'open_loop_time.png', 'open_loop_force_vs_voltage.png', 'pid.png', 'nonlinear.png',
            'pid_vs_nonlinear.png'} <= names
    for link in links:
        png = (out / link).read_bytes()
        assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000, link

    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['open_loop']['breakdown_v'] == pytest.approx(7500.0, abs=300.0)
    assert metrics['ogden']['max_relative_error'] < 0.037
    laws = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
    for key in laws:  # 6 levels, 5 steps (fewer if the film broke down)
        run = metrics[key]
        n = len(run['steps'])
        seen = [(round(s['t_start_s'], 2), s['from_n'], s['to_n']) for s in run['steps']]
        assert n == 5 if run['breakdown_s'] is None else 1 <= n <= 5, (
            key, run['exit_code'], run['note'], run['retries'], seen)
    # the four laws side by side, offline and on the graph, in one table
    assert [(r['law'], r['source']) for r in metrics['laws']] == [
        (law, where) for law in laws for where in ('offline', 'graph')]
    assert '### The control laws side by side, offline and on the graph' in readme
    # each run has its own closed bag
    run_dir, = [p for p in runs.iterdir() if p.is_dir()]
    for name in ('open_loop', *laws):
        assert (run_dir / name / 'metadata.yaml').is_file(), name
    # the machine probe ran where SCHED_FIFO 99 is permitted, and every step says how much of its
    # largest loop gap the machine was paused (a number then, null otherwise)
    from deap_common.machine_probe import PROBE_PRIORITY
    from deap_common.scheduling import fifo_permitted
    probed = fifo_permitted(PROBE_PRIORITY)
    assert metrics['meta']['machine probe'].startswith('one probe per CPU' if probed else 'off'), metrics['meta']
    assert (run_dir / 'machine_probe.json').is_file() == probed
    for key in laws:
        for s in metrics[key]['steps']:
            assert 'machine_pause_s' in s and (s['machine_pause_s'] is not None) == probed, (key, s)
            if probed:
                assert 0.0 <= s['machine_pause_s'] <= s['max_loop_gap_s'] + 1e-6, (key, s)
    assert '| of it, machine paused [ms] |' in readme


def test_demo_interrupted_stops_every_process(ros_graph, tmp_path):
    # started with SIGINT ignored, as nohup, `demo &` in a script or a CI runner start it (the
    # demo inherits that disposition): its Ctrl-C must not depend on how it was started
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        demo = ros_graph.launch('deap_bench', 'demo', '--quick', '--skip-ogden', '--out', str(tmp_path / 'r'),
                                '--runs', str(tmp_path / 'runs'))
    finally:
        signal.signal(signal.SIGINT, previous)
    deadline = time.monotonic() + 60.0
    while 'bench up' not in demo.output():
        assert demo.alive() and time.monotonic() < deadline, demo.output()
        time.sleep(0.05)
    assert len(processes_on_domain(ros_graph.domain_id)) >= 2  # the demo and its bench (composed)
    demo.signal(signal.SIGINT)
    assert demo.wait(60.0) == 130, demo.output()
    assert 'interrupted: every process the demo started has been stopped' in demo.output()
    assert processes_on_domain(ros_graph.domain_id) == []
