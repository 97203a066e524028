"""The film of the hardware-in-the-loop bench: node ``plant`` of ``ros2 run deap_bench hil``.

It is stepped by the harness's thread (:mod:`deap_bench.hil_harness`), one step per 1 ms of
the simulated MCU's clock, and shows what the simulated bench's plant shows: the ground truth
on ``sim/actuator_state`` every ``state_decimation`` steps and ``~/reset`` (a new film). Its
parameters are the simulated plant's (``deap_sim.plant_node.model_param_specs``), so a
``--params-file`` section ``plant:`` sets the same film on either bench.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from std_srvs.srv import Trigger

from deap_bench.hil_harness import Harness
from deap_bench.hil_plant import BoardPlant
from deap_common import rosutil
from deap_common.params import ParamSpec
from deap_model import Parameters
from deap_msgs.msg import ActuatorState
from deap_sim.plant import Plant
from deap_sim.plant_node import actuator_state_message, model_param_specs

NODE_PARAMS = (
    ParamSpec('state_decimation', 10, 'Publish sim/actuator_state every N steps', '',
              min=1, max=10000, read_only=True),
    ParamSpec('seed', 0, 'Seed of the load-cell noise (reset re-uses it)', '',
              min=0, max=2**31 - 1, read_only=True),
)


class HilPlantNode(Node):
    """The simulated film of the HIL loop (module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('plant', **node_options)
        specs = model_param_specs()
        self.params = rosutil.ParameterBinding(self, NODE_PARAMS + specs)
        model = Parameters.from_dict({spec.name: self.params[spec.name] for spec in specs})
        self.board = BoardPlant(Plant(model, seed=self.params['seed']))
        self.harness: Harness | None = None
        self._every = self.params['state_decimation']
        self._pub = self.create_publisher(ActuatorState, 'sim/actuator_state', rosutil.RELIABLE_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

    def on_step(self, board: BoardPlant) -> None:
        """After each step, in the harness's thread: the ground truth every N steps."""
        if board.steps % self._every == 0:
            self._pub.publish(actuator_state_message(board.plant.state, self.get_clock().now().to_msg()))

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        broken = self.board.plant.breakdown
        if self.harness is not None:
            self.harness.reset_plant()
        response.success = True
        response.message = 'new film mounted' + (' (the old one had broken down)' if broken else '')
        self.get_logger().info(response.message)
        return response
