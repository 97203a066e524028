"""The hardware bench, one process per node: ``ros2 launch deap_bench hardware_bench.launch.py
load_cell_port:=/dev/ttyACM0 amplifier_port:=/dev/ttyACM1``.

Starts ``load_cell`` and ``hv_amplifier`` on their serial backends (no plant), and
``force_controller`` with ``controller:=true``, ``recorder`` with ``recorder:=true``, with the
same executables and parameters as ``ros2 run`` and the tests, and configures the HV driver;
it never activates it (``deap_bench.launch_actions``).

Arguments: ``load_cell_port``, ``amplifier_port`` (required), ``namespace``, ``params_file`` (one section per
node), ``controller``, ``recorder``, ``bag`` (the recorder's folder; empty: runs/run_<date>).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction

from deap_bench.launch_actions import bench_actions, common_arguments


def _nodes(context):
    ports = {name: context.launch_configurations[name] for name in ('load_cell_port', 'amplifier_port')}
    return bench_actions(context, plant=False,
                         load_cell={'backend': 'serial', 'serial.port': ports['load_cell_port']},
                         hv_amplifier={'backend': 'serial', 'serial.port': ports['amplifier_port']})


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('load_cell_port', description="the load-cell board's serial port"),
        DeclareLaunchArgument('amplifier_port', description="the amplifier board's serial port"),
        *common_arguments(),
        OpaqueFunction(function=_nodes),
    ])
