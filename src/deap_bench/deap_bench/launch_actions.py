"""What the launch files of ``deap_bench/launch/`` share (imported by them only: launch and
launch_ros come with a Jazzy install, not from PyPI).

:func:`bench_actions` gives the drivers, the HV driver's configure event and, when asked, the
controller and the recorder, from the launch arguments ``namespace``, ``params_file``,
``controller``, ``recorder`` and ``bag``. In a namespace every node is in it, the recorder
recording that bench; a parameter file then names its nodes in full (``/bench2/plant:``) or
with ``/**/plant:``.
"""

from __future__ import annotations

from typing import Any

from launch.actions import EmitEvent
from launch.events import matches_action
from launch_ros.actions import LifecycleNode, Node
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition


def bench_actions(context: Any, *, load_cell: dict[str, Any], hv_amplifier: dict[str, Any],
                  plant: bool) -> list[Any]:
    """The bench's nodes, with the parameters of ``params_file`` and then the given ones."""
    arg = {name: context.launch_configurations[name]
           for name in ('namespace', 'params_file', 'controller', 'recorder', 'bag')}
    params: list[Any] = [arg['params_file']] if arg['params_file'] else []
    ns = arg['namespace'].strip('/')
    hv = LifecycleNode(package='deap_driver', executable='hv_amplifier', name='hv_amplifier', namespace=ns,
                       output='screen', parameters=params + ([hv_amplifier] if hv_amplifier else []))
    actions: list[Any] = []
    if plant:
        actions.append(Node(package='deap_sim', executable='plant', name='plant', namespace=ns,
                            output='screen', parameters=params))
    actions += [
        Node(package='deap_driver', executable='load_cell', name='load_cell', namespace=ns, output='screen',
             parameters=params + ([load_cell] if load_cell else [])),
        hv,
        # Configure only: the HV driver opens its backend with the output at 0 and disabled. It
        # is never activated here: arming high voltage is the operator's act (ros2 lifecycle
        # set /hv_amplifier activate), never a launch file's.
        EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(hv),
                                    transition_id=Transition.TRANSITION_CONFIGURE)),
    ]
    if arg['controller'].lower() == 'true':
        actions.append(Node(package='deap_control', executable='force_controller', name='force_controller',
                            namespace=ns, output='screen', parameters=params))
    if arg['recorder'].lower() == 'true':
        actions.append(Node(package='deap_bench', executable='recorder', name='recorder', namespace=ns,
                            output='screen', parameters=params + ([{'bag': arg['bag']}] if arg['bag'] else [])))
    return actions


def common_arguments() -> list[Any]:
    """The launch arguments both launch files take."""
    from launch.actions import DeclareLaunchArgument
    return [
        DeclareLaunchArgument('namespace', default_value='', description="the bench's namespace (e.g. bench2)"),
        DeclareLaunchArgument('params_file', default_value='', description='parameters, one section per node'),
        DeclareLaunchArgument('controller', default_value='false', description='also start force_controller'),
        DeclareLaunchArgument('recorder', default_value='false', description='also start recorder'),
        DeclareLaunchArgument('bag', default_value='', description="the recorder's bag folder"),
    ]
