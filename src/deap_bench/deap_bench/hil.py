"""Hardware-in-the-loop: ``ros2 run deap_bench hil [--controller] [--recorder]``.

The real firmware image runs in simavr (``firmware/sim/deap_sim.c`` in plant mode) and
closes the loop with the simulated film (:mod:`deap_bench.hil_plant`): every 1 ms of the
simulated MCU's clock the harness stops the MCU, this process steps the plant with the DAC
code and enable line the firmware set, and hands back the bridge counts and monitor pin
voltages its converters read. The board's two UARTs are ptys; the hardware bench (``ros2 run
deap_bench bench --hardware``, the drivers on their serial backends) opens them as it would
open /dev/ttyACM0 and /dev/ttyACM1. So the whole path of a lab's bench -- firmware, its 1 kHz
sampler, its protocol and safety state machine, both serial drivers and the controller --
runs before the first volt.

Pacing: the plant runs on the simulated clock, never on the wall clock. The harness sleeps
while simulated time is ahead of the wall clock (``--speed`` 1: real time) and runs as fast as
it can while behind; a slow machine therefore slows the board's sample stream (its stamps stay
1 ms apart in board time) instead of skipping plant steps. The host's drivers and controller run
on the wall clock as on the real bench, driven by the samples as they arrive.

The firmware is built first (``make -C firmware``: needs ``gcc-avr avr-libc libsimavr-dev``,
installed by ``scripts/setup.sh``); ``--firmware DIR`` names the folder (default: the
``firmware`` folder of the checkout this runs from, or of the current directory).

This process is the film and the board's fault switch: a node ``plant``
(:mod:`deap_bench.hil_plant_node`) that publishes the plant's ground truth on
``sim/actuator_state`` (as the simulated bench's plant does, every ``state_decimation`` steps)
and offers ``~/reset`` (a new film). It takes the ROS arguments too, so a ``--params-file``
section ``plant:`` or ``-p name:=value`` sets the film's parameters here as on the simulated
bench; and a node ``board`` (:mod:`deap_bench.hil_board_node`) whose services pull a USB
link. ``--noisy-link`` makes the amplifier link corrupt or lose one of the board's fault lines.

SIGINT/SIGTERM/SIGHUP/SIGQUIT: the bench is stopped first (its HV driver ramps the board's
output to 0 over the serial link while the board still runs), then the board.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from deap_bench.hil_harness import Harness, build_firmware, find_firmware
from deap_bench.processes import NodeProcess, resolve_executable, ros_env

#: How long the bench may take to ramp its output down and end [s].
BENCH_STOP_TIMEOUT_S = 10.0
#: How long the harness may take to start and open its ptys [s].
HARNESS_START_TIMEOUT_S = 10.0
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='ros2 run deap_bench hil',
        description='The firmware in simavr closing the loop with the simulated film, and the hardware '
                    'bench (bench --hardware) on its serial ports; ROS arguments after --ros-args go to '
                    'the bench and to the film (node plant).')
    p.add_argument('--controller', action='store_true', help='also run force_controller')
    p.add_argument('--recorder', action='store_true', help='also run recorder')
    p.add_argument('--speed', type=float, default=1.0,
                   help='simulated seconds per wall second at most (default 1: real time; 0: no limit)')
    p.add_argument('--firmware', metavar='DIR', help='the firmware folder (default: found from here)')
    p.add_argument('--noisy-link', metavar='KIND:BYTE:BIT', action='append', default=[],
                   help='the amplifier link corrupts one line: F:2:0 flips bit 0 of byte 2 of the board\'s next '
                        'fault line, MF:BYTE:BIT of its next monitor line saying "faulted"; F:drop, MF:drop '
                        'lose it (may be repeated)')
    p.add_argument('--link-dir', metavar='DIR',
                   help="where the board's two ports appear as load_cell and hv_amplifier "
                        '(default: a new temporary folder)')
    return p


def noisy_link_command(spec: str) -> str:
    """``--noisy-link`` -> the harness's line: ``F:2:0`` flips bit 0 of byte 2 of the next fault
    line, ``MF:5:3`` of the next monitor line saying "faulted"; ``F:drop``/``MF:drop`` lose it.

    Raises:
        ValueError: not one of those forms.
    """
    fields = spec.split(':')
    if fields[0] in ('F', 'MF'):
        if fields[1:] == ['drop']:
            return f'drop {fields[0]}'
        if len(fields) == 3 and fields[1].isdigit() and fields[2].isdigit() and int(fields[2]) < 8:
            return f'corrupt {fields[0]} {int(fields[1])} {int(fields[2])}'
    raise ValueError(f'--noisy-link {spec!r}: expected F:BYTE:BIT, MF:BYTE:BIT (BIT 0-7), F:drop or MF:drop')


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(this command's own arguments, ``--ros-args ...``)."""
    if '--ros-args' not in argv:
        return argv[1:], []
    at = argv.index('--ros-args')
    return argv[1:at], argv[at:]


