"""Executables of deap_bench that moved to another package, kept for one release.

``ros2 run deap_bench analyze`` and ``ros2 run deap_bench identify`` run
``deap_analysis``'s tools of the same name after one line on stderr that
names the new command (CHANGELOG.md, 0.2.0). They go in the release after.
"""

from __future__ import annotations

import sys


def _moved(old: str, new: str) -> None:
    sys.stderr.write(f'note: `ros2 run deap_bench {old}` is deprecated; use `ros2 run {new}`\n')


def analyze(argv: list[str] | None = None) -> int:
    """``ros2 run deap_bench analyze``: :func:`deap_analysis.cli.main`."""
    from deap_analysis.cli import main
    _moved('analyze', 'deap_analysis analyze')
    return main(argv)


def identify(argv: list[str] | None = None) -> int:
    """``ros2 run deap_bench identify``: :func:`deap_analysis.identify_cli.main`."""
    from deap_analysis.identify_cli import main
    _moved('identify', 'deap_analysis identify')
    return main(argv)
