"""Start and stop ROS node processes the way ``ros2 run`` does (pure Python, no rclpy).

The demo, the integration tests and the benchmarks run every node as a process
of its own (through :class:`deap_bench.starter.BenchStarter`), so that the graph
is the one a user gets with ``ros2 run`` in separate terminals:

* :func:`resolve_executable` finds ``<prefix>/lib/<pkg>/<exe>`` through the ament
  index (``ament_index_python``), exactly what ``ros2 run <pkg> <exe>`` executes;
  :func:`ros_args` builds the ``--ros-args`` part (``-p``, ``--params-file``,
  ``-r``).
* :class:`NodeProcess` is one started process: in a session of its own (a
  Ctrl-C in the terminal reaches only the parent, which stops its children in
  order), its output in a log file, and :meth:`NodeProcess.stop`, which always
  ends it: SIGINT (the nodes' clean shutdown, the HV driver ramping to 0 V), then
  SIGTERM, then SIGKILL to its whole process group, each after a timeout. Should
  the parent itself be killed (SIGKILL, a crash), the kernel sends each child
  SIGTERM (its parent-death signal, set with util-linux ``setpriv`` where it
  exists), so that no node outlives the run that started it.
* :class:`ProcessGroup` owns the processes of one run and stops them all, newest
  first, when its ``with`` block ends -- normally, on an exception or on Ctrl-C
  (a second Ctrl-C during the stop is deferred until every process has ended).
* :class:`DomainLease` hands out a ``ROS_DOMAIN_ID`` no other cooperating run on
  this machine holds (a file lock per id); :func:`ros_env` is the environment of
  a node process on a domain, with the project's DDS settings (:func:`dds_env`).

The DDS settings are the project's own, one Fast DDS profile per mode in
``share/deap_bench/config/dds/`` (``DEAP_DDS``, default ``localhost``):

* ``localhost``: ``fastdds_localhost.xml``, UDP on 127.0.0.1 only, shared memory
  off, unicast discovery on this machine, with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` so that rmw_fastrtps applies
  the profile as it is (``LOCALHOST`` would add its own shared-memory transport,
  the cause of the bench's 0.33 s stalls; docs/dds.md).
* ``network``: ``fastdds_network.xml``, UDP on every interface, shared memory off,
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (plus ``ROS_STATIC_PEERS`` if set), for a
  bench spread over several hosts.
* ``user``: nothing is set; the user's own ``FASTRTPS_DEFAULT_PROFILES_FILE`` and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE`` apply. A ``FASTRTPS_DEFAULT_PROFILES_FILE`` set
  to a file that is not one of the project's means ``user`` too.

``scripts/env.sh`` applies the same rules to a shell.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

#: ROS_DOMAIN_IDs handed out by :class:`DomainLease`: 0 is everyone's default,
#: and ids above 232 make Fast DDS fail on Linux (port range).
DOMAIN_IDS = range(1, 233)
#: Folder of the per-domain lock files (shared with the test suite's leases).
LOCK_DIR = Path(os.environ.get('DEAP_DOMAIN_LOCK_DIR')
                or os.environ.get('DEAP_TEST_LOCK_DIR', '/tmp/deap-bench-domains'))

#: Default time each stop stage (SIGINT, SIGTERM) waits before escalating [s].
STOP_TIMEOUT_S = 5.0

#: DEAP_DDS mode -> (Fast DDS profile in share/deap_bench/config/dds, ROS_AUTOMATIC_DISCOVERY_RANGE).
DDS_MODES = {
    'localhost': ('fastdds_localhost.xml', 'SYSTEM_DEFAULT'),
    'network': ('fastdds_network.xml', 'SUBNET'),
}
#: The environment variable Fast DDS 2.x reads its default profile from.
DDS_PROFILE_VAR = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: util-linux ``setpriv``, which sets the parent-death signal of a child (Linux); None if absent.
SETPRIV = shutil.which('setpriv')


def resolve_executable(package: str, executable: str) -> str:
    """Return ``<prefix>/lib/<package>/<executable>``, as ``ros2 run`` resolves it.

    Raises:
        LookupError: the package is not in the ament index (AMENT_PREFIX_PATH).
        FileNotFoundError: the package has no such executable.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise LookupError(f'package {package!r} not found in the ament index '
                          '(is the workspace sourced? AMENT_PREFIX_PATH)') from None
    path = os.path.join(prefix, 'lib', package, executable)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'no executable {executable!r} in package {package!r} (looked for {path})')
    return path


