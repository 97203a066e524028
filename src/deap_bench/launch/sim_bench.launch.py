"""The simulated bench, one process per node: ``ros2 launch deap_bench sim_bench.launch.py``.

Starts ``plant``, ``load_cell`` and ``hv_amplifier`` (and ``force_controller`` with
``controller:=true``, ``recorder`` with ``recorder:=true``) as ``ros2 run`` would, with the
same executables and parameters the tests exercise, and configures the HV driver; it never
activates it (``deap_bench.launch_actions``).

Arguments: ``namespace`` (every node in it), ``params_file`` (one section per node, as for
``ros2 run deap_bench bench``),
``controller``, ``recorder``, ``bag`` (the recorder's folder; empty: runs/run_<date>).
"""

from launch import LaunchDescription
from launch.actions import OpaqueFunction

from deap_bench.launch_actions import bench_actions, common_arguments


def _nodes(context):
    return bench_actions(context, load_cell={}, hv_amplifier={}, plant=True)


def generate_launch_description():
    return LaunchDescription([*common_arguments(), OpaqueFunction(function=_nodes)])
