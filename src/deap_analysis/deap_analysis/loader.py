"""Turn a bag into numpy arrays, one :class:`Signal` per bench topic.

Every signal's time axis is the receive time (MCAP ``log_time``) in seconds from the
first message of the bag: one clock for all topics, so set point, force and voltage line
up however each topic stamps its messages. Header stamps, where a message has one, are
kept as the ``stamp_s`` column on the same time base.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from deap_bag.columnar import header_stamp_ns
from deap_bag.reader import BagError, BagReader, TopicColumns
from deap_bag.run_info import bench_topic_names

#: Roles loaded by :func:`load_run` and the column each one's main value goes to.
_MAIN_COLUMN = {
    'setpoint': ('data', 'setpoint_n'),
    'wrench': ('wrench.force.y', 'force_n'),
    'command': ('data', 'command_v'),
    'hv_voltage': ('data', 'voltage_v'),
}
_ROLES = ('setpoint', 'wrench', 'command', 'hv_voltage', 'controller_state', 'actuator_state')


@dataclass
class Signal:
    """Samples of one topic: times [s] from the start of the run and named columns."""

    t_s: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f'no column {name!r}; have {sorted(self.columns)}') from None

    def __len__(self) -> int:
        return len(self.t_s)

    @classmethod
    def empty(cls) -> Signal:
        return cls(np.empty(0, dtype=float), {})


@dataclass
class RunData:
    """One recorded run as arrays (see :func:`load_run`)."""

    path: Path
    start_ns: int
    complete: bool
    config: dict[str, Any] | None
    config_updates: list[tuple[float, dict[str, Any]]]
    setpoint: Signal  #: ``setpoint_n`` [N]
    force: Signal  #: ``force_n`` = wrench.force.y [N], ``stamp_s``, all wrench fields
    command: Signal  #: ``command_v``, V_sig at the amplifier input [V]
    hv_voltage: Signal  #: ``voltage_v``, HV monitor [V]
    controller: Signal  #: every ControllerState field (``setpoint_n``, ``command_v`` ...)
    actuator: Signal  #: every ActuatorState field (``voltage_v``, ``force_n`` ...)
    #: One line per damaged part of the bag (file, byte offset, what, what was skipped).
    damage: list[str] = field(default_factory=list)
    #: Other things to tell the user: an unusable metadata.yaml, topics rebuilt, a recovered bag's loss.
    warnings: list[str] = field(default_factory=list)
    #: The last receive time of the run [s] where the signals do not all reach it (a run of
    #: envelopes, :mod:`.run_stream`); None: the latest sample of the signals.
    end_s: float | None = None

    @property
    def duration_s(self) -> float:
        if self.end_s is not None:
            return self.end_s
        ends = [s.t_s[-1] for s in self._signals() if len(s)]
        return float(max(ends)) if ends else 0.0

    def _signals(self) -> list[Signal]:
        return [self.setpoint, self.force, self.command, self.hv_voltage, self.controller, self.actuator]

    @property
    def controller_type(self) -> str | None:
        """``pid`` or ``nonlinear``: from the configuration, else from /controller/state."""
        cfg = self.config or {}
        ctrl = cfg.get('controller')
        if isinstance(ctrl, Mapping) and isinstance(ctrl.get('type'), str):
            return ctrl['type']
        if isinstance(cfg.get('controller_type'), str):
            return cfg['controller_type']
        col = self.controller.columns.get('controller_type')
        if col is not None and len(col):
            return str(col[-1])
        return None

    @property
    def label(self) -> str:
        """Short name for tables and legends: controller type, else the bag's name."""
        name = self.path.name if self.path.is_dir() else self.path.stem
        ctrl = self.controller_type
        return f'{ctrl} ({name})' if ctrl else name


