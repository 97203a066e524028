"""``scripts/env.sh`` on both install paths, in a scratch copy of the repository with a stand-in
ROS 2 prefix (``DEAP_ROS_PREFIX``: a ``setup.bash`` that sets ``ROS_DISTRO`` and notes that it
ran). Every shell starts from an empty environment (``env -i``), as a new terminal would.

- The PyPI path: ``.venv`` made by setup (no system site packages) is the ROS prefix.
- The apt path: no ``.venv``, or one made with ``--system-site-packages`` for what Debian lacks;
  ROS 2 is sourced from the prefix unless a shell has sourced one already.
- Both: the project's DDS profile, and ``bin/`` (the ``ros2run`` and ``ros2param`` aliases) on
  ``PATH``; ``bin/standin`` (the ``ros2`` stand-in) only where no ``ros2`` is found, as on the
  PyPI path (the stand-in prefix's ``setup.bash`` puts a ``ros2`` on ``PATH``, as Jazzy's does).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHOW = ('ROS_DISTRO', 'VIRTUAL_ENV', 'AMENT_PREFIX_PATH', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'PATH',
        'RMW_IMPLEMENTATION')


@pytest.fixture
def scratch(tmp_path) -> tuple[Path, Path]:
    """(a repository with scripts/env.sh and no .venv, a ROS prefix)."""
    repo = tmp_path / 'repo'
    (repo / 'scripts').mkdir(parents=True)
    shutil.copy(REPO / 'scripts' / 'env.sh', repo / 'scripts' / 'env.sh')
    (repo / 'src' / 'deap_bench' / 'config' / 'dds').mkdir(parents=True)
    ros = tmp_path / 'ros'
    (ros / 'bin').mkdir(parents=True)
    (ros / 'bin' / 'ros2').write_text('#!/bin/sh\n')
    (ros / 'bin' / 'ros2').chmod(0o755)
    (ros / 'setup.bash').write_text(f'export ROS_DISTRO=jazzy\nexport AMENT_PREFIX_PATH={ros}\n'
                                    f'export PATH={ros}/bin:$PATH\n'
                                    f'echo sourced >> {tmp_path}/ros-sourced\n')
    return repo, ros


def venv(repo: Path, system_site: bool) -> Path:
    bin_dir = repo / '.venv' / 'bin'
    bin_dir.mkdir(parents=True)
    (bin_dir / 'python').write_text('#!/bin/sh\n')
    (bin_dir / 'python').chmod(0o755)
    (repo / '.venv' / 'pyvenv.cfg').write_text(
        f'home = /usr/bin\ninclude-system-site-packages = {"true" if system_site else "false"}\n')
    return repo / '.venv'


def shell(repo: Path, ros: Path, before: str = '', **env: str) -> tuple[int, dict[str, str], str]:
    """Source env.sh in a new `set -eu` bash; (exit status, the variables of SHOW, stderr)."""
    script = (f'set -eu\n{before}\nsource {repo}/scripts/env.sh\n'
              + ''.join(f'echo "{name}=${{{name}-<unset>}}"\n' for name in SHOW))
    variables = {'HOME': str(repo.parent), 'PATH': '/usr/bin:/bin', 'DEAP_ROS_PREFIX': str(ros), **env}
    run = subprocess.run(['env', '-i', *(f'{k}={v}' for k, v in variables.items()), 'bash', '-c', script],
                         capture_output=True, text=True, timeout=30)
    values = dict(line.split('=', 1) for line in run.stdout.splitlines() if '=' in line)
    return run.returncode, values, run.stderr


def test_the_apt_path_without_a_venv_sources_jazzy_and_keeps_the_profile(scratch):
    repo, ros = scratch
    code, values, err = shell(repo, ros)
    assert code == 0, err
    assert values['ROS_DISTRO'] == 'jazzy' and values['AMENT_PREFIX_PATH'] == str(ros)
    assert values['VIRTUAL_ENV'] == '<unset>'
    assert values['FASTRTPS_DEFAULT_PROFILES_FILE'] == f'{repo}/src/deap_bench/config/dds/fastdds_localhost.xml'
    assert values['PATH'].split(':')[0] == f'{repo}/bin' and values['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert 'colcon build' in err   # the workspace is not built yet, and the line says how on this path


def test_a_shell_that_sourced_ros_already_is_not_sourced_again(scratch):
    repo, ros = scratch
    code, values, err = shell(repo, ros, before='export ROS_DISTRO=jazzy')
    assert code == 0, err
    assert not (repo.parent / 'ros-sourced').exists() and values['AMENT_PREFIX_PATH'] == '<unset>'


def test_the_apt_path_with_a_system_site_venv_puts_it_first(scratch):
    repo, ros = scratch
    env_dir = venv(repo, system_site=True)
    code, values, err = shell(repo, ros)
    assert code == 0, err
    assert values['ROS_DISTRO'] == 'jazzy' and values['VIRTUAL_ENV'] == str(env_dir)
    assert values['PATH'].split(':')[:2] == [f'{repo}/bin', f'{env_dir}/bin']
    assert str(env_dir) not in values['AMENT_PREFIX_PATH']   # not a ROS prefix on this path


def test_the_pypi_path_is_the_venv_and_sources_no_ros(scratch):
    repo, ros = scratch
    env_dir = venv(repo, system_site=False)
    code, values, err = shell(repo, ros)
    assert code == 0, err
    assert values['ROS_DISTRO'] == '<unset>' and not (repo.parent / 'ros-sourced').exists()
    assert values['AMENT_PREFIX_PATH'] == str(env_dir) and values['VIRTUAL_ENV'] == str(env_dir)
    # no ros2 on PATH: the stand-in goes first, then the aliases, then the venv
    assert values['PATH'].split(':')[:3] == [f'{repo}/bin/standin', f'{repo}/bin', f'{env_dir}/bin']


def test_neither_path_is_one_line_and_status_1(scratch, tmp_path):
    repo, _ros = scratch
    code, _values, err = shell(repo, tmp_path / 'no-ros')
    assert code == 1
    assert err.count('\n') == 1 and 'run scripts/setup.sh' in err and 'apt' in err, err
