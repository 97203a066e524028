"""deap_msgs: built by the setup, importable, and carried between two processes."""

import math

from deap_msgs.msg import ActuatorState, ControllerState, WireSample

PUBLISHER = r'''
import rclpy
from rclpy.executors import SingleThreadedExecutor
from deap_msgs.msg import ActuatorState, ControllerState
rclpy.init()
node = rclpy.create_node('msgs_publisher')
pub_c = node.create_publisher(ControllerState, '/controller/state', 10)
pub_a = node.create_publisher(ActuatorState, '/sim/actuator_state', 10)
def tick():
    c = ControllerState()
    c.header.stamp = node.get_clock().now().to_msg()
    c.controller_type = ControllerState.CONTROLLER_NONLINEAR
    c.setpoint_n, c.measured_force_n, c.error_n = 3.5, 3.25, -0.25
    c.p_term_v, c.i_term_v, c.d_term_v = 0.1, 2.5, -0.01
    c.gain_factor, c.thickness_estimate_m = 0.93, 21.7e-6
    c.command_v, c.saturated = 2.59, True
    pub_c.publish(c)
    a = ActuatorState()
    a.voltage_v, a.force_n, a.load_cell_force_n, a.thickness_m = 7000.0, 2.7, 2.71, 21.6e-6
    a.stretch_x, a.stretch_y, a.breakdown = 5.0, 4.6, False
    a.electric_field_v_per_m = 7000.0 / 21.6e-6
    pub_a.publish(a)
node.create_timer(0.05, tick)
ex = SingleThreadedExecutor()
ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except KeyboardInterrupt:
    pass
'''


def test_fields_have_si_defaults():
    state = ControllerState()
    assert state.controller_type == ''
    assert state.setpoint_n == 0.0 and state.command_v == 0.0
    assert ControllerState.CONTROLLER_PID == 'pid'
    assert ActuatorState().breakdown is False
    assert ActuatorState().force_n == ActuatorState().load_cell_force_n == 0.0  # the film's and the load cell's
    wire = WireSample()
    assert wire.value_v == 0.0 and (wire.stamp.sec, wire.stamp.nanosec) == (0, 0)


def test_both_messages_cross_processes(ros_graph):
    probe = ros_graph.probe
    controller = probe.subscribe(ControllerState, '/controller/state')
    actuator = probe.subscribe(ActuatorState, '/sim/actuator_state')
    ros_graph.launch_python(PUBLISHER, name='publisher')
    c = controller.wait_count(3, timeout=20.0)[-1]
    a = actuator.wait_count(3, timeout=20.0)[-1]
    assert c.controller_type == 'nonlinear'
    assert (c.setpoint_n, c.measured_force_n, c.error_n) == (3.5, 3.25, -0.25)
    assert c.saturated is True and c.thickness_estimate_m == 21.7e-6
    assert c.header.stamp.sec > 0
    assert a.voltage_v == 7000.0 and a.stretch_y == 4.6
    assert (a.force_n, a.load_cell_force_n) == (2.7, 2.71)
    assert math.isclose(a.electric_field_v_per_m, 7000.0 / 21.6e-6)