def yaml_scalar(value: Any) -> str:
    """A parameter value as ``-p name:=VALUE`` text (YAML, as rcl parses it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(yaml_scalar(v) for v in value) + ']'
    if isinstance(value, float):
        if value != value:
            return '.nan'
        if value in (float('inf'), float('-inf')):
            return '.inf' if value > 0 else '-.inf'
        text = repr(value)  # keeps 10000.0 a double, not an integer
        mantissa, e, exponent = text.partition('e')
        if e and '.' not in mantissa:  # 1e-05 is a string to YAML 1.1; 1.0e-05 a double
            text = f'{mantissa}.0e{exponent}'
        return text
    if isinstance(value, str) and (value == '' or any(c in value for c in ' :#,[]{}')):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def ros_args(*, params: Mapping[str, Any] | None = None, params_file: str | Path | None = None,
             remap: Mapping[str, str] | None = None, node_name: str | None = None) -> list[str]:
    """The ``--ros-args ...`` arguments for parameters, a parameter file and remappings.

    Empty when there is nothing to pass.
    """
    out: list[str] = []
    if node_name:
        out += ['-r', f'__node:={node_name}']
    for src, dst in (remap or {}).items():
        out += ['-r', f'{src}:={dst}']
    if params_file:
        out += ['--params-file', str(params_file)]
    for key, value in (params or {}).items():
        out += ['-p', f'{key}:={yaml_scalar(value)}']
    return ['--ros-args', *out] if out else []


def dds_profile_dir() -> Path:
    """The folder of the project's Fast DDS profiles (installed share, else the source tree)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            folder = Path(get_package_share_directory('deap_bench')) / 'config' / 'dds'
        except PackageNotFoundError:
            folder = None
    except ImportError:
        folder = None
    if folder is None or not folder.is_dir():
        folder = Path(__file__).resolve().parent.parent / 'config' / 'dds'
    return folder


def dds_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The DDS variables of the project's mode ``DEAP_DDS`` (module docstring), over ``base``.

    Returns only the variables to set (empty for ``user``).

    Raises:
        ValueError: ``DEAP_DDS`` names no mode.
    """
    env = os.environ if base is None else base
    mode = env.get('DEAP_DDS', '').strip() or 'localhost'
    if mode == 'user':
        return {}
    if mode not in DDS_MODES:
        raise ValueError(f'DEAP_DDS={mode!r}: expected one of {", ".join([*DDS_MODES, "user"])}')
    folder = dds_profile_dir()
    own = env.get(DDS_PROFILE_VAR, '')
    ours = {(folder / name).resolve() for name, _ in DDS_MODES.values()}
    if own and Path(own).resolve() not in ours and 'DEAP_DDS' not in env:
        return {}  # the user's own profile, and no mode asked for: theirs applies
    profile, discovery_range = DDS_MODES[mode]
    return {'DEAP_DDS': mode, DDS_PROFILE_VAR: str(folder / profile),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': discovery_range}


def ros_env(domain_id: int | None = None, base: Mapping[str, str] | None = None,
            **extra: str) -> dict[str, str]:
    """The environment of a node process: ``base`` (default ``os.environ``) on ``domain_id``.

    With the project's DDS settings (:func:`dds_env`: by default UDP on this
    machine only, shared memory off); output is unbuffered and uncoloured (log files).
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env.update(dds_env(env))
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    env.update(extra)
    return env


_LEASES_TAKEN = itertools.count()


