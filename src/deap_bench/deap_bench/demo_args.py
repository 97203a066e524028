"""The demo's command line (:mod:`deap_bench.demo`): its options, and their checks before anything starts."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from deap_bench.experiment_node import resolve_profile
from deap_bench.profiles import Profile, builtin_profile_names
from deap_common.machine_probe import PROBE_PRIORITY
from deap_common.scheduling import resolve_priority

#: The laws the demo runs on the staircase by default, in order.
DEFAULT_LAWS = ('pid', 'nonlinear', 'feedforward', 'creep_compensated')
#: Time scale of ``--quick``.
QUICK_TIME_SCALE = 0.25


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='demo', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Run the paper\'s experiments on the simulated DEAP bench (--arrangement) '
                    'and write a Markdown report with figures and the paper\'s numbers beside ours.',
        epilog='Built-in profiles: ' + (', '.join(builtin_profile_names()) or 'none installed'))
    p.add_argument('--out', type=Path, default=Path('report'), metavar='DIR',
                   help='report folder (default: report)')
    p.add_argument('--runs', type=Path, default=Path('runs'), metavar='DIR',
                   help='bags go to DIR/<date-time>/<run> (default: runs)')
    p.add_argument('--quick', action='store_true',
                   help=f'short profiles for a smoke test (--time-scale {QUICK_TIME_SCALE})')
    p.add_argument('--time-scale', type=float, default=None, metavar='X',
                   help=f'multiply every profile duration by X (default 1, or {QUICK_TIME_SCALE:g} with --quick)')
    p.add_argument('--ramp-profile', default='voltage_ramp', metavar='NAME|FILE',
                   help='open-loop voltage profile (default: voltage_ramp)')
    p.add_argument('--staircase-profile', default='staircase', metavar='NAME|FILE',
                   help='closed-loop set-point profile (default: staircase)')
    p.add_argument('--skip-open-loop', action='store_true', help='skip (a), the open-loop ramp')
    p.add_argument('--skip-closed-loop', action='store_true', help='skip (b), (c) and (e), the staircases')
    p.add_argument('--laws', default=','.join(DEFAULT_LAWS), metavar='NAME,...',
                   help='the control laws to run on the staircase, in order (default: '
                        f'{",".join(DEFAULT_LAWS)}; pid and nonlinear are the paper\'s (b) and (c))')
    p.add_argument('--skip-offline-laws', action='store_true',
                   help='leave the offline runs of the laws out of the report\'s law table')
    p.add_argument('--skip-ogden', action='store_true', help='skip (d), the Ogden fit')
    p.add_argument('--load-cell-lowpass', type=float, default=None, metavar='HZ',
                   help='set the load-cell driver\'s low-pass (lowpass_cutoff_hz, 0 = off; default: its own '
                        'config; the controller filters its measurement itself, measurement_lowpass_hz)')
    p.add_argument('--controller-param', action='append', default=[], metavar='NAME=VALUE',
                   help='start the controller with this parameter (repeatable; VALUE as YAML, e.g. '
                        'sensor_timeout_s=0.2), over deap_control\'s config/force_controller.yaml')
    p.add_argument('--report-from', type=Path, metavar='RUN_DIR',
                   help='start nothing: write the report from the bags of an earlier run folder '
                        '(RUNS/<date-time>, with open_loop/, pid/, nonlinear/)')
    p.add_argument('--arrangement', choices=('composed', 'processes', 'hil'), default='composed',
                   help='composed (default): plant, load_cell, hv_amplifier and force_controller in one '
                        'process (ros2 run deap_bench bench --controller), recorder and experiment each '
                        'their own, the arrangement the benchmarks favour (docs/performance.md); '
                        'processes: each node its own process; hil: hardware in the loop, the firmware '
                        'in simavr with the film and the drivers on its serial ports (ros2 run '
                        'deap_bench hil --controller, docs/hil.md)')
    p.add_argument('--thread-priority', default='auto', metavar='N|auto',
                   help='SCHED_FIFO priority of the loop nodes (thread_priority; the recorders 10 lower), '
                        'as on a lab PC (docs/bench-by-hand.md, Real-time scheduling). auto (default): 50 '
                        'where this user may (root, or an rtprio limit), else 0; 0: the normal scheduler')
    p.add_argument('--machine-probe', choices=('auto', 'on', 'off'), default='auto',
                   help='watch the machine itself during the runs: one 1 kHz wake-up probe per CPU on '
                        f'SCHED_FIFO {PROBE_PRIORITY} (deap_common.machine_probe), so that each step\'s loop gap '
                        'says how much of it every CPU was stopped at once. auto (default): where SCHED_FIFO '
                        f'{PROBE_PRIORITY} is permitted (at the normal priority the probe proves nothing); on: '
                        'also at the normal priority; off: no probe')
    p.add_argument('--bench-timeout', type=float, default=60.0, metavar='S',
                   help='longest wait for a node or the bench to come up (default 60 s)')
    return p


def profile_args(spec: str, time_scale: float) -> tuple[Profile, dict[str, Any]]:
    """The profile ``spec`` names (built-in name or file) and the experiment's parameters for it."""
    if spec in builtin_profile_names():
        params: dict[str, Any] = {'profile': spec}
        profile = resolve_profile(spec, '', time_scale)
    else:
        path = Path(spec).resolve()
        params = {'profile_file': str(path)}
        profile = resolve_profile('', str(path), time_scale)
    params['time_scale'] = float(time_scale)
    return profile, params


