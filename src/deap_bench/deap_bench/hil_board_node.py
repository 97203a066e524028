"""The simulated board's faults on demand: node ``board`` of ``ros2 run deap_bench hil``.

``~/unplug_load_cell`` and ``~/unplug_amplifier`` (std_srvs/Trigger) pull a USB link: the
harness closes that pty, so the host reads a hang-up as on a pulled cable, while the board
runs on (its watchdog zeroes the output 500 ms after the last ``V`` it read). A link stays
unplugged until ``hil`` is started again. ``~/surge`` puts a 20 ms current surge (1 mA) on the
current monitor with the film intact, which the board trips on (``F OC``). The amplifier
link's noise (a flipped bit or a lost fault line) is ``hil --noisy-link``'s, set at start.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from std_srvs.srv import Trigger

from deap_bench.hil_harness import Harness
from deap_bench.hil_plant import BoardPlant

#: The harness's UART of each link.
LINKS = {'load_cell': 0, 'amplifier': 1}


class HilBoardNode(Node):
    """Fault injection on the simulated board (module docstring)."""

    def __init__(self, harness: Harness, plant: BoardPlant, **node_options: Any) -> None:
        super().__init__('board', **node_options)
        self._harness = harness
        self._plant = plant
        self.create_service(Trigger, '~/surge', self._surge)
        self._unplugged: set[str] = set()
        for link in LINKS:
            self.create_service(Trigger, f'~/unplug_{link}',
                                lambda request, response, link=link: self._unplug(link, response))

    def _surge(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._plant.surge()
        response.success = True
        response.message = 'a 20 ms current surge of 1 mA on the current monitor'
        self.get_logger().warning(response.message)
        return response

    def _unplug(self, link: str, response: Trigger.Response) -> Trigger.Response:
        if link in self._unplugged:
            response.success = False
            response.message = f'the {link} link is unplugged already (start hil again to plug it in)'
            return response
        self._harness.send(f'unplug {LINKS[link]}')
        self._unplugged.add(link)
        response.success = True
        response.message = f'the {link} link unplugged: its port is gone, the board runs on'
        self.get_logger().warning(response.message)
        return response
