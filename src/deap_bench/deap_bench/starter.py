"""Start the simulated bench as ``ros2 run`` starts it, and always end what was started.

:class:`BenchStarter` is the one bench starter of the demo, the integration
tests (``tests/benchgraph.py``, ``tests/rosgraph.py``) and the benchmarks
(``bench/``). It holds a ``ROS_DOMAIN_ID`` (leased with
:class:`~deap_bench.processes.DomainLease` unless one is given) and a
:class:`~deap_bench.processes.ProcessGroup` on it: every node is resolved
through the ament index exactly as ``ros2 run`` resolves it, runs as its own
process in the project's DDS environment (:func:`~deap_bench.processes.ros_env`),
and is stopped when the starter closes -- SIGINT, then SIGTERM, then SIGKILL,
newest first, also on an exception or Ctrl-C.

:meth:`BenchStarter.start_bench` starts the simulated bench
(:data:`SIM_BENCH_NODES`, with ``force_controller`` and ``recorder`` when a
:class:`BenchConfig` asks for them) in one of its two arrangements:

* ``composed``: ``ros2 run deap_bench bench [--controller] [--recorder]``, every
  node in one process, each node's parameters as ``-p node:name:=value``
  (:func:`composed_params`);
* one process per node: ``ros2 run deap_sim plant``, ``ros2 run deap_driver
  load_cell``, ... (:data:`NODES`).

Any other node (an experiment, a player, a controller of its own) is
:meth:`BenchStarter.start_node` or :meth:`BenchStarter.run`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from deap_bench.processes import STOP_TIMEOUT_S, DomainLease, NodeProcess, ProcessGroup, ros_env


@dataclass(frozen=True)
class NodeSpec:
    """Where a node lives: ``ros2 run <package> <executable>``, or ``python -m <module>``."""

    package: str
    executable: str
    module: str


#: The nodes a bench run starts, by node name.
NODES: dict[str, NodeSpec] = {
    'plant': NodeSpec('deap_sim', 'plant', 'deap_sim.plant_node'),
    'load_cell': NodeSpec('deap_driver', 'load_cell', 'deap_driver.load_cell_node'),
    'hv_amplifier': NodeSpec('deap_driver', 'hv_amplifier', 'deap_driver.hv_amplifier_node'),
    'force_controller': NodeSpec('deap_control', 'force_controller', 'deap_control.controller_node'),
    'recorder': NodeSpec('deap_bench', 'recorder', 'deap_bench.recorder_node'),
    'experiment': NodeSpec('deap_bench', 'experiment', 'deap_bench.experiment_node'),
    'player': NodeSpec('deap_bench', 'player', 'deap_bench.player_node'),
}
#: The simulated bench: the plant and both drivers (``ros2 run deap_bench bench`` alone).
SIM_BENCH_NODES = ('plant', 'load_cell', 'hv_amplifier')


def controller_params_file() -> Path:
    """The controller's installed parameter file (``share/deap_control/config/force_controller.yaml``)."""
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('deap_control')) / 'config' / 'force_controller.yaml'


def composed_params(sections: Mapping[str, Mapping[str, Any] | None]) -> dict[str, Any]:
    """``{node: {name: value}}`` as the composed bench's ``-p node:name:=value`` parameters."""
    return {f'{node}:{name}': value for node, values in sections.items() for name, value in (values or {}).items()}


@dataclass
class NodeConfig:
    """How one node is started: its parameters, parameter file, CPU niceness and extra environment."""

    params: dict[str, Any] = field(default_factory=dict)
    params_file: Path | None = None
    nice: int = 0
    env: dict[str, str] | None = None


@dataclass
class BenchConfig:
    """Which simulated bench :meth:`BenchStarter.start_bench` starts, and how.

    ``nodes`` holds the :class:`NodeConfig` of any node of the bench by name
    (``plant``, ``load_cell``, ``hv_amplifier``, ``force_controller``,
    ``recorder``); a node without one starts with its own defaults. The
    composed bench takes at most one parameter file (the controller's).
    """

    composed: bool = True
    controller: bool = False
    recorder: bool = False
    nodes: dict[str, NodeConfig] = field(default_factory=dict)
    #: Hardware in the loop: ``ros2 run deap_bench hil`` (the firmware in simavr with the film,
    #: the drivers of ``bench --hardware`` on its ports) in place of the simulated bench; its HV
    #: driver is configured, never activated (``auto_activate`` is refused on a serial backend).
    hil: bool = False

    def node_names(self) -> tuple[str, ...]:
        """The bench's nodes in the order they start."""
        return (*SIM_BENCH_NODES, *(('force_controller',) if self.controller else ()),
                *(('recorder',) if self.recorder else ()))

    def config(self, node: str) -> NodeConfig:
        return self.nodes.get(node) or NodeConfig()


@dataclass
class Bench:
    """The processes of a started bench, by node name (composed: one process under every node)."""

    composed: bool
    processes: dict[str, NodeProcess]

    def __getitem__(self, node: str) -> NodeProcess:
        return self.processes[node]

    @property
    def distinct(self) -> list[NodeProcess]:
        """Each process once, in start order."""
        out: list[NodeProcess] = []
        for process in self.processes.values():
            if all(process is not p for p in out):
                out.append(process)
        return out