def _supervise(executor: Any, harness: Harness, bench: NodeProcess, stop: threading.Event) -> int:
    """Spin the film's and the board's nodes until Ctrl-C, the board stops or the bench ends;
    the exit status (1 once the bench was killed: the board runs on until Ctrl-C)."""
    code = 0
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
        if not harness.alive() or harness.ended.is_set():
            print(f'error: the simulated board stopped ({harness.failure or "harness exited"}); '
                  'stopping the bench', file=sys.stderr)
            return 1
        if code == 0 and bench.returncode is not None:
            if bench.returncode >= 0:          # it ended by itself: an error said why
                return bench.returncode
            code = 1
            print(f'error: the bench was killed ({signal.Signals(-bench.returncode).name}); the board '
                  'runs on as a real one would (its watchdog zeroes the output); Ctrl-C ends it',
                  file=sys.stderr, flush=True)
    return code


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    own, ros = _split_ros_args(argv)
    options = _parser().parse_args(own)
    if not options.speed >= 0.0:
        print(f'error: --speed must be >= 0 (0: as fast as possible), got {options.speed}', file=sys.stderr)
        return 2
    try:
        noise = [noisy_link_command(spec) for spec in options.noisy_link]
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    folder = find_firmware(options.firmware)
    if folder is None or not (folder / 'sim' / 'deap_sim.c').is_file():
        where = f'at {options.firmware}' if options.firmware else 'found'
        print(f'error: no firmware folder {where} (give --firmware DIR: the firmware folder of a '
              'deap-bench checkout)', file=sys.stderr)
        return 1
    built = build_firmware(folder)
    if isinstance(built, str):
        print(f'error: {built}', file=sys.stderr)
        return 1
    elf, sim = built
    link_dir = Path(options.link_dir) if options.link_dir else Path(tempfile.mkdtemp(prefix='deap_hil_'))
    link_dir.mkdir(parents=True, exist_ok=True)

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import SingleThreadedExecutor

    from deap_bench.hil_board_node import HilBoardNode
    from deap_bench.hil_plant_node import HilPlantNode
    from deap_common import rosutil
    rosutil.init([argv[0], *ros])
    try:
        node = HilPlantNode()
    except (ValueError, ParameterException) as exc:
        print(f'error: {" ".join(str(exc).split())}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in _STOP_SIGNALS}
    harness = Harness(sim, elf, link_dir, node.board, options.speed, on_step=node.on_step)
    node.harness = harness
    board = HilBoardNode(harness, node.board)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(board)
    bench: NodeProcess | None = None
    try:
        if not harness.ready.wait(HARNESS_START_TIMEOUT_S) or not harness.alive():
            print(f'error: the simavr harness did not start ({harness.failure or "no ready line"})',
                  file=sys.stderr)
            return 1
        for command in noise:
            harness.send(command)
        print(f"hil: the board's ports: {harness.load_cell_port} (load cell), "
              f'{harness.amplifier_port} (amplifier)', flush=True)
        flags = [f for f, on in (('--controller', options.controller), ('--recorder', options.recorder)) if on]
        bench = NodeProcess(
            [resolve_executable('deap_bench', 'bench'), '--hardware', '--load-cell-port', harness.load_cell_port,
             '--amplifier-port', harness.amplifier_port, *flags, *ros],
            ros_env(None, os.environ), None, name='bench')
        print(f'hil: the bench runs as process {bench.pid}', flush=True)
        return _supervise(executor, harness, bench, stop)
    finally:
        if bench is not None and bench.alive():
            bench.stop(BENCH_STOP_TIMEOUT_S)   # SIGINT first: the HV ramps down through the board
        harness.close()
        for each in (board, node):
            executor.remove_node(each)
            each.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == '__main__':
    raise SystemExit(main())
