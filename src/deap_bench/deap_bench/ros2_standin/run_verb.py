"""``ros2 run PKG EXE [ARGS]``: ``<prefix>/lib/PKG/EXE`` through the ament index, as ros2run finds it.

The executable replaces this process (``execv``), so a signal sent to what was started
reaches the node itself; ros2run starts it as a child and forwards the signals.
"""

from __future__ import annotations

import os

from ament_index_python.packages import PackageNotFoundError, get_package_prefix


def executable_path(package: str, executable: str) -> str:
    """The executable's path.

    Raises:
        RuntimeError: ros2run's message for a package or an executable that is not there.
    """
    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise RuntimeError(f"Package '{package}' not found") from None
    path = os.path.join(prefix, 'lib', package, executable)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise RuntimeError('No executable found')
    return path


def run(package: str, executable: str, argv: list[str]) -> str:
    """Execute the package's executable with ``argv``; the error message if it cannot be."""
    try:
        path = executable_path(package, executable)
    except RuntimeError as exc:
        return str(exc)
    os.execv(path, [path, *argv])
    return 'not reached'
