"""The simulated world between the DAC output and the ADC input, as a ROS node.

``ros2 run deap_sim plant`` steps :class:`deap_sim.plant.Plant` (HV amplifier
Eq. 12 with its dynamics, film Eqs. 1-9 with Ogden pre-stress Eq. 20 and
viscoelastic relaxation, breakdown, load cell Eq. 14 with noise and
quantisation) at a fixed rate from the amplifier input it receives on its
wire topic to the bridge signal it publishes (``deap_common.wires``; in the
composed bench by direct calls, :mod:`deap_common.wire_bus`), and
publishes the ground truth on ``/sim/actuator_state``. Each bridge sample
(deap_msgs/WireSample) is stamped with when it was taken: the end of the
physics step it is the output of, on the node's ROS clock; the ground truth
of that step carries the same stamp.

The physics keeps wall-clock time, as a real film does while the host is busy:
when timer ticks come late or are skipped (a busy machine), the next tick runs
the steps that are due (:class:`deap_sim.stepping.WallClockStepper`, up to
``catch_up_max_s`` of them) and publishes one bridge sample, the latest -- a
gap in the load-cell stream, not a pause of the world. That sample is stamped
with the time of the last step (:attr:`WallClockStepper.last_step_s`), not
with the time of the tick; with ``catch_up_max_s`` 0 (one step per tick) it
is the time of the tick.

The amplifier wires pass through the board's watchdog
(:class:`deap_sim.watchdog.AmplifierWatchdog`, as the firmware's): enabled
and with no input-wire write for 0.5 s, the amplifier is disabled and its
input taken as 0 V until the enable line is written on again, so that an HV
driver that dies leaves no high voltage; the trip is written on
``deap_common.wires.AMPLIFIER_WATCHDOG`` (high until the enable line is written on
again), which the HV driver's ``sim`` backend reports as the board's ``WD`` fault.

The model parameters are read-only ROS parameters (defaults in
``config/plant.yaml``): another film or geometry is another YAML file. After
a breakdown the film stays destroyed until ``~/reset`` (std_srvs/Trigger).
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from deap_common import rosutil, wires
from deap_common.cdr import WireValue
from deap_common.clocks import clock_stamp_ns, read_clock_pair
from deap_common.params import ParamSpec
from deap_common.scheduling import THREAD_PRIORITY_PARAM
from deap_common.wire_bus import WireBus
from deap_model import Parameters, parameter_specs
from deap_msgs.msg import ActuatorState, WireSample
from deap_sim.plant import Plant, PlantState
from deap_sim.stepping import WallClockStepper
from deap_sim.watchdog import AmplifierWatchdog

NODE_PARAMS = (
    ParamSpec('rate_hz', 1000.0, 'Rate at which the physics is stepped and the bridge published',
              'Hz', min=10.0, max=10000.0, read_only=True),
    ParamSpec('state_decimation', 10, 'Publish /sim/actuator_state every N steps', '',
              min=1, max=10000),
    ParamSpec('monitor_decimation', 10, 'Publish the amplifier monitor wires every N steps', '',
              min=1, max=10000),
    ParamSpec('seed', 0, 'Seed of the load-cell noise (reset re-uses it)', '',
              min=0, max=2**31 - 1, read_only=True),
    ParamSpec('catch_up_max_s', 0.5, 'Late or skipped timer ticks are caught up (the physics '
              'keeps wall-clock time) up to this much at once; a longer stall leaves the simulated '
              'time behind; 0 = one step per tick', 's', min=0.0, max=10.0, read_only=True),
    THREAD_PRIORITY_PARAM,
)


def model_param_specs() -> tuple[ParamSpec, ...]:
    """The physics parameters as read-only ParamSpecs (defaults of Parameters)."""
    return tuple(
        ParamSpec(s.name, s.default, f'{s.description} (source: {s.source})',
                  '' if s.unit == '-' else s.unit, min=s.minimum, max=s.maximum,
                  read_only=True)
        for s in parameter_specs())


class PlantNode(Node):
    """Steps the plant on a timer; wires in, bridge signal and ground truth out.

    ``wire_bus``: the wires as direct calls with the drivers' ``sim`` backends in the
    same process (:mod:`deap_common.wire_bus`); None: the wire topics alone.
    """

    def __init__(self, wire_bus: WireBus | None = None, **node_options: Any) -> None:
        super().__init__('plant', **node_options)
        model_specs = model_param_specs()
        self._model_names = [s.name for s in model_specs]
        self.params = rosutil.ParameterBinding(
            self, NODE_PARAMS + model_specs, validator=self._validate)
        self._model = Parameters.from_dict({n: self.params[n] for n in self._model_names})
        dt_s = 1.0 / self.params['rate_hz']
        self._plant = Plant(self._model, seed=self.params['seed'], dt_s=dt_s)
        self._v_sig_v = 0.0
        self._watchdog = AmplifierWatchdog()
        self._steps = 0  # physics steps done
        catch_up_s = self.params['catch_up_max_s']
        self._stepper = (WallClockStepper(dt_s, max(1, int(round(catch_up_s / dt_s))))
                         if catch_up_s > 0.0 else None)
        self._lagged_steps = 0
        self._clock_ns = rosutil.clock_ns(self)
        self._bridge = WireSample()  # re-used: publish() copies it (a new one costs ~20 us at 1 kHz)

        self._bridge_pub = self.create_publisher(WireSample, wires.LOAD_CELL_BRIDGE,
                                                 rosutil.SENSOR_PUB_QOS)
        self._hv_monitor_pub = self.create_publisher(Float64, wires.HV_MONITOR,
                                                     rosutil.SENSOR_PUB_QOS)
        self._current_pub = self.create_publisher(Float64, wires.CURRENT_MONITOR,
                                                  rosutil.SENSOR_PUB_QOS)
        self._watchdog_pub = self.create_publisher(Float64, wires.AMPLIFIER_WATCHDOG,
                                                   rosutil.RELIABLE_QOS)
        self._watchdog_tripped = False
        self._state_pub = self.create_publisher(ActuatorState, 'sim/actuator_state',
                                                rosutil.RELIABLE_QOS)
        self._bus = wire_bus
        if wire_bus is None:
            rosutil.subscribe_decoded(self, Float64, wires.AMPLIFIER_INPUT, self._on_input,
                                      rosutil.RELIABLE_QOS)  # 1 kHz: taken raw
            self.create_subscription(Float64, wires.AMPLIFIER_ENABLE,
                                     lambda msg: self._on_enable(msg.data),
                                     rosutil.LATCHED_QOS)   # a level: read as it stands
        else:
            wire_bus.wire(wires.AMPLIFIER_INPUT).connect(self._on_input)
            wire_bus.wire(wires.AMPLIFIER_ENABLE).connect(self._on_enable)
            self._bridge_wire = wire_bus.wire(wires.LOAD_CELL_BRIDGE)
            self._monitor_wires = (wire_bus.wire(wires.HV_MONITOR), wire_bus.wire(wires.CURRENT_MONITOR))
            self._watchdog_wire = wire_bus.wire(wires.AMPLIFIER_WATCHDOG)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._timer = self.create_timer(dt_s, self._step)
        self.get_logger().info(
            f'plant at {self.params["rate_hz"]:g} Hz: {self._model.layers} layers, '
            f'pre-stretch {self._model.prestretch_x:g} x {self._model.prestretch_y:g}, '
            f'pre-tension {self._plant.state.force_n:.3f} N')

    def _validate(self, values: dict) -> str | None:
        try:
            Parameters.from_dict({n: values[n] for n in self._model_names})
        except ValueError as exc:
            return str(exc)
        return None

    def _on_input(self, v_sig_v: float) -> None:
        # A NaN on the wire is an electrical impossibility; hold the last value (and do not
        # feed the watchdog: the firmware feeds it with valid V lines only).
        if math.isfinite(v_sig_v):
            self._v_sig_v = v_sig_v
            self._watchdog.command()

    def _on_enable(self, level_v: float) -> None:
        on = level_v > wires.ENABLE_THRESHOLD_V
        self._watchdog.enable(on)
        if on and self._watchdog_tripped:
            self._watchdog_tripped = False
            self._write_watchdog(0.0)

    def _write_watchdog(self, level_v: float) -> None:
        """The watchdog's trip line: an event, published always (and sent on the bus)."""
        self._watchdog_pub.publish(Float64(data=level_v))
        if self._bus is not None:
            self._watchdog_wire.send(level_v)

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        was_broken = self._plant.breakdown
        self._plant.reset()
        response.success = True
        response.message = 'new film mounted' + (' (the old one had broken down)' if was_broken else '')
        self.get_logger().info(response.message)
        return response

    def _steps_due(self, now_s: float) -> int:
        """How many physics steps this tick runs: those due by wall-clock time (module docstring)."""
        if self._stepper is None:
            return 1
        due = self._stepper.due(now_s)
        if self._stepper.lagged_steps != self._lagged_steps:
            self._lagged_steps = self._stepper.lagged_steps
            self.get_logger().warning(
                f'the plant was not run for longer than catch_up_max_s '
                f'({self.params["catch_up_max_s"]:g} s): the simulated time is now '
                f'{self._stepper.behind_s:.3f} s behind the wall clock', throttle_duration_sec=10.0)
        return due

    def _step(self) -> None:
        now_s, clock_now_ns = read_clock_pair(self._clock_ns)
        was_broken = self._plant.breakdown
        before = self._steps
        watchdog = self._watchdog
        if watchdog.tick(now_s):
            self._v_sig_v = 0.0
            self._watchdog_tripped = True
            self._write_watchdog(wires.ENABLE_ON_V)
            self.get_logger().error(
                f'amplifier watchdog: no input-wire write for {watchdog.silent_s:.3f} s: output '
                '0 V and disabled until the enable line is written on again')
        enabled = watchdog.enabled
        for _ in range(self._steps_due(now_s)):
            bridge_v = self._plant.step(self._v_sig_v, enabled)
            self._steps += 1
        # stamped with the end of the last step run (module docstring)
        sample_s = now_s if self._stepper is None else self._stepper.last_step_s
        bridge = self._bridge
        bridge.value_v = bridge_v
        bridge.stamp.sec, bridge.stamp.nanosec = divmod(
            clock_stamp_ns(sample_s, now_s, clock_now_ns), 1_000_000_000)
        if self._bus is None:
            self._bridge_pub.publish(bridge)
        else:
            self._bridge_wire.send(WireValue(bridge.stamp.sec, bridge.stamp.nanosec, bridge_v))
            if self._bridge_pub.get_subscription_count():   # watched: published too
                self._bridge_pub.publish(bridge)
        if self._plant.breakdown and not was_broken:
            self.get_logger().error(
                f'dielectric breakdown at {self._plant.breakdown_event_voltage_v:.0f} V; '
                'the film is destroyed until ~/reset')
        # publish when a multiple of the decimation is among the steps just run
        monitor_every, state_every = self.params['monitor_decimation'], self.params['state_decimation']
        if self._steps // monitor_every != before // monitor_every or self._plant.breakdown != was_broken:
            state = self._plant.state
            current_a = wires.BREAKDOWN_CURRENT_A if state.over_current else 0.0
            self._write_monitors(state.voltage_v * wires.HV_MONITOR_V_PER_V,
                                 current_a * wires.CURRENT_MONITOR_V_PER_A)
        if self._steps // state_every != before // state_every:
            self._publish_state(bridge.stamp)

    def destroy_node(self) -> None:
        if self._bus is not None:   # nothing is handed to a node that is gone
            self._bus.wire(wires.AMPLIFIER_INPUT).disconnect(self._on_input)
            self._bus.wire(wires.AMPLIFIER_ENABLE).disconnect(self._on_enable)
        super().destroy_node()

    def _write_monitors(self, hv_v: float, current_v: float) -> None:
        """The amplifier's two monitor outputs [V]: published, or sent on the bus (and
        published while watched)."""
        pubs = (self._hv_monitor_pub, self._current_pub)
        if self._bus is None:
            for pub, value_v in zip(pubs, (hv_v, current_v)):
                pub.publish(Float64(data=value_v))
            return
        for wire, pub, value_v in zip(self._monitor_wires, pubs, (hv_v, current_v)):
            wire.send(value_v)
            if pub.get_subscription_count():
                pub.publish(Float64(data=value_v))

    def _publish_state(self, stamp: Time) -> None:
        self._state_pub.publish(actuator_state_message(self._plant.state, stamp))


def actuator_state_message(s: PlantState, stamp: Time) -> ActuatorState:
    """The ground truth on ``sim/actuator_state``: a plant state, stamped."""
    msg = ActuatorState()
    msg.header.stamp = stamp
    msg.header.frame_id = 'actuator'
    msg.voltage_v = s.voltage_v
    msg.force_n = s.force_n  # the film's, before the clamp mode
    msg.load_cell_force_n = s.load_cell_force_n  # what the load cell senses, before noise
    msg.electrostatic_force_n = s.electrostatic_force_n
    msg.thickness_m = s.thickness_m
    msg.stretch_x = s.stretch_x
    msg.stretch_y = s.stretch_y
    msg.electric_field_v_per_m = s.electric_field_v_per_m
    msg.maxwell_pressure_pa = s.maxwell_pressure_pa
    msg.breakdown = s.breakdown
    return msg

def main(args: list[str] | None = None) -> int:
    return rosutil.run(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
