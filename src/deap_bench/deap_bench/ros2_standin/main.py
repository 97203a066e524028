"""``ros2 COMMAND VERB ...``: the commands of :mod:`deap_bench.ros2_standin`."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from rclpy.executors import ExternalShutdownException

from . import lifecycle_verbs, node_verbs, param, service_verbs, topic_verbs
from .run_verb import run

_COMMANDS = {
    'lifecycle': ('Various lifecycle related sub-commands', lifecycle_verbs),
    'node': ('Various node related sub-commands', node_verbs),
    'param': ('Various param related sub-commands', param),
    'service': ('Various service related sub-commands', service_verbs),
    'topic': ('Various topic related sub-commands', topic_verbs),
}


#: What a user may type that this stand-in does not have, and what to use on this path instead.
ELSEWHERE = {
    'bag': 'record with `ros2 run deap_bench recorder`, play with `ros2 run deap_bench player`, '
           'look inside with `ros2 run deap_bench info BAG` (docs/recording-and-analysis.md)',
    'launch': 'start the simulated bench with `ros2 run deap_bench bench`, the hardware bench with '
              '`ros2 run deap_bench bench --hardware` (docs/bench-by-hand.md)',
    'interface': 'the bench\'s own types are in src/deap_msgs/msg (docs/topics-and-parameters.md)',
    'pkg': 'the packages are in ros2_ws/install (docs/packages.md)',
}
#: ``ros2 daemon``: there is none; the answers ros2cli gives when it has none.
DAEMON = {'start': 'The stand-in has no daemon: each command discovers the graph itself',
          'stop': 'The daemon is not running', 'status': 'The daemon is not running'}


def _not_here(argv: Sequence[str]) -> int | None:
    """The exit status for a command this stand-in does not have (``daemon``: a note); None else."""
    if not argv:
        return None
    if argv[0] == 'daemon' and len(argv) > 1 and argv[1] in DAEMON:
        print(DAEMON[argv[1]])
        return 0
    if argv[0] in ELSEWHERE:
        print(f'ros2 {argv[0]}: not in this ros2, the deap-bench stand-in of the PyPI path (ros2cli is not '
              f'installed here); {ELSEWHERE[argv[0]]}', file=sys.stderr)
        return 1
    return None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ros2', description='ros2 is an extensible command-line tool for ROS 2 '
                                '(this one: the deap-bench stand-in for a machine without ros2cli; '
                                'run, node, param, topic, service, lifecycle).')
    commands = p.add_subparsers(dest='command', metavar='Call `ros2 <command> -h` for more detailed usage.')
    r = commands.add_parser('run', help='Run a package specific executable')
    r.add_argument('package_name', help='Name of the ROS package')
    r.add_argument('executable_name', help='Name of the executable')
    r.add_argument('argv', nargs=argparse.REMAINDER, help='Pass arbitrary arguments to the executable')
    for name, (help_, module) in _COMMANDS.items():
        c = commands.add_parser(name, help=help_)
        verbs = c.add_subparsers(dest='verb', metavar=f'Call `ros2 {name} <command> -h` for more detailed usage.')
        module.add_arguments(verbs)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ros2cli's exit status (0; 1 with the message on stderr; 2 for bad usage, Ctrl-C)."""
    argv = list(argv if argv is not None else sys.argv[1:])
    if (rc := _not_here(argv)) is not None:
        return rc
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None or (args.command != 'run' and args.verb is None):
        parser.parse_args([*argv, '-h'])
        return 0
    if args.command == 'run':
        rc = run(args.package_name, args.executable_name, args.argv)
    else:
        try:
            rc = _COMMANDS[args.command][1].main(args)
        except KeyboardInterrupt:
            return int(signal.SIGINT)
        except ExternalShutdownException:   # rclpy's own SIGINT handler shut the context down
            return int(signal.SIGTERM)
        except RuntimeError as exc:
            rc = str(exc)
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        return 1
    return int(rc or 0)
