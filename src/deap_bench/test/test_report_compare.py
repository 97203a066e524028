"""Two demo reports side by side (deap_bench.report_compare), on reports written here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from deap_bench.report_compare import main, pair_steps, run_problems


def _step(from_n: float, to_n: float, overshoot_pct: float, settling_s: float | None) -> dict:
    return {'from_n': from_n, 'to_n': to_n, 'overshoot_pct': overshoot_pct, 'settling_time_s': settling_s}


def _report(folder: Path, steps: list[dict], **run) -> Path:
    folder.mkdir(parents=True)
    settled = sum(1 for s in steps if s['settling_time_s'] is not None)
    law = {'retries': 0, 'breakdown_s': None, 'steps': steps,
           'consistency': {'steps': len(steps), 'settled_steps': settled}, **run}
    (folder / 'metrics.json').write_text(json.dumps({'meta': {}, 'pid': law}), encoding='utf-8')
    return folder


def test_steps_within_the_bounds_hold(tmp_path: Path, capsys) -> None:
    sim = _report(tmp_path / 'sim', [_step(4.3, 4.0, 0.5, 0.40), _step(4.0, 3.7, 0.6, 0.42)])
    hil = _report(tmp_path / 'hil', [_step(4.3, 4.0, 1.4, 0.51), _step(4.0, 3.7, 0.2, 0.40)])
    assert main([str(sim), str(hil), '-o', str(tmp_path / 'cmp.md')]) == 0
    out = capsys.readouterr().out
    assert '| pid | 4.3 → 4 N | 0.50 / 1.40 % | 0.400 s / 0.510 s (1.27×) | yes |' in out
    assert (tmp_path / 'cmp.md').read_text(encoding='utf-8') == out


def test_a_step_beyond_a_bound_or_a_retry_fails(tmp_path: Path, capsys) -> None:
    sim = _report(tmp_path / 'sim', [_step(4.3, 4.0, 0.5, 0.40), _step(4.0, 3.7, 0.6, 0.42)])
    hil = _report(tmp_path / 'hil', [_step(4.3, 4.0, 1.6, 0.40), _step(4.0, 3.7, 0.6, None)], retries=1)
    assert main([str(sim), str(hil)]) == 1
    out = capsys.readouterr().out
    assert 'no: overshoot' in out and 'no: settling' in out
    assert '- pid: 1 retries' in out and '- pid: 1 steps not settled' in out
    pairs = pair_steps(json.loads((sim / 'metrics.json').read_text()), json.loads((hil / 'metrics.json').read_text()))
    assert math.isnan(pairs[1].settling_ratio) and not pairs[1].settling_ok
    assert run_problems({'pid': {'breakdown_s': 2.5, 'steps': []}}) == ['pid: a breakdown at 2.500 s']


def test_reports_that_do_not_compare_are_refused(tmp_path: Path, capsys) -> None:
    sim = _report(tmp_path / 'sim', [_step(4.3, 4.0, 0.5, 0.40)])
    other = _report(tmp_path / 'other', [_step(4.3, 3.9, 0.5, 0.40)])
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'metrics.json').write_text('{"pid": ', encoding='utf-8')
    assert main([str(sim), str(tmp_path / 'nothing')]) == 2
    assert 'no metrics.json' in capsys.readouterr().err
    assert main([str(sim), str(tmp_path / 'bad')]) == 2
    assert 'not a demo report' in capsys.readouterr().err
    assert main([str(sim), str(other)]) == 2
    assert 'the staircases differ' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(sim)])
