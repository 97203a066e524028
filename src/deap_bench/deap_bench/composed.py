"""The simulated bench in one process: ``ros2 run deap_bench bench``.

Runs ``plant``, ``load_cell`` and ``hv_amplifier`` -- and, when asked,
``force_controller`` (``--controller``) and ``recorder`` (``--recorder``) --
as separate rclpy nodes in one process, on one EventsExecutor. Each keeps its
own name, parameters, services, lifecycle and topics, so ``ros2 node list``,
``ros2 param``, ``ros2 lifecycle``, the recorder and the tests see the same
graph as with one ``ros2 run`` per node; every node still runs on its own too.

Why: the 1 kHz chain plant -> load cell -> HV driver (and controller) then
costs less CPU than separate processes, at a fraction of their latency (Fast
DDS delivers within the process without a transport; docs/performance.md;
``bench/closed_loop_latency.py`` measures both side by side).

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
    return p


def _factories(controller: bool, recorder: bool
               ) -> list[tuple[Callable[[], Node], rosutil.ShutdownHook | None]]:
    from deap_driver.hv_amplifier_node import HvAmplifierNode
    from deap_driver.load_cell_node import LoadCellNode
    from deap_sim.plant_node import PlantNode
    out: list[tuple[Callable[[], Node], rosutil.ShutdownHook | None]] = [
        (PlantNode, None),
        (LoadCellNode, None),
        (HvAmplifierNode, lambda node, spin_for: node.shutdown_hook(spin_for)),
    ]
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
    return rosutil.run_nodes(_factories(options.controller, options.recorder), argv)


if __name__ == '__main__':
    raise SystemExit(main())
