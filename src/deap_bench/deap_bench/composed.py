"""The bench in one process: ``ros2 run deap_bench bench`` (simulated) or ``bench --hardware``.

Runs ``plant``, ``load_cell`` and ``hv_amplifier`` -- and, when asked,
``force_controller`` (``--controller``) and ``recorder`` (``--recorder``) --
as separate rclpy nodes in one process, on one EventsExecutor.

``--hardware --load-cell-port P --amplifier-port Q`` is the real bench: no plant, the two
drivers on their serial backends (``backend:=serial``, ``serial.port``), the HV driver
configured at start (its port open, output 0, disabled) and never activated by this command:
the operator arms it with ``ros2 lifecycle set /hv_amplifier activate``. Its start-up lines
say what it found: the board's banner (its firmware version), the load cell's calibration and
the HV limit. Each keeps its
own name, parameters, services, lifecycle and topics, so ``ros2 node list``,
``ros2 param``, ``ros2 lifecycle``, the recorder and the tests see the same
graph as with one ``ros2 run`` per node; every node still runs on its own too.

Why: the 1 kHz chain plant -> load cell -> HV driver (and controller) then
costs less CPU than separate processes, at a fraction of their latency (Fast
DDS delivers within the process without a transport; docs/performance.md;
``bench/closed_loop_latency.py`` measures both side by side). The plant and the
drivers' ``sim`` backends go further: they hand each other the wires' values by
direct calls (:mod:`deap_common.wire_bus`), with no message at all; the wire
topics still carry what is watched (a subscriber on ``/sim/amplifier_input_v``
gets every DAC value), and every other topic is as with one process per node.

Parameters go to each node as with ``ros2 run``: a ``--params-file`` with one
section per node name (``plant:``, ``load_cell:``, ``hv_amplifier:``,
``force_controller:``, ``recorder:``; several files may be given), or
``-p name:=value``, which reaches every node that declares ``name``. A
``-r __node:=...`` remapping would give every node the same name and is
refused.

SIGINT/SIGTERM: the HV driver ramps its output to 0 while the plant still
steps, then the recorder closes its bag, then every node is destroyed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from rclpy.node import Node

from deap_common import rosutil

#: The nodes of the composed bench, in the order they are built.
BENCH_NODES = ('plant', 'load_cell', 'hv_amplifier')
OPTIONAL_NODES = ('force_controller', 'recorder')


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='ros2 run deap_bench bench',
        description='The simulated DEAP bench (plant, load_cell, hv_amplifier) as nodes of one process '
                    'on one executor; ROS arguments after --ros-args (per-node sections in --params-file).')
    p.add_argument('--controller', action='store_true', help='also run force_controller')
    p.add_argument('--recorder', action='store_true',
                   help='also run recorder (its bag: -p bag:=FOLDER or a recorder: section)')
    p.add_argument('--hardware', action='store_true',
                   help='the real bench: no plant, the drivers on the serial backends (needs the two ports); '
                        'the HV driver is configured, never activated')
    p.add_argument('--load-cell-port', metavar='P', help="the load-cell board's serial port (with --hardware)")
    p.add_argument('--amplifier-port', metavar='Q', help="the amplifier board's serial port (with --hardware)")
    return p


def _serial(port: str) -> dict:
    from rclpy.parameter import Parameter
    return {'parameter_overrides': [Parameter('backend', value='serial'), Parameter('serial.port', value=port)]}


def _configured(node: Node) -> Node:
    """The HV driver with its port open, output 0 and disabled; a failure stops the bench."""
    from rclpy.lifecycle import TransitionCallbackReturn
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        node.destroy_node()
        raise RuntimeError('the HV driver could not be configured (its log line above says why)')
    return node


def _hv_shutdown(node: Node, spin_for: Callable[[float], None]) -> None:
    node.shutdown_hook(spin_for)


def _factories(controller: bool, recorder: bool, ports: tuple[str, str] | None = None
               ) -> list[tuple[Callable[[], Node], rosutil.ShutdownHook | None]]:
    """The nodes to build, in order; ``ports`` (load cell, amplifier): the hardware bench."""
    from deap_driver.hv_amplifier_node import HvAmplifierNode
    from deap_driver.load_cell_node import LoadCellNode
    if ports is not None:
        out: list[tuple[Callable[[], Node], rosutil.ShutdownHook | None]] = [
            (lambda: LoadCellNode(**_serial(ports[0])), None),
            (lambda: _configured(HvAmplifierNode(**_serial(ports[1]))), _hv_shutdown),
        ]
    else:
        from deap_common.wire_bus import WireBus
        from deap_sim.plant_node import PlantNode
        bus = WireBus()   # the plant's wires as direct calls (module docstring)
        out = [(lambda: PlantNode(wire_bus=bus), None), (lambda: LoadCellNode(wire_bus=bus), None),
               (lambda: HvAmplifierNode(wire_bus=bus), _hv_shutdown)]
    if controller:
        from deap_control.controller_node import ForceControllerNode
        out.append((ForceControllerNode, None))
    if recorder:
        from deap_bench.recorder_node import RecorderNode
        out.append((RecorderNode, lambda node, spin_for: node.finish(spin_for)))
    return out


def main(args: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if args is None else args)
    options = _parser().parse_args(remove_ros_args(argv)[1:])
    if any(a.startswith(('__node:=', '__name:=')) for a in argv):
        print('error: the composed bench runs several nodes, each with its own name; '
              '__node remapping is refused (run one node with `ros2 run` to rename it)',
              file=sys.stderr)
        return 2
    ports = None
    if options.hardware:
        if not options.load_cell_port or not options.amplifier_port:
            print('error: --hardware needs --load-cell-port P and --amplifier-port Q (the serial ports '
                  'of the load-cell and amplifier links, e.g. /dev/ttyACM0 and /dev/ttyACM1)', file=sys.stderr)
            return 2
        ports = (options.load_cell_port, options.amplifier_port)
    elif options.load_cell_port or options.amplifier_port:
        print('error: --load-cell-port and --amplifier-port go with --hardware', file=sys.stderr)
        return 2
    return rosutil.run_nodes(_factories(options.controller, options.recorder, ports), argv)


if __name__ == '__main__':
    raise SystemExit(main())