def _signal(cols: TopicColumns | None, start_ns: int, role: str) -> Signal:
    if cols is None or len(cols.log_time_ns) == 0:
        return Signal.empty()
    t_s = (cols.log_time_ns - start_ns) * 1e-9
    columns = dict(cols.fields)
    if role in _MAIN_COLUMN:
        src, dst = _MAIN_COLUMN[role]
        columns[dst] = columns[src]
    stamp_ns = header_stamp_ns(columns)
    if stamp_ns is not None:
        columns['stamp_s'] = (stamp_ns - start_ns) * 1e-9
    return Signal(t_s, columns)


def load_run(path: Path | str, topics: Mapping[str, str] | None = None) -> RunData:
    """Load a run's bench topics into arrays.

    Args:
        path: Bag folder or ``.mcap`` file (unfinished bags load up to their last chunk;
            damaged chunks are skipped and listed in ``damage``).
        topics: Topic name per role, overriding :data:`~deap_bag.schemas.BENCH_TOPICS` in
            the namespace the recorder ran in (roles: setpoint, wrench, command, hv_voltage,
            controller_state, actuator_state).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        deap_bag.BagError: ``path`` is not a bag.
        ValueError: ``topics`` names an unknown role.
    """
    if topics:
        bad = set(topics) - set(_ROLES)
        if bad:
            raise ValueError(f'topics has unknown roles {sorted(bad)}; roles are {list(_ROLES)}')
    with BagReader(path) as reader:
        names = bench_topic_names(reader.config, _ROLES)
        names.update(topics or {})
        cols = reader.read_columns(names.values())
        start_ns = reader.start_ns or 0
        updates = [((t - start_ns) * 1e-9, changes) for t, changes in reader.config_updates]
        run = RunData(
            path=Path(path),
            start_ns=start_ns,
            complete=reader.complete,
            config=reader.config,
            config_updates=updates,
            setpoint=_signal(cols.get(names['setpoint']), start_ns, 'setpoint'),
            force=_signal(cols.get(names['wrench']), start_ns, 'wrench'),
            command=_signal(cols.get(names['command']), start_ns, 'command'),
            hv_voltage=_signal(cols.get(names['hv_voltage']), start_ns, 'hv_voltage'),
            controller=_signal(cols.get(names['controller_state']), start_ns, 'controller_state'),
            actuator=_signal(cols.get(names['actuator_state']), start_ns, 'actuator_state'),
            damage=reader.damage_lines(),  # complete: read_columns read every chunk
            warnings=list(reader.warnings),
        )
    return run


def sample_and_hold(t_query_s: np.ndarray, t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Value of a zero-order-held signal at each query time (NaN before its first sample).

    The right resampling for commands and set points, which hold their last value.
    ``t_s`` must be sorted.
    """
    t_query_s = np.asarray(t_query_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(t_s) != len(values):
        raise ValueError(f't_s and values differ in length ({len(t_s)} vs {len(values)})')
    if len(t_s) == 0:
        return np.full(t_query_s.shape, np.nan)
    idx = np.searchsorted(t_s, t_query_s, side='right') - 1
    out = values[np.clip(idx, 0, None)]
    return np.where(idx >= 0, out, np.nan)


def load_for_cli(path: Path, prog: str, err: TextIO, load: Callable[[Path], RunData] = load_run,
                 passthrough: tuple[type[Exception], ...] = ()) -> RunData | None:
    """``load(path)`` for a command-line tool: None after one ``<prog>: error:`` line on
    ``err`` when the bag cannot be read; else the run, after one ``<prog>: warning:`` line
    on ``err`` per warning and damaged part (the part skipped and what it cost). Exceptions
    of the ``passthrough`` types are raised to the caller."""
    try:
        run = load(path)
    except passthrough:
        raise
    except FileNotFoundError:
        print(f'{prog}: error: {path} does not exist', file=err)
        return None
    except BagError as exc:
        print(f'{prog}: error: {exc}', file=err)
        return None
    except OSError as exc:
        print(f'{prog}: error: {exc.filename or path}: {exc.strerror or exc}', file=err)
        return None
    except Exception as exc:
        print(f'{prog}: error: {path} cannot be read ({type(exc).__name__}: {exc})', file=err)
        return None
    for line in run.warnings + run.damage:
        print(f'{prog}: warning: {line}', file=err)
    return run
