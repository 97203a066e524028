"""The robust search of a law's PID gains: the candidates, their evaluation over a cloud, the search.

A :class:`Candidate` is a gain set (kp, ti_s, td_s; ``derivative_filter_s`` = td_s / 10, the
shipped gains' ratio). :func:`search` evaluates first a grid of ``points`` per gain, each over
factors 1/:data:`GRID_SPAN`..:data:`GRID_SPAN` of the law's defaults, then ``rounds`` rounds of a
compass search: the 6 neighbours of the best so far (each gain times and over a factor, first
:data:`FIRST_STEP`, its square root after a round that found nothing better), never a candidate
twice. A round is run by the caller (``run_round``: a study of the sweep in ``tune``), which
returns the result rows; :func:`evaluate` scores each candidate on them by the ``q`` quantile of
its case costs (:func:`deap_study.targets.case_cost`): at most 1 meets the targets. Candidates rank
by that score, then by the fraction of draws meeting every target, then by their median cost.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .targets import Target, case_cost, quantile

#: The gains searched; ``derivative_filter_s`` follows td_s.
SEARCHED_GAINS = ('kp', 'ti_s', 'td_s')
#: derivative_filter_s = td_s / DERIVATIVE_N (the shipped gains' ratio).
DERIVATIVE_N = 10.0
#: The grid's span: each gain from 1/GRID_SPAN to GRID_SPAN times the law's default.
GRID_SPAN = 2.0
#: The compass search's first factor.
FIRST_STEP = math.sqrt(2.0)


@dataclass(frozen=True)
class Candidate:
    """One gain set (values rounded to 4 significant digits: what is printed is what ran)."""

    kp: float
    ti_s: float
    td_s: float

    @classmethod
    def of(cls, kp: float, ti_s: float, td_s: float) -> Candidate:
        """The candidate of these gains, rounded."""
        return cls(*(float(f'{v:.4g}') for v in (kp, ti_s, td_s)))

    @property
    def derivative_filter_s(self) -> float:
        """td_s / :data:`DERIVATIVE_N`, rounded [s]."""
        return float(f'{self.td_s / DERIVATIVE_N:.4g}')

    def gains(self) -> dict[str, float]:
        """``{'kp': ..., 'ti_s': ..., 'td_s': ..., 'derivative_filter_s': ...}``."""
        return {'kp': self.kp, 'ti_s': self.ti_s, 'td_s': self.td_s,
                'derivative_filter_s': self.derivative_filter_s}

    def params(self, law: str) -> dict[str, float]:
        """The gains as force_controller parameters (``nonlinear.kp``, ...)."""
        return {f'{law}.{name}': value for name, value in self.gains().items()}

    def scaled(self, gain: str, factor: float) -> Candidate:
        """This candidate with ``gain`` times ``factor``."""
        values = {'kp': self.kp, 'ti_s': self.ti_s, 'td_s': self.td_s}
        values[gain] *= factor
        return Candidate.of(**values)


def grid_candidates(base: dict[str, float], points: int) -> list[Candidate]:
    """``points`` per gain, each over factors GRID_SPAN^-1..GRID_SPAN of ``base`` (1 point: ``base``)."""
    if points == 1:
        factors = [1.0]
    else:
        factors = [GRID_SPAN ** (-1.0 + 2.0 * i / (points - 1)) for i in range(points)]
    return [Candidate.of(base['kp'] * a, base['ti_s'] * b, base['td_s'] * c)
            for a in factors for b in factors for c in factors]


def neighbours(best: Candidate, factor: float) -> list[Candidate]:
    """The compass search's 6 neighbours of ``best``: each gain times and over ``factor``."""
    return [best.scaled(g, f) for g in SEARCHED_GAINS for f in (factor, 1.0 / factor)]


def gains_text(c: Candidate) -> str:
    """``kp 0.6 V/N, ti_s 0.012 s, td_s 0.0117 s``."""
    return f'kp {c.kp:g} V/N, ti_s {c.ti_s:g} s, td_s {c.td_s:g} s'


def score_text(score: float) -> str:
    """A score for people: three decimals, or ``inf``."""
    return 'inf' if math.isinf(score) else f'{score:.3f}'


