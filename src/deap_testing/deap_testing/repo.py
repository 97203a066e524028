"""Where the repository's files are, for tests that read configuration, firmware or docs."""

from __future__ import annotations

from pathlib import Path

#: The repository's root (the workspace installs this package as links to its source).
REPO = Path(__file__).resolve().parents[3]
SRC = REPO / 'src'


def config_file(package: str, name: str) -> Path:
    """``src/<package>/config/<name>``: a package's shipped configuration."""
    return SRC / package / 'config' / name
