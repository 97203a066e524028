"""``sim`` backends: the drivers' I/O over the plant node's wire topics.

They stand where the acquisition board stands on the real bench: the load
cell's bridge signal arrives on a wire (``deap_common.wires.LOAD_CELL_BRIDGE``),
the amplifier's input, enable line and monitor outputs are wires too. The
drivers above them are the same as with the ``serial`` backends. The plant's
amplifier watchdog (no input write for 0.5 s while enabled: output 0 and
disabled, as the board's firmware) trips a wire of its own, which
:meth:`SimAmplifier.take_faults` reports as the board's ``WD`` fault.

Times are the host's monotonic clock, as for the serial backends. A bridge
sample's time is when the plant took it, as the serial backend's is the
board's ``t_us``: the wire's stamp (the plant's ROS clock) moved onto the
monotonic clock by its age at arrival (:mod:`deap_common.clocks`), so that a
backlog delivered at once (a stalled process) keeps the 1 ms spacing of its
samples. The monitor readings are stamped on arrival.

Given a :class:`deap_common.wire_bus.WireBus` (the composed bench: the plant in
the same process), the backends take the plant's wires as direct calls instead
of subscriptions, and publish the DAC value only while its topic is watched;
the enable level, a latched line, is always published.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64

from deap_common import rosutil, wires
from deap_common.cdr import WireValue
from deap_common.clocks import monotonic_stamp_s, read_clock_pair
from deap_common.wire_bus import WireBus
from deap_driver.backends.base import AmplifierBackend, AmplifierMonitor, BoardFault, LoadCellBackend, Sample
from deap_msgs.msg import WireSample


class SimLoadCell(LoadCellBackend):
    """Bridge samples from the plant, as taken; ``listener`` (if set) gets each one at once."""

    def __init__(self, node: Node, *, queue_size: int = 10000,
                 listener: Callable[[Sample], None] | None = None, wire_bus: WireBus | None = None) -> None:
        self._queue: deque[Sample] = deque(maxlen=queue_size)
        self.listener = listener
        self._received = 0
        self._wire = None if wire_bus is None else wire_bus.wire(wires.LOAD_CELL_BRIDGE)
        if self._wire is None:
            self._sub = rosutil.subscribe_decoded(node, WireSample, wires.LOAD_CELL_BRIDGE,
                                                  self._on_bridge, rosutil.SENSOR_PUB_QOS)
        else:
            self._sub = None
            self._wire.connect(self._on_bridge)
        self._node = node
        self._clock_ns = rosutil.clock_ns(node)

    def _on_bridge(self, msg: WireValue) -> None:
        now_s, clock_now_ns = read_clock_pair(self._clock_ns)
        sample = Sample(monotonic_stamp_s(msg.stamp_ns, clock_now_ns, now_s), msg.value_v)
        self._received += 1
        if self.listener is not None:
            self.listener(sample)
        else:
            self._queue.append(sample)

    def read_available(self) -> list[Sample]:
        samples = list(self._queue)
        self._queue.clear()
        return samples

    @property
    def connected(self) -> bool:
        if self._wire is not None:   # the plant in this process, until close
            return self._wire.connected
        return self._sub is not None and self._node.count_publishers(wires.LOAD_CELL_BRIDGE) > 0

    def stats(self) -> dict[str, int | float | str]:
        return {'backend': 'sim', 'received': self._received}

    def close(self) -> None:
        if self._wire is not None:
            self._wire.disconnect(self._on_bridge)
        if self._sub is not None:
            self._node.destroy_subscription(self._sub)
            self._sub = None


#: How long :meth:`SimAmplifier.close` waits for the final 0 V to be acknowledged [s].
CLOSE_ACK_TIMEOUT_S = 1.0


class SimAmplifier(AmplifierBackend):
    """DAC and enable wires into the plant's amplifier; its monitors back."""

    def __init__(self, node: Node, *, wire_bus: WireBus | None = None) -> None:
        self._node = node
        self._input_pub = node.create_publisher(Float64, wires.AMPLIFIER_INPUT, rosutil.RELIABLE_QOS)
        self._input = Float64()
        self._enable_pub = node.create_publisher(Float64, wires.AMPLIFIER_ENABLE,
                                                 rosutil.LATCHED_QOS)   # a level
        receivers = ((wires.HV_MONITOR, self._on_hv, rosutil.SENSOR_PUB_QOS),
                     (wires.CURRENT_MONITOR, self._on_current, rosutil.SENSOR_PUB_QOS),
                     (wires.AMPLIFIER_WATCHDOG, self._on_watchdog, rosutil.RELIABLE_QOS))
        self._bus = wire_bus
        if wire_bus is None:
            self._subs = [node.create_subscription(Float64, name, lambda msg, take=take: take(msg.data), qos)
                          for name, take, qos in receivers]
        else:
            self._subs = []
            self._receivers = [(wire_bus.wire(name), take) for name, take, _qos in receivers]
            for wire, take in self._receivers:
                wire.connect(take)
            self._input_wire = wire_bus.wire(wires.AMPLIFIER_INPUT)
            self._enable_wire = wire_bus.wire(wires.AMPLIFIER_ENABLE)
        self._faults: list[BoardFault] = []
        self._watchdog_high = False
        self._hv_v = math.nan
        self._current_a = 0.0
        self._over_current = False
        self._stamp_s = math.nan
        self._closed = False
        self.over_current_a = wires.BREAKDOWN_CURRENT_A / 2.0

    def _on_hv(self, monitor_v: float) -> None:
        self._hv_v = monitor_v / wires.HV_MONITOR_V_PER_V
        self._stamp_s = time.monotonic()

    def _on_current(self, monitor_v: float) -> None:
        self._current_a = monitor_v / wires.CURRENT_MONITOR_V_PER_A
        if self._current_a >= self.over_current_a:
            self._over_current = True

    def _on_watchdog(self, level_v: float) -> None:
        high = level_v > wires.ENABLE_THRESHOLD_V
        if high and not self._watchdog_high:
            self._faults.append(BoardFault(time.monotonic(), 'WD',
                                           'amplifier watchdog: no V_sig for 0.5 s'))
        self._watchdog_high = high

    def take_faults(self) -> list[BoardFault]:
        faults, self._faults = self._faults, []
        return faults

    def write(self, v_sig_v: float) -> bool:
        if self._closed:
            return False
        self._input.data = v_sig_v = float(v_sig_v)
        if self._bus is None:
            self._input_pub.publish(self._input)  # re-used: publish() copies it
        else:
            self._input_wire.send(v_sig_v)
            if self._input_pub.get_subscription_count():   # watched: published too
                self._input_pub.publish(self._input)
        return True

    def set_enabled(self, enabled: bool) -> bool:
        if self._closed:
            return False
        level_v = wires.ENABLE_ON_V if enabled else 0.0
        self._enable_pub.publish(Float64(data=level_v))
        if self._bus is not None:
            self._enable_wire.send(level_v)
        return True

    def read_monitor(self) -> AmplifierMonitor | None:
        if math.isnan(self._stamp_s):
            return None
        monitor = AmplifierMonitor(self._stamp_s, self._hv_v, self._current_a, self._over_current)
        self._over_current = False
        return monitor

    @property
    def connected(self) -> bool:
        if self._bus is not None:
            return not self._closed and self._input_wire.connected
        return not self._closed and self._node.count_subscribers(wires.AMPLIFIER_INPUT) > 0

    def stats(self) -> dict[str, int | float | str]:
        return {'backend': 'sim'}

    def close(self) -> None:
        """Send 0 V and disable, and wait (at most :data:`CLOSE_ACK_TIMEOUT_S`) until every
        subscriber of the two wires -- the plant first -- has acknowledged them: the driver's
        process may end right after, and a reliable sample not yet delivered then is lost
        (seen on a busy machine: a test's subscriber missed the final 0)."""
        if self._closed:
            return
        self.write(0.0)
        self.set_enabled(False)
        self._closed = True
        for pub in (self._input_pub, self._enable_pub):
            pub.wait_for_all_acked(Duration(seconds=CLOSE_ACK_TIMEOUT_S))
        # The publishers stay until the node goes.
        for sub in self._subs:
            self._node.destroy_subscription(sub)
        if self._bus is not None:
            for wire, take in self._receivers:
                wire.disconnect(take)