class DomainLease:
    """An exclusive ``ROS_DOMAIN_ID`` among cooperating runs, for as long as it is held.

    Usable as a context manager. Runs that do not take a lease (a user's own
    ``ros2 run`` on the same id) are not seen. Each lease of a process starts
    its search one id further on, so consecutive leases (the tests of one
    pytest run) take different free ids: a graph never starts on the id that
    the previous one, whose participants may still be leaving, used.
    """

    def __init__(self, ids: Sequence[int] | range = DOMAIN_IDS, lock_dir: str | Path | None = None) -> None:
        folder = Path(lock_dir) if lock_dir is not None else LOCK_DIR
        folder.mkdir(parents=True, exist_ok=True)
        ordered = list(ids)
        if not ordered:
            raise ValueError('ids must not be empty')
        start = (os.getpid() + next(_LEASES_TAKEN)) % len(ordered)  # spread concurrent and consecutive runs
        for domain_id in ordered[start:] + ordered[:start]:
            handle = open(folder / f'{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle: Any = handle
            return
        raise RuntimeError(f'no free ROS_DOMAIN_ID among {ordered[0]}-{ordered[-1]} (locks in {folder})')

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.release()


class NodeProcess:
    """One started process, its output going to ``log_path`` (stdout and stderr; None: to
    this process's own stdout and stderr, and :meth:`output` is empty).

    The process runs in a session of its own (its own process group), with
    stdin from /dev/null. With ``parent_death_signal`` (default SIGTERM; None
    to leave it) it gets that signal when the thread that started it ends --
    start nodes from a thread that lives as long as the run (the main thread).
    """

    def __init__(self, argv: Sequence[str], env: Mapping[str, str] | None, log_path: str | Path | None, *,
                 name: str | None = None, cwd: str | Path | None = None,
                 parent_death_signal: int | None = signal.SIGTERM) -> None:
        if not argv:
            raise ValueError('argv must not be empty')
        self.argv = [str(a) for a in argv]
        self.name = name or Path(self.argv[0]).name
        self.log_path = None if log_path is None else Path(log_path)
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
        command = self.argv
        if parent_death_signal is not None and SETPRIV:
            # the kernel sends it to the child if this process dies (even by SIGKILL);
            # setpriv sets it and execs the node: same pid
            command = [SETPRIV, '--pdeathsig', signal.Signals(parent_death_signal).name[3:], *command]
        with open(self.log_path, 'wb') if self.log_path is not None else contextlib.nullcontext() as log:
            self.popen = subprocess.Popen(
                command, env=None if env is None else dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                stdout=log, stderr=None if log is None else subprocess.STDOUT, start_new_session=True)
        self.started_s = time.monotonic()
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        state = 'running' if self.alive() else f'exited {self.popen.returncode}'
        return f'<NodeProcess {self.name} pid {self.pid} {state}>'

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """The exit code, or None while running (negative: killed by that signal)."""
        return self.popen.poll()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        """Everything the process wrote so far (to its log file)."""
        if self.log_path is None:
            return ''
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def wait_output(self, text: str, timeout: float = 20.0) -> None:
        """Wait until :meth:`output` contains ``text`` (the log file is read every 10 ms).

        Raises:
            AssertionError: the process ended, or ``timeout`` seconds passed, first
                (with its output).
        """
        deadline = time.monotonic() + timeout
        while text not in self.output():
            if not self.alive() or time.monotonic() > deadline:
                raise AssertionError(f'{self.name} never wrote {text!r}; output:\n{self.output()}')
            time.sleep(0.01)

    def tail(self, lines: int = 20) -> str:
        """The last ``lines`` lines of :meth:`output`."""
        return '\n'.join(self.output().splitlines()[-lines:])

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process (nothing if it has ended)."""
        with contextlib.suppress(ProcessLookupError):
            self.popen.send_signal(sig)

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait up to ``timeout`` seconds (None: forever); the exit code, or None if still running."""
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """End the process and return its exit code.

        SIGINT, wait ``timeout``; SIGTERM, wait ``timeout``; then SIGKILL to its
        whole process group. A process that has already ended is only reaped.
        """
        if timeout < 0:
            raise ValueError(f'timeout must be >= 0, got {timeout!r}')
        with self._lock:
            for sig in (signal.SIGINT, signal.SIGTERM):
                if not self.alive():
                    break
                self.signal(sig)
                if self.wait(timeout) is not None:
                    break
            else:
                if self.alive():
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.killpg(self.pid, signal.SIGKILL)  # the leader is alive: its group is ours
                    self.popen.kill()
            return self.popen.wait()


@contextlib.contextmanager
def _signals_deferred(signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[list[int]]:
    """Hold back ``signals`` while the block runs (main thread only); re-raise the first after."""
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    received: list[int] = []
    previous = {}
    try:
        # inside the try: a handler that runs while the next one is installed still gets every
        # installed one restored
        for sig in signals:
            previous[sig] = signal.signal(sig, lambda signum, _frame: received.append(signum))
        yield received
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if received:
        signal.raise_signal(received[0])


class ProcessGroup:
    """The processes of one run; :meth:`stop_all` (and leaving ``with``) stops them all.

    ``env`` is the environment every process gets (default ``os.environ``),
    overridable per process; logs go to ``log_dir/NN-name.log``.
    """

    def __init__(self, log_dir: str | Path, env: Mapping[str, str] | None = None, *,
                 stop_timeout_s: float = STOP_TIMEOUT_S) -> None:
        self.log_dir = Path(log_dir)
        self.env = dict(os.environ if env is None else env)
        self.stop_timeout_s = stop_timeout_s
        self.processes: list[NodeProcess] = []

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop_all()

    def start(self, argv: Sequence[str], *, name: str | None = None,
              env: Mapping[str, str] | None = None) -> NodeProcess:
        """Start ``argv`` with the group's environment updated by ``env``."""
        name = name or Path(str(argv[0])).name
        log_path = self.log_dir / f'{len(self.processes):02d}-{name}.log'
        # a Ctrl-C between the start and the append would leave a running process out of the group
        with _signals_deferred():
            process = NodeProcess(argv, {**self.env, **(env or {})}, log_path, name=name)
            self.processes.append(process)
        return process

    def run(self, package: str, executable: str, *args: str, params: Mapping[str, Any] | None = None,
            params_file: str | Path | None = None, remap: Mapping[str, str] | None = None,
            node_name: str | None = None, name: str | None = None,
            env: Mapping[str, str] | None = None, nice: int = 0) -> NodeProcess:
        """Start ``ros2 run package executable args --ros-args ...``.

        ``nice`` > 0 runs it at that lower CPU priority (``nice -n``, which execs
        the node: same process), for nodes that must not take the CPU from the
        bench's 1 kHz loops on a small machine.
        """
        argv = [resolve_executable(package, executable), *args,
                *ros_args(params=params, params_file=params_file, remap=remap, node_name=node_name)]
        if nice:
            argv = [shutil.which('nice') or 'nice', '-n', str(int(nice)), *argv]
        return self.start(argv, name=name or node_name or executable, env=env)

    def alive(self) -> list[NodeProcess]:
        """The processes still running."""
        return [p for p in self.processes if p.alive()]

    def stop(self, process: NodeProcess, timeout: float | None = None) -> int:
        """Stop one process of the group (see :meth:`NodeProcess.stop`)."""
        return process.stop(self.stop_timeout_s if timeout is None else timeout)

    def stop_all(self, timeout: float | None = None) -> dict[str, int]:
        """Stop every process, newest first; return ``{name: exit code}``.

        Keeps going when one stop fails and raises the first error at the end.
        SIGINT and SIGTERM to this process are deferred until all are stopped.
        """
        codes: dict[str, int] = {}
        errors: list[BaseException] = []
        with _signals_deferred():
            for process in reversed(self.processes):
                try:
                    codes[f'{process.name} ({process.pid})'] = self.stop(process, timeout)
                except Exception as exc:  # keep ending the others
                    errors.append(exc)
        if errors:
            raise errors[0]
        return codes


__all__ = ['DDS_MODES', 'DDS_PROFILE_VAR', 'DOMAIN_IDS', 'dds_env', 'dds_profile_dir', 'DomainLease', 'NodeProcess',
           'ProcessGroup', 'STOP_TIMEOUT_S', 'resolve_executable', 'ros_args', 'ros_env', 'yaml_scalar']
