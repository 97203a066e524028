"""``identify``: fit the film model to a recorded open-loop voltage ramp (:mod:`.identification`).

Usage::

    identify BAG [-o film.yaml] [--base plant.yaml] [--fit-prony]

Reads ``/load_cell/wrench``, ``/hv_amplifier/voltage`` and, for the amplifier's C10 and
C11, ``/hv_amplifier/command`` from BAG (a bag of the demo or of ``ros2 bag record``),
prints the identified values and the fit's max and RMS error, and writes them, over the
base parameter file (default: the simulator's documented defaults), as a parameter file in
the ``deap_sim`` ``config/plant.yaml`` format, usable as the plant's ``--params-file`` and
the controller's ``film_params_file``.

A damaged bag is identified from what is readable; each damaged part is one line
``identify: warning: FILE: byte N: what is wrong; what was skipped`` on stderr.

Exit status: 0 on success (also with warnings); 1 if the bag cannot be read or identified
(one line ``identify: error: ...``; nothing is written); 2 on bad usage.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from deap_model import DEFAULT_PARAMETERS, load_parameters_yaml

from .identification import IdentificationError, identify, write_plant_yaml
from .loader import load_for_cli


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='identify', description='Identify the DEAP film model (amplifier Eq. 12, '
                                'pre-tension, Eq. 13 coefficient, creep) from an open-loop voltage ramp bag.')
    p.add_argument('bag', type=Path, help='bag folder (or .mcap file) of an open-loop voltage ramp')
    p.add_argument('-o', '--output', type=Path, default=Path('film.yaml'), metavar='FILE',
                   help='parameter file to write (plant.yaml format; default film.yaml)')
    p.add_argument('--base', type=Path, metavar='FILE',
                   help='parameter file whose other values (geometry, Ogden shape, breakdown, load cell) the '
                        'result keeps (default: the simulator\'s defaults)')
    p.add_argument('--fit-prony', action='store_true',
                   help='also fit the shape of the Prony weights (time constants from the base file)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``identify`` console command."""
    args = _parser().parse_args(argv)
    err = sys.stderr
    try:
        base = load_parameters_yaml(args.base) if args.base else DEFAULT_PARAMETERS
    except (OSError, ValueError) as exc:
        print(f'identify: error: --base {args.base}: {exc}', file=err)
        return 1
    run = load_for_cli(args.bag, 'identify', err)
    if run is None:
        return 1
    try:
        result = identify(run, base, fit_prony=args.fit_prony)
    except IdentificationError as exc:
        print(f'identify: error: {exc}', file=err)
        return 1
    lines = result.summary_lines()
    print('\n'.join(lines))
    try:
        path = write_plant_yaml(args.output, result.params,
                                [f'Film model identified by `ros2 run deap_analysis identify` from {args.bag}',
                                 *lines])
    except OSError as exc:
        print(f'identify: error: cannot write {args.output}: {exc}', file=err)
        return 1
    print(f'wrote {path} (use as the plant\'s --params-file or the controller\'s film_params_file)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
