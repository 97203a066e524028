"""Two demo reports side by side: ``python -m deap_bench.report_compare SIM HIL [-o OUT.md]``.

Each argument is a demo report folder (its ``metrics.json``, ``deap_bench.report_writer``): the
simulated bench's and the hardware-in-the-loop run's (``demo --arrangement hil``). For every
closed-loop law both ran, each step of the staircase is put beside its counterpart, with what
hardware in the loop must keep of the simulated bench:

* overshoot within :data:`MAX_OVERSHOOT_PP` percentage points;
* settling time at most :data:`MAX_SETTLING_RATIO` times the simulated bench's;
* no retry, no breakdown, every step settled.

Exit status 0 when every row holds, 1 when one does not, 2 for a folder without a report.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The closed-loop laws of the demo, in its order.
LAWS = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
#: Overshoot of HIL against the simulated bench [percentage points].
MAX_OVERSHOOT_PP = 1.0
#: Settling time of HIL over the simulated bench's.
MAX_SETTLING_RATIO = 1.3


@dataclass(frozen=True)
class StepPair:
    """One step of one law on both benches."""

    law: str
    from_n: float
    to_n: float
    sim_overshoot_pct: float
    hil_overshoot_pct: float
    sim_settling_s: float | None
    hil_settling_s: float | None

    @property
    def overshoot_ok(self) -> bool:
        return abs(self.hil_overshoot_pct - self.sim_overshoot_pct) <= MAX_OVERSHOOT_PP

    @property
    def settling_ratio(self) -> float:
        if self.sim_settling_s is None or self.hil_settling_s is None or not self.sim_settling_s > 0.0:
            return math.nan
        return self.hil_settling_s / self.sim_settling_s

    @property
    def settling_ok(self) -> bool:
        return self.settling_ratio <= MAX_SETTLING_RATIO    # False for NaN: a step that did not settle


def load_metrics(folder: Path) -> dict[str, Any]:
    """A report folder's ``metrics.json``.

    Raises:
        ValueError: no report there, or not one the demo wrote.
    """
    path = folder / 'metrics.json'
    try:
        metrics = json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise ValueError(f'{folder}: no metrics.json (give a demo report folder)') from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f'{path}: not a demo report ({exc})') from None
    if not isinstance(metrics, dict):
        raise ValueError(f'{path}: not a demo report (no object at the top)')
    return metrics


def pair_steps(sim: Mapping[str, Any], hil: Mapping[str, Any]) -> list[StepPair]:
    """The steps of every law both reports hold, paired in order by their set points."""
    out: list[StepPair] = []
    for law in LAWS:
        a, b = sim.get(law), hil.get(law)
        if not isinstance(a, dict) or not isinstance(b, dict):
            continue
        for s, h in zip(a.get('steps') or [], b.get('steps') or []):
            if (s['from_n'], s['to_n']) != (h['from_n'], h['to_n']):
                raise ValueError(f'{law}: the staircases differ ({s["from_n"]} -> {s["to_n"]} N against '
                                 f'{h["from_n"]} -> {h["to_n"]} N)')
            out.append(StepPair(law, s['from_n'], s['to_n'], s['overshoot_pct'], h['overshoot_pct'],
                                s.get('settling_time_s'), h.get('settling_time_s')))
    return out


def run_problems(hil: Mapping[str, Any]) -> list[str]:
    """What the HIL run may not have: retries, a breakdown, unsettled steps."""
    problems = []
    for law in LAWS:
        run = hil.get(law)
        if not isinstance(run, dict):
            continue
        if run.get('retries'):
            problems.append(f'{law}: {run["retries"]} retries')
        if run.get('breakdown_s') is not None:
            problems.append(f'{law}: a breakdown at {run["breakdown_s"]:.3f} s')
        consistency = run.get('consistency') or {}
        if consistency.get('settled_steps', 0) < consistency.get('steps', 0):
            problems.append(f'{law}: {consistency["steps"] - consistency["settled_steps"]} steps not settled')
    return problems


def _seconds(value: float | None) -> str:
    return '—' if value is None else f'{value:.3f} s'


def table(pairs: list[StepPair]) -> str:
    """The side-by-side table (Markdown)."""
    lines = ['| law | step | overshoot sim / HIL | settling sim / HIL | holds |', '| --- | --- | --- | --- | --- |']
    for p in pairs:
        ok = 'yes' if p.overshoot_ok and p.settling_ok else (
            'no: ' + ', '.join(w for w, bad in (('overshoot', not p.overshoot_ok), ('settling', not p.settling_ok))
                               if bad))
        ratio = '' if math.isnan(p.settling_ratio) else f' ({p.settling_ratio:.2f}×)'
        overshoot = f'{p.sim_overshoot_pct:.2f} / {p.hil_overshoot_pct:.2f} %'
        settling = f'{_seconds(p.sim_settling_s)} / {_seconds(p.hil_settling_s)}{ratio}'
        lines.append(f'| {p.law} | {p.from_n:g} → {p.to_n:g} N | {overshoot} | {settling} | {ok} |')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m deap_bench.report_compare', description=__doc__.split('\n\n')[0])
    p.add_argument('sim', type=Path, help="the simulated bench's demo report folder")
    p.add_argument('hil', type=Path, help='the hardware-in-the-loop demo report folder')
    p.add_argument('-o', '--out', type=Path, help='also write the comparison here (Markdown)')
    args = p.parse_args(argv)
    try:
        sim, hil = load_metrics(args.sim), load_metrics(args.hil)
        pairs = pair_steps(sim, hil)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if not pairs:
        print('error: the two reports have no closed-loop law in common', file=sys.stderr)
        return 2
    problems = run_problems(hil)
    text = (f'Hardware in the loop against the simulated bench: overshoot within {MAX_OVERSHOOT_PP:g} pp, '
            f'settling within {MAX_SETTLING_RATIO:g}× (sim: {args.sim}, HIL: {args.hil})\n\n{table(pairs)}\n')
    text += ''.join(f'\n- {problem}' for problem in problems) + ('\n' if problems else '')
    print(text, end='')
    if args.out:
        args.out.write_text(text, encoding='utf-8')
    return 0 if all(q.overshoot_ok and q.settling_ok for q in pairs) and not problems else 1


if __name__ == '__main__':
    raise SystemExit(main())
