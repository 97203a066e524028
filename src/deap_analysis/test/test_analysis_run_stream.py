"""The one-pass analysis (deap_analysis.run_stream) against the analysis of the loaded run,
the pinned step metrics of demo-like runs, and the buffers the pass keeps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pinned_runs import PINNED, step_metrics_of, write_runs

import deap_bag.reader
from deap_analysis import analyze_run, load_run
from deap_analysis.run_stream import analyze_bag
from deap_analysis.steps import detect_steps
from deap_analysis.stream_buffers import Envelope, OutOfOrder, SetpointChanges, Window
from deap_bag.reader import BagReader


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    return write_runs(tmp_path_factory.mktemp('pinned'))


def _same(a, b, where):
    assert a.keys() == b.keys(), where
    for key, va in a.items():
        vb = b[key]
        if isinstance(va, float) and isinstance(vb, float):
            tol = 1e-3 if key == 'overshoot_pct' else 1e-6 * max(1.0, abs(va))   # 0.001 pp; 1 ppm
            assert vb == pytest.approx(va, abs=tol), (where, key)
        else:
            assert va == vb, (where, key)


def test_the_step_metrics_of_the_demo_like_runs_are_the_pinned_ones(bags):
    """The paper's staircase with both shipped laws (measured and true force) and a staircase
    of 30 s holds: every field as pinned, the overshoot within 0.001 percentage points."""
    pinned = json.loads(PINNED.read_text(encoding='utf-8'))
    now = step_metrics_of(bags)
    assert now.keys() == pinned.keys()
    for run, steps in pinned.items():
        assert len(now[run]) == len(steps) >= 2, run
        for a, b in zip(steps, now[run]):
            _same(a, b, f'{run} step to {a["to_n"]} N')


def test_one_pass_gives_the_report_of_the_loaded_run(bags, monkeypatch):
    """Batches of 2,000 messages: each step measured as the pass goes, the last at its end."""
    monkeypatch.setattr(deap_bag.reader, 'BATCH_MESSAGES', 2_000)
    for name, bag in bags.items():
        run = load_run(bag)
        for force in ('measured', 'true') if len(run.actuator) else ('measured',):
            whole = analyze_run(run, force=force).to_dict()
            report, envelopes = analyze_bag(bag, force=force)
            assert report.to_dict() == whole, (name, force)
            assert envelopes.label == run.label
            if force == 'measured':
                assert envelopes.duration_s == run.duration_s


def test_the_figures_get_envelopes_that_keep_every_extreme(bags, monkeypatch):
    monkeypatch.setattr('deap_analysis.run_stream.PLOT_POINTS', 10_000)
    run = load_run(bags['staircase'])
    _report, envelopes = analyze_bag(bags['staircase'])
    assert 0 < len(envelopes.force) <= 10_000 + 2 * 200
    assert envelopes.force['force_n'].min() == run.force['force_n'].min()
    assert envelopes.force['force_n'].max() == run.force['force_n'].max()
    assert len(envelopes.setpoint['setpoint_n']) == 4   # the first level, two steps, the last sample


def test_the_set_point_kept_as_its_changes_gives_the_same_steps():
    rng = np.random.default_rng(3)
    t = np.arange(20_000) * 1e-3
    sp = np.repeat(rng.choice([3.0, 3.5, 4.0, 3.5004], size=40), 500)
    sp[[100, 7_000, 7_001]] = np.nan
    changes = SetpointChanges()
    for lo in range(0, len(t), 1_234):
        changes.add(t[lo:lo + 1_234], sp[lo:lo + 1_234])
    kept_t, kept = changes.arrays()
    assert len(kept) < 45 and changes.last_t_s == t[-1]
    for min_hold_s in (0.0, 0.6):
        assert detect_steps(kept_t, kept, min_step_n=1e-3, min_hold_s=min_hold_s, t_end_s=25.0) == \
            detect_steps(t, sp, min_step_n=1e-3, min_hold_s=min_hold_s, t_end_s=25.0)


def test_a_window_refuses_a_sample_from_before_what_it_let_go():
    w = Window()
    w.add(np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0]))
    w.add(np.array([3.0]), np.array([4.0]))
    w.drop_before(1.5)
    t, v = w.arrays()
    assert t.tolist() == [2.0, 3.0] and v.tolist() == [3.0, 4.0]
    with pytest.raises(OutOfOrder):
        w.add(np.array([1.4]), np.array([0.0]))


def test_an_envelope_has_the_least_and_largest_of_each_block_in_time_order():
    env = Envelope(count=12, points=4)   # blocks of 6
    t = np.arange(12.0)
    v = np.array([0, 5, -1, 2, 3, 1, 9, 8, math.nan, -4, 0, 1], dtype=float)
    env.add(t[:7], v[:7])
    env.add(t[7:], v[7:])
    t_out, cols = env.arrays()
    assert t_out.tolist() == [1.0, 2.0, 6.0, 9.0]
    assert cols['value'].tolist() == [5.0, -1.0, 9.0, -4.0]


def test_column_batches_read_a_bag_in_order_with_the_fields_asked_for(bags):
    with BagReader(bags['staircase']) as reader:
        whole = reader.read_columns(['/load_cell/wrench'])['/load_cell/wrench']
        batches = list(reader.column_batches(['/load_cell/wrench', '/force_setpoint'],
                                             {'/load_cell/wrench': ['wrench.force.y'], '/force_setpoint': []},
                                             batch_messages=50_000))
    assert len(batches) > 3
    wrench = [b['/load_cell/wrench'] for b in batches]
    times = np.concatenate([b.log_time_ns for b in wrench])
    assert np.array_equal(times, whole.log_time_ns)
    assert all(set(b.fields) == {'wrench.force.y'} for b in wrench)
    assert np.array_equal(np.concatenate([b.fields['wrench.force.y'] for b in wrench]),
                          whole.fields['wrench.force.y'])
    assert all(b['/force_setpoint'].fields == {} for b in batches)