@dataclass
class Evaluation:
    """A candidate over the cloud.

    Attributes:
        label: its law label in the round's study.
        candidate: the gains.
        costs: the case cost of each draw (:func:`.targets.case_cost`).
        rows: its result rows.
        score: the quantile of ``costs`` (<= 1: the targets are met).
        pass_fraction: the fraction of draws meeting every target.
        median_cost: the median of ``costs``.
    """

    label: str
    candidate: Candidate
    costs: list[float]
    rows: list[dict[str, Any]] = field(repr=False)
    score: float = math.inf
    pass_fraction: float = 0.0
    median_cost: float = math.inf

    @property
    def met(self) -> bool:
        """The targets are met at the quantile scored."""
        return self.score <= 1.0

    def rank(self) -> tuple[float, float, float]:
        """Sort key, lower is better: the score, then more draws passing, then the median cost."""
        return (self.score, -self.pass_fraction, self.median_cost)


def evaluate(rows: Sequence[dict[str, Any]], candidates: dict[str, Candidate], targets: Sequence[Target],
             q: float) -> list[Evaluation]:
    """One :class:`Evaluation` per label of ``candidates`` from the study's ``rows`` (column ``law``)."""
    by_label: dict[str, list[dict[str, Any]]] = {label: [] for label in candidates}
    for row in rows:
        if row['law'] in by_label:
            by_label[row['law']].append(row)
    out = []
    for label, own in by_label.items():
        costs = [case_cost(r, targets) for r in own]
        out.append(Evaluation(label=label, candidate=candidates[label], costs=costs, rows=own,
                              score=quantile(costs, q) if costs else math.inf,
                              pass_fraction=sum(c <= 1.0 for c in costs) / len(costs) if costs else 0.0,
                              median_cost=quantile(costs, 0.5) if costs else math.inf))
    return out


#: Runs one round: (round number, {label: candidate}) -> the rows of its study.
RoundRunner = Callable[[int, dict[str, Candidate]], list[dict[str, Any]]]


@dataclass
class SearchResult:
    """What :func:`search` found: the best evaluation, every candidate's, and each round's size and best score."""

    best: Evaluation
    evaluations: dict[Candidate, Evaluation]
    rounds: list[tuple[int, int, float]]   # (round, candidates run, best score so far)

    @property
    def evaluated(self) -> int:
        """Candidates run."""
        return len(self.evaluations)


def search(base: dict[str, float], targets: Sequence[Target], *, points: int, rounds: int, q: float,
           run_round: RoundRunner, say: Callable[[str], None] = print) -> SearchResult:
    """The grid, then the compass search (module docstring), each round run by ``run_round``."""
    seen: dict[Candidate, Evaluation] = {}
    best: Evaluation | None = None
    history: list[tuple[int, int, float]] = []
    step = FIRST_STEP
    for r in range(rounds + 1):
        proposed = grid_candidates(base, points) if best is None else neighbours(best.candidate, step)
        fresh = [c for c in dict.fromkeys(proposed) if c not in seen]
        if fresh:
            labels = {f'r{r}-{i:03d}': c for i, c in enumerate(fresh)}
            found = evaluate(run_round(r, labels), labels, targets, q)
            seen.update((ev.candidate, ev) for ev in found)
            challenger = min(found, key=Evaluation.rank)
            improved = best is None or challenger.rank() < best.rank()
            if improved:
                best = challenger
        else:
            improved = False
        assert best is not None
        history.append((r, len(fresh), best.score))
        say(f'round {r} done ({len(fresh)} candidates): best so far {gains_text(best.candidate)}, '
            f'score {score_text(best.score)} ({best.pass_fraction:.0%} of the cloud meets the targets)')
        if r > 0 and not improved:
            step = math.sqrt(step)
    assert best is not None
    return SearchResult(best=best, evaluations=seen, rounds=history)


__all__ = ['DERIVATIVE_N', 'FIRST_STEP', 'GRID_SPAN', 'SEARCHED_GAINS', 'Candidate', 'Evaluation', 'RoundRunner',
           'SearchResult', 'evaluate', 'gains_text', 'grid_candidates', 'neighbours', 'score_text', 'search']