class BenchStarter:
    """A ``ROS_DOMAIN_ID`` and the processes started on it (see the module docstring).

    Use as a context manager, or call :meth:`close`. ``domain_id`` None leases
    a free id (:class:`DomainLease`; raises RuntimeError when none is free).
    Logs go to ``log_dir/NN-name.log`` (default a fresh folder under /tmp).
    Every process gets :func:`ros_env` of the domain as it is when the process
    starts, updated by its own ``env``.
    """

    def __init__(self, log_dir: str | Path | None = None, *, domain_id: int | None = None,
                 stop_timeout_s: float = STOP_TIMEOUT_S) -> None:
        self._lease = DomainLease() if domain_id is None else None
        self.domain_id = self._lease.domain_id if self._lease is not None else int(domain_id)
        folder = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix='deap_bench_logs_'))
        self.group = ProcessGroup(folder, env={}, stop_timeout_s=stop_timeout_s)

    @property
    def log_dir(self) -> Path:
        return self.group.log_dir

    @property
    def env(self) -> dict[str, str]:
        """The environment of a node process on this domain, now."""
        return ros_env(self.domain_id)

    @property
    def processes(self) -> list[NodeProcess]:
        """Every process started so far, in start order."""
        return self.group.processes

    # ------------------------------------------------------------ starting
    def start(self, argv: Sequence[str], *, name: str | None = None,
              env: Mapping[str, str] | None = None) -> NodeProcess:
        """Start any command on the domain (an ad-hoc peer, a profiled node)."""
        return self.group.start(argv, name=name, env={**self.env, **(env or {})})

    def run(self, package: str, executable: str, *args: str, params: Mapping[str, Any] | None = None,
            params_file: str | Path | None = None, remap: Mapping[str, str] | None = None,
            node_name: str | None = None, name: str | None = None,
            env: Mapping[str, str] | None = None, nice: int = 0) -> NodeProcess:
        """Start ``ros2 run package executable args --ros-args ...`` (:meth:`ProcessGroup.run`)."""
        return self.group.run(package, executable, *args, params=params, params_file=params_file,
                              remap=remap, node_name=node_name, name=name, env={**self.env, **(env or {})},
                              nice=nice)

    def start_node(self, node: str, config: NodeConfig | None = None, *, name: str | None = None) -> NodeProcess:
        """Start node ``node`` of :data:`NODES` as its own process; ``name`` names its log."""
        spec = NODES[node]
        config = config or NodeConfig()
        return self.run(spec.package, spec.executable, params=config.params or None,
                        params_file=config.params_file, name=name, env=config.env, nice=config.nice)

    def start_bench(self, config: BenchConfig) -> Bench:
        """Start the simulated bench of ``config`` (composed, or one process per node).

        Raises:
            ValueError: the composed bench is given more than one parameter file.
        """
        nodes = config.node_names()
        if config.hil and not config.composed:
            raise ValueError('the hardware-in-the-loop bench is one process (composed)')
        if not config.composed:
            return Bench(False, {node: self.start_node(node, config.config(node)) for node in nodes})
        files = [f for node in nodes if (f := config.config(node).params_file) is not None]
        if len(files) > 1:
            raise ValueError(f'the composed bench takes one parameter file, got {len(files)}')
        args = (['--controller'] if config.controller else []) + (['--recorder'] if config.recorder else [])
        if config.hil:
            args += ['--link-dir', str(self.log_dir / 'board')]
        process = self.run('deap_bench', 'hil' if config.hil else 'bench', *args,
                           params=composed_params({node: config.config(node).params for node in nodes}),
                           params_file=files[0] if files else None)
        return Bench(True, {node: process for node in nodes})

    # ------------------------------------------------------------ watching and stopping
    def check_alive(self, processes: Iterable[NodeProcess] | None = None) -> None:
        """Raise RuntimeError with the log tail of the first of ``processes`` (default all) that exited."""
        for process in self.processes if processes is None else processes:
            if not process.alive():
                raise RuntimeError(f'{process.name} exited with code {process.returncode}; '
                                   f'its log {process.log_path} ends with:\n{process.tail(15)}')

    def stop(self, process: NodeProcess, timeout_s: float | None = None) -> int:
        """Stop one process (SIGINT, SIGTERM, SIGKILL; :meth:`NodeProcess.stop`); its exit code."""
        return self.group.stop(process, timeout_s)

    def stop_all(self, timeout_s: float | None = None) -> dict[str, int]:
        """Stop every process, newest first; ``{name (pid): exit code}`` (:meth:`ProcessGroup.stop_all`)."""
        return self.group.stop_all(timeout_s)

    def release(self) -> None:
        """Give the leased ``ROS_DOMAIN_ID`` back (nothing if it was given)."""
        if self._lease is not None:
            self._lease.release()

    def close(self) -> None:
        """Stop every process, then release the domain."""
        try:
            self.stop_all()
        finally:
            self.release()

    def __enter__(self) -> BenchStarter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def domain_from_environment(environ: Mapping[str, str] | None = None) -> int | None:
    """``ROS_DOMAIN_ID`` of the environment, or None if unset (then a starter leases one).

    Raises:
        ValueError: it is set but not an integer.
    """
    text = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return None
    if not text.isdigit():
        raise ValueError(f'ROS_DOMAIN_ID must be an integer, got {text!r}')
    return int(text)


__all__ = ['Bench', 'BenchConfig', 'BenchStarter', 'NODES', 'NodeConfig', 'NodeSpec', 'SIM_BENCH_NODES',
           'composed_params', 'controller_params_file', 'domain_from_environment']
