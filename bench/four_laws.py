#!/usr/bin/env python3
"""The four control laws on the same staircase 4.3 -> 2.5 N, offline, in one table (issue 12).

Not a test. Runs ``deap_control.comparison.compare_laws`` on the default plant
with and without the load cell's noise (seed 0), and on a plant that differs
from the film model the laws use (:data:`MISMATCH`), and prints, in Markdown,
the per-level table, the per-law summary with the one-minute hold, and the
verdict on each target. About 20 s of CPU per case.

Usage:
    scripts/in-env python bench/four_laws.py [--noise-free-only] [--hold-s S]
"""

from __future__ import annotations

import argparse

from deap_control.comparison import HOLD_S, compare_laws, format_table, format_verdicts
from deap_sim.model import DEFAULT_PARAMETERS

#: A plant the laws' (default) film model gets wrong, as an identification might:
#: permittivity 5 % higher (5 % more electrostatic force per V², Eq. 13), creep fraction
#: 0.06 instead of 0.04 (Figs. 10-11), amplifier offset C11 230 V instead of 210 V (Eq. 12).
MISMATCH = DEFAULT_PARAMETERS.replace(
    relative_permittivity=DEFAULT_PARAMETERS.relative_permittivity * 1.05,
    electrostatic_creep_fraction=0.06, amplifier_offset_c11_v=230.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--noise-free-only', action='store_true', help='skip the noisy case')
    parser.add_argument('--hold-s', type=float, default=HOLD_S, help='length of the last level\'s hold [s]')
    args = parser.parse_args()
    cases = [('noise-free load cell', DEFAULT_PARAMETERS.replace(load_cell_noise_rms_v=0.0))]
    if not args.noise_free_only:
        cases.append(('default load-cell noise (6.7 mN rms, seed 0)', DEFAULT_PARAMETERS))
        cases.append(('load-cell noise, plant unlike the laws\' model (eps_r +5 %, creep 0.06, '
                      'C11 230 V)', MISMATCH))
    for title, params in cases:
        figures = compare_laws(params=params, seed=0, hold_s=args.hold_s)
        print(format_table(figures, title))
        print(format_verdicts(figures))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
