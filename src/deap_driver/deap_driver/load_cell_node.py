"""Load-cell driver node: bridge signal in, calibrated force out.

``ros2 run deap_driver load_cell`` reads samples through its backend
(``backend:=sim`` the plant's wire, ``backend:=serial`` the acquisition
board, see ``deap_driver.protocol``: its reader thread hands each chunk to
the executor at once, :mod:`deap_common.handover`), applies Eq. 14's calibration, the
offset and an optional low-pass (``deap_driver.load_cell_logic``) and
publishes ``geometry_msgs/WrenchStamped`` on ``/load_cell/wrench`` with the
force in ``force.y`` (the paper's y axis), one message per accepted sample,
stamped with when the sample was taken (the backend's monotonic stamp: the
board's ``t_us``, or the plant's stamp of the bridge wire), moved onto the
node clock by its age. It never publishes a NaN.

Services: ``~/tare`` (std_srvs/Trigger) zeroes the offset from the last
samples. Diagnostics on ``/diagnostics``: counters, stale and out-of-range
readings, the backend's link state.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_srvs.srv import Trigger

from deap_common import rosutil
from deap_common.clocks import read_clock_pair
from deap_common.handover import Handover
from deap_common.params import ParamSpec, settings_from_mapping, with_prefix
from deap_common.scheduling import THREAD_PRIORITY_PARAM
from deap_common.wire_bus import WireBus
from deap_driver import diagnostics
from deap_driver.backends.base import LoadCellBackend, Sample
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS, LoadCellLogic, LoadCellSettings

NODE_PARAMS = (
    diagnostics.BACKEND_PARAM,
    ParamSpec('frame_id', 'load_cell', 'frame_id of the published wrench', read_only=True),
    diagnostics.DIAGNOSTICS_PERIOD_PARAM,
    THREAD_PRIORITY_PARAM,
)


def _serial_specs() -> tuple[ParamSpec, ...]:
    from deap_driver.backends.serial_load_cell import SERIAL_LOAD_CELL_PARAMS
    return with_prefix(SERIAL_LOAD_CELL_PARAMS, 'serial.')


class LoadCellNode(Node):
    """Publishes the calibrated force of one load cell."""

    def __init__(self, wire_bus: WireBus | None = None, **node_options: Any) -> None:
        """``wire_bus``: the ``sim`` backend's wires as direct calls with the plant in this
        process (:mod:`deap_common.wire_bus`); None: the wire topics."""
        super().__init__('load_cell', **node_options)
        self._wire_bus = wire_bus
        self.params = rosutil.ParameterBinding(
            self, NODE_PARAMS + LOAD_CELL_PARAMS + _serial_specs(),
            validator=self._validate, on_change=self._on_change)
        self.logic = LoadCellLogic(self._settings(self.params.values))
        self._pub = self.create_publisher(WrenchStamped, 'load_cell/wrench',
                                          rosutil.SENSOR_PUB_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self._frame_id = self.params['frame_id']
        self._clock_ns = rosutil.clock_ns(self)
        # re-used for every sample: publish() copies it (a new WrenchStamped costs ~20 us at 1 kHz)
        self._msg = WrenchStamped()
        self._msg.header.frame_id = self._frame_id
        self._stamp, self._force = self._msg.header.stamp, self._msg.wrench.force
        self._was_stale = True
        self._backend = self._make_backend()
        self._diag_timer = self.create_timer(self.params['diagnostics_period_s'], self._diagnose)
        self.create_timer(0.02, self._check_stale)
        where = f' on {self.params["serial.port"]}' if self.params['backend'] == 'serial' else ''
        self.get_logger().info(
            f'load cell on backend {self.params["backend"]}{where}, publishing {self._pub.topic_name} '
            f'(force.y, N); calibration C2 {self.params["c2_v_per_n"]:.6g} V/N (Eq. 14), '
            f'offset {self.params["offset_v"]:.6g} V, range {self.params["force_min_n"]:g} to '
            f'{self.params["force_max_n"]:g} N')

    # ------------------------------------------------------------ parameters
    @staticmethod
    def _settings(values: dict) -> LoadCellSettings:
        return settings_from_mapping(
            LoadCellSettings, {s.name: values[s.name] for s in LOAD_CELL_PARAMS})

    def _validate(self, values: dict) -> str | None:
        try:
            self._settings(values)
        except ValueError as exc:
            return str(exc)
        return None

    def _on_change(self, changed: dict) -> None:
        self.logic.reconfigure(self._settings(self.params.values))
        if 'diagnostics_period_s' in changed:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(changed['diagnostics_period_s'], self._diagnose)
        if any(name.startswith('serial.') for name in changed) and self.params['backend'] == 'serial':
            from deap_driver.backends.serial_load_cell import SerialLoadCellSettings
            self._backend.reconfigure(settings_from_mapping(
                SerialLoadCellSettings, self.params.values, prefix='serial.'))

    # ------------------------------------------------------------ backend
    def _make_backend(self) -> LoadCellBackend:
        if self.params['backend'] == 'sim':
            from deap_driver.backends.sim import SimLoadCell
            return SimLoadCell(self, listener=self._on_sample, wire_bus=self._wire_bus)
        from deap_driver.backends.serial_load_cell import SerialLoadCell, SerialLoadCellSettings
        settings = settings_from_mapping(SerialLoadCellSettings, self.params.values,
                                         prefix='serial.')
        # the reader thread hands each chunk it queued to the executor at once (the stale
        # check drains too, for samples queued before the node was added to an executor)
        self._handover = Handover(self, self._poll)
        return SerialLoadCell(settings, on_samples=self._handover.notify)

    def _poll(self) -> None:
        for sample in self._backend.read_available():
            self._on_sample(sample)

    def _on_sample(self, sample: Sample) -> None:
        received_s, now_ns = read_clock_pair(self._clock_ns)
        reading = self.logic.process(sample.stamp_s, sample.signal_v, received_s)
        if reading is None:
            return
        # the sample's age on the monotonic clock, moved onto the ROS clock
        age_ns = int((received_s - sample.stamp_s) * 1e9)
        self._stamp.sec, self._stamp.nanosec = divmod(now_ns - max(age_ns, 0), 1_000_000_000)
        self._force.y = reading.force_n
        self._pub.publish(self._msg)

    def _check_stale(self) -> None:
        if self.params['backend'] == 'serial':
            self._poll()
        stale = self.logic.is_stale(time.monotonic())
        if stale and not self._was_stale:
            self.get_logger().warning(
                f'load cell stale: no sample for {self.logic.settings.stale_timeout_s} s')
            self._diagnose()
        elif not stale and self._was_stale:
            self.get_logger().info('load cell streaming')
        self._was_stale = stale

    # ------------------------------------------------------------ services
    def _on_tare(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            offset_v = self.logic.tare(time.monotonic())
        except ValueError as exc:
            response.success, response.message = False, str(exc)
        else:
            response.success = True
            response.message = f'offset set to {offset_v:.9f} V'
            self.get_logger().info(f'tare: {response.message}')
        return response

    def _diagnose(self) -> None:
        counters = dataclasses.asdict(self.logic.counters)
        stale = self.logic.is_stale(time.monotonic())
        last = self.logic.last_reading
        values = {**counters, **self._backend.stats(), 'offset_v': self.logic.offset_v}
        if last is not None:
            values['force_n'] = f'{last.force_n:.6f}'
        if not self._backend.connected and self.params['backend'] == 'serial':
            level, message = diagnostics.ERROR, 'device disconnected'
        elif stale:
            level, message = diagnostics.STALE, 'no samples'
        elif last is not None and not last.in_range:
            level, message = diagnostics.WARN, 'reading out of range'
        else:
            level, message = diagnostics.OK, 'streaming'
        self._diag_pub.publish(diagnostics.status_array(
            self, 'load_cell', level, message, values, self.params['backend']))

    def destroy_node(self) -> None:
        self._backend.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return rosutil.run(LoadCellNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
