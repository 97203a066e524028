"""The run's configuration as MCAP Metadata records (a name and a string-to-string map).

A run's configuration is a nested mapping (controller type and gains, model parameters,
set-point profile, software version and git revision). MCAP metadata maps hold strings
only, so a configuration is stored twice in one record:

* flattened, one entry per leaf, keys joined with ``.`` (``controller.kp``) and values as
  text (strings as they are, everything else as JSON: ``0.5``, ``true``, ``[1, 2]``), which
  is what Foxglove's metadata panel and ``mcap info`` show a reader;
* whole, as JSON under the key ``__json__``, which is what :func:`config_from_record`
  reads back, types intact.

Later changes (a gain set live with ``ros2 param set``) are separate records named
:data:`CONFIG_UPDATE_RECORD` that add the bench time of the change under
``__log_time_ns__``. (MCAP metadata records carry no time of their own. The
``/parameter_events`` topic is recorded as well and is the authoritative log of parameter
changes.)
"""

from __future__ import annotations

import json
import math
import platform
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: Name of the record holding the configuration at the start of the run.
CONFIG_RECORD = 'deap_bench.config'
#: Name of each record holding a later change of the configuration.
CONFIG_UPDATE_RECORD = 'deap_bench.config_update'
#: Name of the record describing the recorder (library versions, flush policy).
RECORDING_RECORD = 'deap_bench.recording'
JSON_KEY = '__json__'
LOG_TIME_KEY = '__log_time_ns__'


def _json_default(value: Any) -> Any:
    """Make numpy scalars, paths and the like JSON-serialisable."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    return str(value)


def _text(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # 'nan', 'inf'
    return json.dumps(value, default=_json_default)


def flatten_config(config: Mapping[str, Any], prefix: str = '') -> dict[str, str]:
    """Flatten a nested mapping into ``{'a.b': 'text'}``; values rendered as text.

    Raises:
        ValueError: A key is not a string or contains no characters.
    """
    flat: dict[str, str] = {}
    for key, value in config.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f'config keys must be non-empty strings, got {key!r}')
        full = f'{prefix}{key}'
        if isinstance(value, Mapping) and value:
            flat.update(flatten_config(value, full + '.'))
        else:
            flat[full] = _text(value if not isinstance(value, Mapping) else {})
    return flat


def config_record(config: Mapping[str, Any]) -> dict[str, str]:
    """The string map of a configuration record (flattened entries plus ``__json__``)."""
    if not isinstance(config, Mapping):
        raise ValueError(f'config must be a mapping, got {type(config).__name__}')
    data = flatten_config(config)
    data[JSON_KEY] = json.dumps(config, default=_json_default, sort_keys=True)
    return data


def config_update_record(changes: Mapping[str, Any], log_time_ns: int) -> dict[str, str]:
    """The string map of a configuration-change record at bench time ``log_time_ns``."""
    if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int) or log_time_ns < 0:
        raise ValueError(f'log_time_ns must be a non-negative integer, got {log_time_ns!r}')
    data = config_record(changes)
    data[LOG_TIME_KEY] = str(log_time_ns)
    return data


def _unflatten(flat: Mapping[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, text in flat.items():
        if key.startswith('__'):
            continue
        try:
            value: Any = json.loads(text)
        except ValueError:
            value = text
        node = out
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def config_from_record(data: Mapping[str, str]) -> dict[str, Any]:
    """Read a configuration back from a record's string map (``__json__`` if present)."""
    if JSON_KEY in data:
        return json.loads(data[JSON_KEY])
    return _unflatten(data)


def git_revision(path: Path | str | None = None) -> str | None:
    """Return ``git describe --always --dirty`` of the checkout holding ``path``, or None."""
    cwd = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ['git', 'describe', '--always', '--dirty', '--abbrev=12'],
            cwd=cwd, capture_output=True, text=True, timeout=5, check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    rev = out.stdout.strip()
    return rev if out.returncode == 0 and rev else None


def software_provenance() -> dict[str, str]:
    """Versions of what wrote the bag: deap_bench, mcap, rosbags, Python, git revision."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(dist: str) -> str:
        try:
            return version(dist)
        except PackageNotFoundError:
            return 'unknown'

    info = {
        'deap_bench_version': ver('deap_bench'),
        'mcap_version': ver('mcap'),
        'rosbags_version': ver('rosbags'),
        'python_version': platform.python_version(),
    }
    rev = git_revision()
    if rev:
        info['git_revision'] = rev
    return info
