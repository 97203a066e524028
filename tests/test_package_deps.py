"""Every package.xml declares what its package imports, with keys rosdep can resolve.

For each package under ``src/``, the modules its Python code imports (found with :mod:`ast`,
the package's own ``test/`` folder included as test dependencies) must be declared in its
``package.xml``: another package of this project or a ROS package by its name, a third-party
library by its rosdep key (:data:`KEYS`). Every key is either one that rosdistro defines
(:data:`ROSDISTRO_KEYS`, read from ros/rosdistro ``rosdep/python.yaml`` at 8468e88,
2026-08-22) or one of the project's own rules in ``rosdep/deap_bench.yaml``, which defines
each of them for Debian and Ubuntu. The apt path's instructions in docs/bench-by-hand.md skip
exactly the pip keys and install exactly their pip packages (and colcon), pinned by
``requirements.txt``.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'src'
RULES = REPO / 'rosdep' / 'deap_bench.yaml'
PACKAGES = sorted(p.parent.name for p in SRC.glob('*/package.xml'))

#: Third-party import name -> rosdep key.
KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'matplotlib': 'python3-matplotlib',
    'yaml': 'python3-yaml', 'serial': 'python3-serial', 'pandas': 'python3-pandas',
    'zstandard': 'python3-zstandard', 'lz4': 'python3-lz4', 'rosbags': 'python3-rosbags-pip',
    'mcap': 'python3-mcap-pip', 'pyarrow': 'python3-pyarrow-pip', 'dask': 'python3-dask-pip',
    'distributed': 'python3-distributed-pip', 'foxglove': 'python3-foxglove-sdk-pip',
    'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
}
#: Keys of :data:`KEYS` (and bokeh, the dashboard's) that ros/rosdistro defines.
ROSDISTRO_KEYS = {'python3-numpy', 'python3-scipy', 'python3-matplotlib', 'python3-yaml', 'python3-serial',
                  'python3-pandas', 'python3-rosbags-pip', 'python3-pytest', 'python3-hypothesis',
                  'python3-bokeh-pip'}
#: The test-support package, on top of the packages whose tests use it: declaring it there would
#: close a cycle (deap_testing depends on deap_sim), and colcon could not order the workspace.
TEST_SUPPORT = {'deap_testing'}
#: ROS packages imported by their own names (their rosdep keys).
ROS = {'rclpy', 'std_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rcl_interfaces', 'std_srvs', 'lifecycle_msgs',
       'builtin_interfaces', 'rosgraph_msgs', 'ament_index_python', 'ament_cmake', 'rosidl_default_generators',
       'rosidl_default_runtime', 'launch', 'launch_ros'}


def imported(folder: Path) -> set[str]:
    """Top-level names of the absolute imports in the ``.py`` files under ``folder``, but for the
    modules ``folder`` holds itself (a test folder's helpers)."""
    names: set[str] = set()
    for path in folder.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names - {p.stem for p in folder.rglob('*.py')} - {p.name for p in folder.rglob('*') if p.is_dir()}


def needed(names: set[str], package: str) -> set[str]:
    """The keys ``names`` need (the standard library and the package itself need none)."""
    keys = set()
    for name in names - set(sys.stdlib_module_names) - {package, '__future__'}:
        if name in PACKAGES or name in ROS:
            keys.add(name)
        else:
            assert name in KEYS, f'{package} imports {name}: give it a rosdep key in KEYS'
            keys.add(KEYS[name])
    return keys


def declared(package: str) -> dict[str, set[str]]:
    root = ET.parse(SRC / package / 'package.xml').getroot()
    tags = {'exec': ('exec_depend', 'depend'), 'test': ('test_depend', 'depend', 'exec_depend')}
    return {kind: {e.text.strip() for tag in wanted for e in root.iter(tag)} for kind, wanted in tags.items()}


@pytest.mark.parametrize('package', PACKAGES)
def test_the_package_declares_what_it_imports(package):
    folder = SRC / package
    code = needed(imported(folder / package), package) if (folder / package).is_dir() else set()
    tests = needed(imported(folder / 'test'), package) - TEST_SUPPORT if (folder / 'test').is_dir() else set()
    have = declared(package)
    assert code <= have['exec'], f'{package}/package.xml lacks exec_depend {sorted(code - have["exec"])}'
    assert tests <= have['test'], f'{package}/package.xml lacks test_depend {sorted(tests - have["test"])}'


def rules() -> dict:
    return yaml.safe_load(RULES.read_text())


def test_every_key_is_rosdistros_or_the_projects_own_for_debian_and_ubuntu():
    own = rules()
    keys = {k for p in PACKAGES for kind in declared(p).values() for k in kind} - set(PACKAGES) - ROS
    assert keys <= ROSDISTRO_KEYS | set(own), sorted(keys - ROSDISTRO_KEYS - set(own))
    assert not set(own) & ROSDISTRO_KEYS, 'a rule of ours would shadow rosdistro'
    for key, rule in own.items():
        assert set(rule) >= {'debian', 'ubuntu'}, key
        assert key.endswith('-pip') == all('pip' in rule[os_] for os_ in ('debian', 'ubuntu')), key


def pip_keys() -> dict[str, str]:
    """The pip keys the packages declare -> their pip package."""
    own = rules()
    upstream = {'python3-rosbags-pip': 'rosbags', 'python3-bokeh-pip': 'bokeh'}
    keys = {k for p in PACKAGES for kind in declared(p).values() for k in kind if k.endswith('-pip')}
    return {k: own[k]['ubuntu']['pip']['packages'][0] if k in own else upstream[k] for k in keys}


def test_the_apt_instructions_skip_the_pip_keys_and_pin_their_packages():
    page = (REPO / 'docs' / 'bench-by-hand.md').read_text()
    skipped = re.search(r'--skip-keys "([^"]+)"', page)
    assert skipped, 'docs/bench-by-hand.md: no rosdep install --skip-keys line'
    keys = pip_keys()
    assert set(skipped.group(1).split()) == set(keys)
    grep = re.search(r"grep -E '\^\(([^)]+)\)==' requirements\.txt", page)
    assert grep, 'docs/bench-by-hand.md: no pinned pip line for the venv'
    # and colcon, so that the nodes' scripts run on the venv's python
    assert set(grep.group(1).split('|')) == set(keys.values()) | {'colcon-common-extensions'}
    pinned = {line.split('==')[0] for line in (REPO / 'requirements.txt').read_text().splitlines() if '==' in line}
    assert set(keys.values()) <= pinned


def test_the_declared_dependencies_have_no_cycle():
    """What colcon orders the workspace by: every dependency of every kind between our packages."""
    edges = {p: {k for kind in declared(p).values() for k in kind} & set(PACKAGES) - {p} for p in PACKAGES}
    done: set[str] = set()
    while len(done) < len(PACKAGES):
        ready = {p for p in PACKAGES if p not in done and edges[p] <= done}
        assert ready, f'a cycle among {sorted(set(PACKAGES) - done)}'
        done |= ready
