"""``tune``: gains of a force law from a bag, robust over a Monte-Carlo cloud about the identified film.

Usage::

    tune BAG --law nonlinear --target 'overshoot<=1%,settling<=0.5s' [--draws N] [--points N]
         [--rounds N] [--quantile Q] [--levels 4.3,4.0,3.4,3.1] [--dwell S] [--lead-in S]
         [--seed N] [--base plant.yaml] [--scheduler tcp://H:P] [--workers N] [-o DIR]

1. The film is identified from BAG, an open-loop voltage ramp, by the project's identification
   (:func:`deap_analysis.identification.identify`, what ``ros2 run deap_analysis identify`` runs);
   the result is written to ``DIR/film.yaml`` for the controller's ``film_params_file``.
2. The cloud: ``--draws`` plants drawn about the identified one (:data:`DEFAULT_SPREADS`: the
   identification reports no uncertainties, so every identified value gets a documented spread,
   and so do the values it cannot see: the film's thickness and the clamp mode). The laws model the
   identified film (the study's ``film``, as the controller's ``film_params_file``) and amplifier
   (``amplifier_gain_c10`` / ``amplifier_offset_c11_v``), so the cloud is model error.
3. The search, over the PID gains (kp, ti_s, td_s; ``derivative_filter_s`` = td_s / 10, as the
   shipped gains) of the law: first a grid of ``--points`` per gain, each gain over factors 1/2..2 of
   the law's defaults; then ``--rounds`` rounds of a compass search, the 6 neighbours of the best so
   far at a factor (sqrt 2 first, its square root after a round that found nothing better). Every
   round is one study of the sweep (:func:`deap_study.runner.run_study`, so it runs on a
   LocalCluster or on ``--scheduler``): one law entry per candidate, the same draws for each
   (common random numbers), on the short profile ``--levels`` / ``--dwell`` / ``--lead-in``.
   A candidate's score is the ``--quantile`` (default 0.9; 1 = the worst case) over the cloud of
   the case cost of :mod:`.targets` (the largest value/limit; a fault, a breakdown, a ring or an
   unsettled step is infinite): the targets are met when the score is <= 1.
4. Printed: the gains as ``ros2 param set /force_controller ...`` lines and as a params-file
   snippet (also written to ``DIR/force_controller.yaml``), with the predicted metrics over the cloud
   (median and p90) against the targets and whether they are met; ``DIR/tune.json`` holds the same.
   If no candidate meets the targets, that is said and the best is printed.

Budget: the defaults (3 points: 27 candidates, 4 rounds of at most 6, 24 draws, a 5 s profile) are
at most 51 x 24 = 1224 cases of about 0.2 s each on one core: about 2 minutes on 2 cores with the
machine otherwise idle (1 min 51 s on the demo's ramp: 50 candidates, 1200 cases); ``--draws``,
``--points`` and ``--rounds`` scale it. A study folder per round
(``DIR/round-N``) makes a rerun with the same arguments resume.

Exit status: 0 when tuned (targets met or not: the output says which); 1 on bad input (a missing
or unreadable bag, a bag that cannot be identified, an unknown law, a law without the PID gains,
a target that cannot be read, a bad option value, a failed study), with one line
``tune: error: ...`` and no traceback; 130 on Ctrl-C (the rounds written stay; the same command
resumes); 2 on bad usage.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deap_model import DEFAULT_PARAMETERS, Parameters

from .gain_search import SEARCHED_GAINS, Candidate, Evaluation, SearchResult, gains_text, score_text, search
from .targets import Target, TargetError, parse_targets, quantile

PROG = 'tune'
#: The tuning profile's default [N], [s]: steps at the high-force end and down to 3.1 N (about 6.2 kV on
#: the default film: room below breakdown and the HV driver's 7450 V clamp for the cloud's stiffer or
#: thicker films); a lead-in long enough that the first step's noise band is measured on a settled
#: force (the metrics take it from the second of force before a step).
DEFAULT_LEVELS_N = (4.3, 4.0, 3.4, 3.1)
DEFAULT_DWELL_S = 1.0
DEFAULT_LEAD_IN_S = 2.0

#: The Monte-Carlo cloud about the identified plant: Parameters field -> (kind, 1-sigma spread).
#: ``log``: lognormal about the identified value, the spread the sigma of its log (a relative
#: spread, the value stays > 0); ``abs``: normal about it, the spread in the field's unit.
DEFAULT_SPREADS: dict[str, tuple[str, float]] = {
    'amplifier_gain_c10': ('log', 0.02),          # C10 of Eq. 12 (identify: within 5 % on the demo's ramp)
    'amplifier_offset_c11_v': ('abs', 10.0),      # C11 of Eq. 12 [V]
    'relative_permittivity': ('log', 0.03),       # x0 eps of Eq. 13
    'ogden_mu1_pa': ('log', 0.05),                # the pre-tension F_mech (the Ogden stress is linear in mu)
    'electrostatic_creep_fraction': ('log', 0.3),  # kappa of the creep kernel
    'film_thickness_m': ('log', 0.03),            # not identified: the base file's geometry
    'clamp_mode_frequency_hz': ('log', 0.1),      # not identified: the mount's mode on the load cell
    'load_cell_noise_rms_v': ('log', 0.3),        # about the fit's RMS residual on the ramp (its noise)
}

#: Result columns reported for the chosen gains (column, unit, format).
REPORTED = (('overshoot_pct_max', '%', '{:.2f}'), ('settling_time_s_max', 's', '{:.3f}'),
            ('steady_state_error_n_max', 'N', '{:.4f}'), ('oscillation_amplitude_n_max', 'N', '{:.4f}'),
            ('hv_peak_v', 'V', '{:.0f}'))


class TuneError(ValueError):
    """Bad input to the tuning; the message is the one line the user sees."""


# --------------------------------------------------------------------------- the law's gains
def default_gains(law: str, registry: Any = None) -> dict[str, float]:
    """The searched gains of ``law`` at their declared defaults (``{'kp': 0.6, ...}``).

    Raises:
        TuneError: the law is unknown or cannot be loaded, or it lacks one of the PID gains.
    """
    from deap_control import settings
    from deap_control.laws.pid import GAIN_NAMES
    registry = settings.LAWS if registry is None else registry
    try:
        specs = {spec.name: spec.default for spec in registry.law(law).param_specs()}
    except ValueError as exc:
        raise TuneError(str(exc)) from None
    missing = [g for g in GAIN_NAMES if g not in specs]
    if missing:
        raise TuneError(f'law {law!r} has no PID gains to tune (lacks {", ".join(missing)})')
    return {g: float(specs[g]) for g in SEARCHED_GAINS}


# --------------------------------------------------------------------------- the cloud and the studies
def cloud(film: Parameters, spreads: dict[str, tuple[str, float]] | None = None) -> dict[str, dict[str, list]]:
    """The ``monte_carlo.vary`` mapping of a study spec: each field of ``spreads`` drawn about
    its value in ``film`` (absolute values, so the draws do not depend on the spec's nominal).
    A ``log`` field whose value is not > 0 (e.g. a rigid mount, clamp mode 0 Hz) is not varied."""
    out: dict[str, dict[str, list]] = {}
    for name, (kind, spread) in (DEFAULT_SPREADS if spreads is None else spreads).items():
        value = float(getattr(film, name))
        if kind == 'log':
            if value > 0.0:
                out[f'plant.{name}'] = {'lognormal': [value, spread]}
        elif kind == 'abs':
            out[f'plant.{name}'] = {'normal': [value, spread]}
        else:
            raise ValueError(f'spread kind {kind!r} of {name} is not log or abs')
    return out


def study_mapping(*, name: str, law: str, candidates: Sequence[tuple[str, Candidate]], film: Parameters,
                  vary: dict[str, dict[str, list]], draws: int, seed: int, levels_n: Sequence[float],
                  dwell_s: float, lead_in_s: float) -> dict[str, Any]:
    """The study spec (its mapping form) of one round: ``film`` the laws' film model and the
    plant's nominal (its fields that differ from the defaults), a law entry per ``(label,
    candidate)`` with the amplifier model the identified C10 and C11, ``draws`` draws of ``vary``."""
    amplifier = {'amplifier_gain_c10': float(film.amplifier_gain_c10),
                 'amplifier_offset_c11_v': float(film.amplifier_offset_c11_v)}
    defaults = DEFAULT_PARAMETERS.to_dict()
    mapping: dict[str, Any] = {
        'study': name,
        'seed': int(seed),
        'film': {k: v for k, v in film.to_dict().items() if v != defaults[k]},
        'laws': [{'controller_type': law, 'label': label, 'params': {**candidate.params(law), **amplifier}}
                 for label, candidate in candidates],
        'profile': {'levels_n': [float(x) for x in levels_n], 'dwell_s': float(dwell_s),
                    'lead_in_s': float(lead_in_s)},
        'monte_carlo': {'draws': int(draws), 'vary': vary},
    }
    return mapping


# --------------------------------------------------------------------------- report
def param_value(value: float) -> str:
    """``value`` (6 significant digits) as a double that ``ros2 param set`` and a YAML params file read
    back as a double: always with a dot (``1071.0``; an int would be refused by a double parameter)
    and an exponent YAML 1.1 takes as a number (``1.0e-05``, not ``1e-05``)."""
    text = repr(float(f'{value:.6g}'))
    mantissa, e, exponent = text.partition('e')
    return f'{mantissa}.0e{exponent}' if e and '.' not in mantissa else text


def param_set_lines(law: str, best: Candidate, film: Parameters) -> list[str]:
    """``ros2 param set /force_controller ...`` lines for the gains and the identified C10, C11."""
    values = {**best.params(law), 'amplifier_gain_c10': film.amplifier_gain_c10,
              'amplifier_offset_c11_v': film.amplifier_offset_c11_v}
    return [f'ros2 param set /force_controller {name} {param_value(value)}' for name, value in values.items()]


def params_snippet(law: str, best: Candidate, film: Parameters, film_file: Path) -> str:
    """The force_controller params file with the gains, the identified amplifier and film file."""
    lines = ['force_controller:', '  ros__parameters:', f'    controller_type: {law}',
             f"    film_params_file: '{film_file}'   # start-up only",
             f'    amplifier_gain_c10: {param_value(film.amplifier_gain_c10)}',
             f'    amplifier_offset_c11_v: {param_value(film.amplifier_offset_c11_v)}', f'    {law}:']
    lines += [f'      {name}: {param_value(value)}' for name, value in best.gains().items()]
    return '\n'.join(lines) + '\n'


def spread(rows: Sequence[dict[str, Any]], column: str) -> tuple[float, float]:
    """(median, p90) of ``column`` over ``rows`` (NaN counted as +inf: a step that never settled)."""
    values = [float(r.get(column, math.nan)) for r in rows]
    values = [v if not math.isnan(v) else math.inf for v in values]
    return quantile(values, 0.5), quantile(values, 0.9)


def metrics_lines(ev: Evaluation, targets: Sequence[Target]) -> list[str]:
    """The predicted metrics of ``ev`` over the cloud: median, p90 and the target per column."""
    bounds = {t.column: t for t in targets}
    lines = [f'  {"metric (worst step of a case)":36s} {"median":>9s} {"p90":>9s}  target']
    for column, unit, fmt in REPORTED:
        med, p90 = spread(ev.rows, column)
        t = bounds.get(column)
        verdict = '' if t is None else f'<= {t.limit:g}  ' + ('met' if p90 <= t.limit else 'MISSED')
        lines.append(f'  {column + " [" + unit + "]":36s} {_num(fmt, med):>9s} {_num(fmt, p90):>9s}  {verdict}')
    faults = sum(1 for r in ev.rows if r.get('fault') or r.get('breakdown'))
    passing = sum(c <= 1.0 for c in ev.costs)
    lines.append(f'  draws meeting every target: {passing}/{len(ev.costs)}; faults or breakdowns: {faults}')
    return lines


def _num(fmt: str, value: float) -> str:
    return 'inf' if math.isinf(value) else ('nan' if math.isnan(value) else fmt.format(value))


# --------------------------------------------------------------------------- CLI
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description='Tune the gains of a force law from a bag: identify the film, '
                                'then search the gains over a Monte-Carlo cloud about it with the sweep.')
    p.add_argument('bag', type=Path, help='bag folder (or .mcap file) of an open-loop voltage ramp')
    p.add_argument('--law', required=True, help='the law to tune (pid, nonlinear, feedforward, creep_compensated, ...)')
    p.add_argument('--target', required=True, metavar='TARGETS',
                   help="e.g. 'overshoot<=1%%,settling<=0.5s', quoted for the shell (also steady_error, "
                        'oscillation [N|mN], hv_peak [V|kV])')
    p.add_argument('--draws', type=int, default=24, help='Monte-Carlo draws of the cloud (default 24)')
    p.add_argument('--points', type=int, default=3, help='grid points per gain (default 3: 27 candidates)')
    p.add_argument('--rounds', type=int, default=4, help='compass-search rounds after the grid (default 4)')
    p.add_argument('--quantile', type=float, default=0.9,
                   help='the quantile of the cloud scored (default 0.9; 1 = the worst draw)')
    p.add_argument('--levels', default=','.join(f'{x:g}' for x in DEFAULT_LEVELS_N), metavar='N,N,...',
                   help='set-point levels of the tuning profile [N] (default %(default)s)')
    p.add_argument('--dwell', type=float, default=DEFAULT_DWELL_S, help='seconds per level (default %(default)s)')
    p.add_argument('--lead-in', type=float, default=DEFAULT_LEAD_IN_S,
                   help='seconds at the first level (default %(default)s)')
    p.add_argument('--seed', type=int, default=2026, help='seed of the draws and the plant noise (default 2026)')
    p.add_argument('--base', type=Path, metavar='FILE', help='base parameter file of the identification')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='a running Dask scheduler (default: a LocalCluster)')
    p.add_argument('--workers', type=int, help='LocalCluster workers (default: the cores)')
    p.add_argument('-o', '--output', type=Path, default=None, metavar='DIR',
                   help='folder for film.yaml, the round studies, tune.json (default tune-LAW)')
    return p


@dataclass(frozen=True)
class Options:
    """The checked command line."""

    targets: tuple[Target, ...]
    levels_n: tuple[float, ...]
    base_gains: dict[str, float]


def check_options(args: argparse.Namespace) -> Options:
    """The command line's values checked before anything runs.

    Raises:
        TuneError: with the one line to print.
    """
    try:
        targets = parse_targets(args.target)
    except TargetError as exc:
        raise TuneError(f'--target: {exc}') from None
    for name, value, low in (('--draws', args.draws, 1), ('--points', args.points, 1), ('--rounds', args.rounds, 0)):
        if value < low:
            raise TuneError(f'{name} must be >= {low}, got {value}')
    if args.workers is not None and args.workers < 1:
        raise TuneError(f'--workers must be >= 1, got {args.workers}')
    if args.workers is not None and args.scheduler is not None:
        raise TuneError('--workers sizes the local cluster: not with --scheduler (its own workers run the study)')
    if args.scheduler is not None:
        from .runner import StudyError, check_scheduler_address
        try:
            check_scheduler_address(args.scheduler)
        except StudyError as exc:
            raise TuneError(str(exc)) from None
    if not 0.0 < args.quantile <= 1.0:
        raise TuneError(f'--quantile must be in (0, 1], got {args.quantile:g}')
    try:
        levels = tuple(float(x) for x in args.levels.split(','))
    except ValueError:
        raise TuneError(f'--levels {args.levels!r} is not a comma-separated list of forces in N') from None
    if len(levels) < 2 or not all(math.isfinite(x) for x in levels):
        raise TuneError(f'--levels {args.levels!r}: need at least two finite levels')
    for name, value in (('--dwell', args.dwell), ('--lead-in', args.lead_in)):
        if not (math.isfinite(value) and value > 0.0):
            raise TuneError(f'{name} must be > 0 s, got {value:g}')
    return Options(targets=targets, levels_n=levels, base_gains=default_gains(args.law))


def identify_film(bag: Path, base_file: Path | None, err: Any) -> tuple[Parameters, float, list[str]]:
    """The identified parameters, the RMS of the fit's residual on the force samples as recorded
    (the load cell's noise, when the model fits) [N], and identify's summary lines. A damaged bag
    is identified from what is readable, its warnings printed on ``err`` as ``identify`` prints them.

    Raises:
        TuneError: the base file or the bag cannot be read, or the bag cannot be identified (the
            message then also names the bag's first damaged part).
    """
    from deap_analysis.identification import IdentificationError, identify
    from deap_analysis.loader import load_for_cli
    from deap_model import load_parameters_yaml
    try:
        base = load_parameters_yaml(base_file) if base_file else DEFAULT_PARAMETERS
    except (OSError, ValueError) as exc:
        raise TuneError(f'--base {base_file}: {exc}') from None
    captured = io.StringIO()
    run = load_for_cli(bag, PROG, captured)
    if run is None:
        raise TuneError(captured.getvalue().strip().removeprefix(f'{PROG}: error: '))
    try:
        found = identify(run, base)
    except IdentificationError as exc:
        problems = run.damage + run.warnings
        more = f' (and {len(problems) - 1} more)' if len(problems) > 1 else ''
        raise TuneError(f'{exc}' + (f'; the bag was damaged: {problems[0]}{more}' if problems else '')) from None
    if captured.getvalue():
        print(captured.getvalue(), file=err, end='')
    return found.params, found.film.rms_error_n, found.summary_lines()


def level_range_n(film: Parameters) -> tuple[float, float]:
    """The forces ``film`` can hold in the study's loop [N]: above the lowest the controller's film
    check allows (breakdown margin) and the force at the HV driver's V_sig clamp (the study's nominal
    loop, the driver's defaults), below the force at V_sig = 0."""
    from deap_control.settings import CONTROLLER_PARAMS, reachable_range_n
    from deap_model import PullInError, static_force_n

    from .spec import NOMINAL_LOOP
    low, high = reachable_range_n({spec.name: spec.default for spec in CONTROLLER_PARAMS}, film)
    clamp_v = NOMINAL_LOOP.driver_v_sig_limit_v
    if clamp_v > 0.0:
        peak_v = min(film.amplifier_gain_c10 * clamp_v + film.amplifier_offset_c11_v, film.amplifier_max_output_v)
        try:
            low = max(low, static_force_n(peak_v, film))
        except PullInError:   # past pull-in at the clamp: the breakdown margin is the bound
            pass
    return low, high


def check_levels(levels_n: Sequence[float], film: Parameters) -> None:
    """Every level must be one the identified film holds in the loop (:func:`level_range_n`).

    Raises:
        TuneError: a level out of that range.
    """
    low, high = level_range_n(film)
    outside = [x for x in levels_n if not low < x < high]
    if outside:
        raise TuneError(f'--levels: {", ".join(f"{x:g}" for x in outside)} N outside what the identified film holds '
                        f'between breakdown or the HV driver\'s V_sig clamp and 0 V ({low:.3f}-{high:.3f} N)')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tune`` console command."""
    args = _parser().parse_args(argv)
    try:
        return _tune(args)
    except TuneError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        done = f': {exc}; a rerun with the same arguments resumes' if str(exc) else ''
        print(f'{PROG}: interrupted{done}', file=sys.stderr)
        return 130


def _tune(args: argparse.Namespace) -> int:
    from deap_analysis.identification import write_plant_yaml

    from .runner import StudyError, connected
    opts = check_options(args)
    out_dir: Path = args.output if args.output is not None else Path(f'tune-{args.law}')
    film, noise_n, summary = identify_film(args.bag, args.base, sys.stderr)
    check_levels(opts.levels_n, film)
    print(f'{PROG}: film identified from {args.bag}:')
    print('\n'.join(f'  {line}' for line in summary))
    try:
        film_file = write_plant_yaml(out_dir / 'film.yaml', film,
                                     [f'Film model identified by `ros2 run deap_bench tune` from {args.bag}',
                                      *summary]).resolve()
    except OSError as exc:
        raise TuneError(f'cannot write {out_dir / "film.yaml"}: {exc.strerror or exc}') from None
    vary = cloud(film.replace(load_cell_noise_rms_v=noise_n * film.load_cell_sensitivity_v_per_n))
    print(f'{PROG}: wrote {film_file}')
    print(f'{PROG}: cloud: {args.draws} draws about the identified plant (1 sigma: '
          + ', '.join(f'{k} {v * 100:g} %' if kind == 'log' else f'{k} {v:g}'
                      for k, (kind, v) in DEFAULT_SPREADS.items() if f'plant.{k}' in vary) + ')')
    print(f'{PROG}: profile: {" -> ".join(f"{x:g}" for x in opts.levels_n)} N, lead-in {args.lead_in:g} s, '
          f'{args.dwell:g} s per level; score: the {args.quantile:g} quantile over the cloud; targets: '
          + ', '.join(map(str, opts.targets)), flush=True)
    study_name = 'tune-' + re.sub('[^a-z0-9_-]', '-', args.law.lower())

    try:
        with connected(args.scheduler, args.workers) as client:
            def run_round(r: int, labels: dict[str, Candidate]) -> list[dict[str, Any]]:
                mapping = study_mapping(name=f'{study_name}-round-{r}', law=args.law,
                                        candidates=list(labels.items()), film=film, vary=vary, draws=args.draws,
                                        seed=args.seed, levels_n=opts.levels_n, dwell_s=args.dwell,
                                        lead_in_s=args.lead_in)
                print(f'{PROG}: round {r}: {len(labels)} candidates x {args.draws} draws = '
                      f'{len(labels) * args.draws} cases -> {out_dir / f"round-{r}"}', flush=True)
                return run_round_study(mapping, out_dir / f'round-{r}', client)

            result = search(opts.base_gains, opts.targets, points=args.points, rounds=args.rounds,
                            q=args.quantile, run_round=run_round, say=lambda text: print(f'{PROG}: {text}', flush=True))
    except StudyError as exc:
        raise TuneError(str(exc)) from None
    return _report(args, opts, film, film_file, result, out_dir)


def run_round_study(mapping: dict[str, Any], out_dir: Path, client: Any) -> list[dict[str, Any]]:
    """Run one round's study (:func:`deap_study.runner.run_study` on ``client``) and return its rows.

    Raises:
        TuneError: the spec is refused, or the folder holds another study.
    """
    import pyarrow.parquet as pq

    from .runner import run_study
    from .spec import SpecError, StudySpec
    from .store import StoreError
    try:
        spec = StudySpec.from_mapping(mapping, source=f'the tuning study {mapping["study"]}')
        result = run_study(spec, out_dir, client=client)
    except (SpecError, StoreError) as exc:
        raise TuneError(str(exc)) from None
    return pq.read_table(result.results_parquet).to_pylist()


def _report(args: argparse.Namespace, opts: Options, film: Parameters, film_file: Path, result: SearchResult,
            out_dir: Path) -> int:
    best = result.best
    c = best.candidate
    targets_text = ', '.join(map(str, opts.targets))
    q_text = f'p{args.quantile * 100:g}'
    print()
    if best.met:
        print(f'targets {targets_text}: MET at {q_text} of the cloud ({result.evaluated} candidates tried)')
    else:
        print(f'targets {targets_text}: NOT MET by any of the {result.evaluated} candidates tried at {q_text} '
              f'of the cloud; the best of them:')
    print(f'{args.law} gains: {gains_text(c)}, derivative_filter_s {c.derivative_filter_s:g} s')
    print(f'score (the {q_text} over the cloud of each draw\'s largest value/limit): {score_text(best.score)}; '
          f'{best.pass_fraction:.0%} of {len(best.costs)} draws meet every target')
    start = result.evaluations.get(Candidate.of(**opts.base_gains))
    if start is not None and start is not best:
        print(f'(the law\'s defaults, {gains_text(start.candidate)}: score {score_text(start.score)}; '
              f'{start.pass_fraction:.0%} of the draws meet every target)')
    print(f'predicted over the cloud ({len(best.rows)} draws):')
    print('\n'.join(metrics_lines(best, opts.targets)))
    print()
    print('\n'.join(param_set_lines(args.law, c, film)))
    snippet = params_snippet(args.law, c, film, film_file)
    print()
    print('params file (also written to ' + str(out_dir / 'force_controller.yaml') + '):')
    print(snippet, end='')
    summary = {
        'bag': str(args.bag), 'law': args.law, 'label': best.label, 'targets': [str(t) for t in opts.targets],
        'met': best.met,
        'quantile': args.quantile, 'score': best.score if math.isfinite(best.score) else None,
        'pass_fraction': best.pass_fraction, 'gains': c.gains(), 'params': c.params(args.law),
        'amplifier_gain_c10': film.amplifier_gain_c10, 'amplifier_offset_c11_v': film.amplifier_offset_c11_v,
        'film_params_file': str(film_file), 'draws': args.draws, 'candidates': result.evaluated,
        'rounds': [{'round': r, 'candidates': n, 'best_score': score if math.isfinite(score) else None}
                   for r, n, score in result.rounds],
        'predicted': {col: dict(zip(('median', 'p90'), (v if math.isfinite(v) else None
                                                        for v in spread(best.rows, col))))
                      for col, _, _ in REPORTED},
    }
    try:
        (out_dir / 'force_controller.yaml').write_text(snippet, encoding='utf-8')
        (out_dir / 'tune.json').write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    except OSError as exc:
        raise TuneError(f'cannot write into {out_dir}: {exc}') from None
    return 0


if __name__ == '__main__':
    sys.exit(main())


__all__ = ['DEFAULT_SPREADS', 'TuneError', 'check_levels', 'cloud', 'default_gains', 'level_range_n', 'main',
           'param_set_lines', 'params_snippet', 'study_mapping']
