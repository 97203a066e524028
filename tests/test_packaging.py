"""A real bench builds its drivers and controller without the simulator or the bench tools.

``deap_driver`` depends on ``deap_common`` (the node plumbing) and
``deap_control`` on ``deap_model`` (the film physics), neither on
``deap_sim`` nor on ``deap_bench``: a lab that builds ``--packages-up-to
deap_control deap_driver`` gets deap_msgs, deap_common, deap_model,
deap_control and deap_driver, and the nodes import with no trace of the
simulator on the path.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'src'
WORKSPACE_INSTALL = REPO / 'ros2_ws' / 'install'
SITE = Path('lib') / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages'
COLCON = shutil.which('colcon')

pytestmark = pytest.mark.skipif(COLCON is None, reason='colcon is not on PATH (run through scripts/in-env)')


OURS = tuple(sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file()))


def _holds_ours(entry: str) -> bool:
    """Whether a search-path entry belongs to a workspace of this project's packages.

    That is this clone's ``ros2_ws`` and any other one sourced before it as an underlay
    (another checkout's ``scripts/env.sh``): a prefix ``install/deap_x``, a site or build
    folder holding ``deap_x`` or ``deap-x.egg-link``, a merged install indexing ``deap_x``.
    """
    path = Path(entry)
    if any(part in OURS for part in path.parts):
        return True
    names = {n.replace('-', '_').split('.')[0] for n in _listing(path)}
    index = _listing(path / 'share' / 'ament_index' / 'resource_index' / 'packages')
    return bool(names.intersection(OURS) or index.intersection(OURS))


def _listing(path: Path) -> set[str]:
    try:
        return {p.name for p in path.iterdir()}
    except OSError:
        return set()


def _clean_env() -> dict[str, str]:
    """This environment without any workspace of ours: only the ROS prefix (the venv,
    or /opt/ros/jazzy) and the user's other paths stay."""
    env = dict(os.environ)
    for var in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'LD_LIBRARY_PATH'):
        kept = [p for p in env.get(var, '').split(os.pathsep) if p and not _holds_ours(p)]
        env[var] = os.pathsep.join(kept)
    return env


def _colcon(args: list[str], cwd: Path, timeout_s: float = 300.0) -> str:
    done = subprocess.run([COLCON, '--log-base', str(cwd / 'log'), *args], cwd=cwd, env=_clean_env(),
                          capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def test_the_drivers_and_the_controller_need_neither_the_simulator_nor_the_bench(tmp_path):
    names = _colcon(['list', '--base-paths', str(SRC), '--packages-up-to', 'deap_driver', '--names-only'],
                    tmp_path).split()
    assert sorted(names) == ['deap_common', 'deap_driver', 'deap_msgs']
    names = _colcon(['list', '--base-paths', str(SRC), '--packages-up-to', 'deap_control', 'deap_driver',
                     '--names-only'], tmp_path).split()
    assert sorted(names) == ['deap_common', 'deap_control', 'deap_driver', 'deap_model', 'deap_msgs']


def test_the_drivers_and_the_controller_build_and_import_in_a_scratch_workspace_without_deap_sim(tmp_path):
    # deap_msgs, the interface package (it depends on no package of ours), is the one the
    # workspace built, linked in as built: its rosidl build would take most of a minute
    msgs_prefix = WORKSPACE_INSTALL / 'deap_msgs'
    assert (msgs_prefix / SITE / 'deap_msgs').is_dir(), 'build the workspace first (scripts/setup.sh)'
    install = tmp_path / 'install'
    install.mkdir()
    (install / 'deap_msgs').symlink_to(msgs_prefix, target_is_directory=True)
    out = _colcon(['build', '--base-paths', str(SRC), '--build-base', 'build', '--install-base', 'install',
                   '--packages-up-to', 'deap_control', 'deap_driver', '--packages-skip', 'deap_msgs',
                   '--event-handlers', 'console_cohesion-', 'summary-', 'status-'], tmp_path)
    built = sorted(p.name for p in install.iterdir() if p.is_dir() and not p.is_symlink())
    assert built == ['deap_common', 'deap_control', 'deap_driver', 'deap_model'], out
    for pkg, exe in (('deap_driver', 'load_cell'), ('deap_driver', 'hv_amplifier'),
                     ('deap_control', 'force_controller')):  # where `ros2 run PKG EXE` looks
        assert os.access(install / pkg / 'lib' / pkg / exe, os.X_OK), exe

    env = _clean_env()
    prefixes = [install / name for name in built] + [msgs_prefix]
    env['PYTHONPATH'] = os.pathsep.join([*(str(p / SITE) for p in prefixes), env['PYTHONPATH']]).strip(os.pathsep)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([*(str(p) for p in prefixes), sysconfig.get_paths()['data']])
    probe = (
        'import importlib.util, sys\n'
        'for name in ("deap_sim", "deap_bench", "deap_bag", "deap_analysis"):\n'
        '    assert importlib.util.find_spec(name) is None, f"{name} is importable"\n'
        'import deap_control, deap_control.controller_node, deap_control.laws.registry\n'
        'import deap_driver.load_cell_node, deap_driver.hv_amplifier_node\n'
        'import deap_driver.backends.sim, deap_driver.backends.serial_load_cell, '
        'deap_driver.backends.serial_amplifier\n'
        'from deap_control.laws.registry import LawRegistry\n'
        'print(sorted(LawRegistry.discover().names))\n'
        'from ament_index_python.packages import get_package_prefix\n'
        'assert "deap_sim" not in sys.modules\n'
        'print(get_package_prefix("deap_driver"))\n'
    )
    done = subprocess.run([sys.executable, '-c', probe], env=env, capture_output=True, text=True, timeout=60.0)
    assert done.returncode == 0, done.stderr
    laws, prefix = done.stdout.strip().splitlines()[-2:]
    assert prefix == str(install / 'deap_driver')
    assert laws == "['creep_compensated', 'feedforward', 'nonlinear', 'pid']"
