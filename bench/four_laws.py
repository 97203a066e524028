#!/usr/bin/env python3
"""The four control laws on the same staircase 4.3 -> 2.5 N, offline, in one table.

Not a test. Prints ``deap_analysis.law_comparison.report_section()``: the laws on
the default plant with and without the load cell's noise (seed 0), and on a
plant that differs from the film model the laws use
(``deap_analysis.law_comparison.MISMATCHED_PLANT``); per case, in Markdown, the
per-level table, the per-law summary with the one-minute hold, and the
verdict on each target. About 20 s of CPU per case.

Usage:
    scripts/in-env python bench/four_laws.py [--noise-free-only] [--hold-s S]
"""

from __future__ import annotations

import argparse

from deap_analysis.law_comparison import CASES, HOLD_S, report_section


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--noise-free-only', action='store_true', help='only the first case')
    parser.add_argument('--hold-s', type=float, default=HOLD_S, help='length of the last level\'s hold [s]')
    args = parser.parse_args()
    print(report_section(CASES[:1] if args.noise_free_only else CASES, hold_s=args.hold_s))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