def name_values(items: Sequence[str]) -> dict[str, Any]:
    """``['a=1', 'b=pid']`` as ``{'a': 1, 'b': 'pid'}`` (values read as YAML, like ``-p a:=1``)."""
    import yaml
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or not name.strip():
            raise ValueError(f'expected NAME=VALUE, got {item!r}')
        if name.strip() == 'controller_type':
            raise ValueError('controller_type is the demo\'s to switch')
        out[name.strip()] = yaml.safe_load(text)
    return out


def law_names(text: str) -> tuple[str, ...]:
    """``'pid,nonlinear'`` as installed law names, checked against ``deap_control.laws``."""
    from deap_control.settings import LAWS
    names = tuple(n.strip() for n in text.split(',') if n.strip())
    if not names:
        raise ValueError('name at least one law')
    unknown = [n for n in names if n not in LAWS.names]
    if unknown:
        raise ValueError(f'unknown law {", ".join(unknown)}; installed: {", ".join(LAWS.names)}')
    if len(set(names)) != len(names):
        raise ValueError(f'a law is named twice in {text!r}')
    return names


def checked_args(argv: Sequence[str]) -> tuple[argparse.Namespace, Profile] | str:
    """The parsed, checked arguments and the staircase profile, or the error message to print."""
    args = parser().parse_args(argv)
    if args.time_scale is None:
        args.time_scale = QUICK_TIME_SCALE if args.quick else 1.0
    converters: list[tuple[str, Callable[[], None]]] = [
        ('--laws: ', lambda: setattr(args, 'laws', law_names(args.laws))),
        ('--thread-priority: ', lambda: setattr(args, 'thread_priority', resolve_priority(args.thread_priority))),
        ('--controller-param: ', lambda: setattr(args, 'controller_params', name_values(args.controller_param)))]
    for prefix, convert in converters:
        try:
            convert()
        except ValueError as exc:
            return f'{prefix}{exc}'
    if not 0.01 <= args.time_scale <= 100:
        return f'--time-scale must be in 0.01-100, got {args.time_scale}'
    try:  # check the profiles before starting anything
        ramp_profile, _ = profile_args(args.ramp_profile, args.time_scale)
        stair_profile, _ = profile_args(args.staircase_profile, args.time_scale)
    except ValueError as exc:
        return str(exc)
    if ramp_profile.kind != 'voltage' or stair_profile.kind != 'setpoint':
        return '--ramp-profile must be a voltage profile and --staircase-profile a set-point profile'
    return args, stair_profile


__all__ = ['DEFAULT_LAWS', 'QUICK_TIME_SCALE', 'checked_args', 'law_names', 'name_values', 'parser', 'profile_args']
