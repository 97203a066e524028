"""The sim load cell's sample times (deap_common.clocks, deap_driver.backends.sim), no ROS graph.

A bridge sample's time is when the plant took it (the wire's stamp), moved onto
the monotonic clock by its age at arrival: a backlog delivered at once keeps
the spacing of its samples instead of the arrival time of the batch.
"""

from types import SimpleNamespace

import pytest
from rclpy.clock import ClockType
from rclpy.serialization import serialize_message

from deap_common import clocks
from deap_driver.backends import sim
from deap_msgs.msg import WireSample

NS = 1_000_000_000


def test_a_time_keeps_its_age_on_the_other_clock():
    # monotonic 100.0 s read together with the ROS clock at 1.7e9 s
    clock_now_ns = 1_700_000_000 * NS
    stamp_ns = clocks.clock_stamp_ns(99.997, 100.0, clock_now_ns)
    assert stamp_ns == clock_now_ns - 3_000_000         # 3 ms before now, on the ROS clock
    # the receiver reads its two clocks later, together: the age is what it was then
    assert clocks.monotonic_stamp_s(stamp_ns, clock_now_ns + 5_000_000, 100.005) == \
        pytest.approx(99.997, abs=1e-9)


def test_round_trip_through_a_stamp_is_exact_to_the_nanosecond():
    clock_now_ns = 1_700_000_123_456_789_000
    for time_s in (41.0, 40.9995, 40.123456789):
        stamp_ns = clocks.clock_stamp_ns(time_s, 41.0, clock_now_ns)
        assert clocks.monotonic_stamp_s(stamp_ns, clock_now_ns, 41.0) == \
            pytest.approx(time_s, abs=2e-9)


def test_unset_or_future_stamp_is_now():
    assert clocks.monotonic_stamp_s(0, 1_700_000_000 * NS, 12.5) == 12.5
    assert clocks.monotonic_stamp_s(1_700_000_000 * NS + 10, 1_700_000_000 * NS, 12.5) == 12.5


def test_an_interrupted_clock_pair_is_read_again():
    # monotonic readings around each read of the other clock: 2 ms apart (a preemption),
    # then 10 us apart; the second pair is kept
    mono = iter([1.000, 1.002, 1.003, 1.00301]).__next__
    other = iter([7_000_000, 8_000_000]).__next__
    assert clocks.read_clock_pair(other, mono) == (1.003, 8_000_000)
    # a pair read at once is read once
    mono = iter([2.0, 2.000001]).__next__
    assert clocks.read_clock_pair(iter([5]).__next__, mono) == (2.0, 5)
    # interrupted every time: the narrowest of CLOCK_PAIR_TRIES brackets
    times = [0.0, 0.003, 1.0, 1.001, 2.0, 2.002]
    assert clocks.CLOCK_PAIR_TRIES == 3
    assert clocks.read_clock_pair(iter([10, 11, 12]).__next__, iter(times).__next__) == (1.0, 11)


class _FakeNode:
    """What SimLoadCell asks of its node: a raw subscription, a logger and a ROS clock."""

    def __init__(self, clock_ns: int) -> None:
        self.clock_ns = clock_ns

    def create_subscription(self, _msg_type, _topic, callback, _qos, *, raw=False):
        assert raw, 'the bridge is a 1 kHz stream: taken raw (deap_common.cdr)'
        self.deliver = callback  # what the executor would call with the serialized bytes
        return object()

    def get_logger(self):
        return SimpleNamespace(error=lambda *_a, **_k: None)

    def get_clock(self):
        # a ROS clock with a time source active: read through now(), as rosutil.clock_ns does then
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=self.clock_ns),
                               clock_type=ClockType.ROS_TIME, ros_time_is_active=True)


def test_a_backlog_delivered_at_once_keeps_the_plant_step_spacing(monkeypatch):
    """Five samples of consecutive 1 ms steps, all received at one instant (a stalled process)."""
    node = _FakeNode(1_700_000_000 * NS)
    monkeypatch.setattr(sim, 'read_clock_pair', lambda clock_ns: (500.0, clock_ns()))
    backend = sim.SimLoadCell(node)
    for k in range(5):                                   # taken 334 ms ... 330 ms ago
        msg = WireSample(value_v=1.0e-3 + k * 1.0e-6)
        msg.stamp.sec, msg.stamp.nanosec = divmod(node.clock_ns - 334_000_000 + k * 1_000_000, NS)
        node.deliver(serialize_message(msg))
    samples = backend.read_available()
    assert [s.signal_v for s in samples] == pytest.approx([1.0e-3 + k * 1.0e-6 for k in range(5)])
    assert [s.stamp_s for s in samples] == pytest.approx(
        [500.0 - 0.334 + k * 0.001 for k in range(5)], abs=1e-9)
    assert backend.stats() == {'backend': 'sim', 'received': 5}


class _AmplifierNode:
    """What SimAmplifier asks of its node: publishers and subscriptions by topic."""

    def __init__(self) -> None:
        self.callbacks = {}
        self.published = []

    def create_publisher(self, _msg_type, topic, _qos):
        return SimpleNamespace(publish=lambda msg: self.published.append((topic, msg.data)),
                               wait_for_all_acked=lambda _timeout: True)

    def create_subscription(self, _msg_type, topic, callback, _qos):
        self.callbacks[topic] = callback
        return object()

    def destroy_subscription(self, _sub):
        return True


def test_the_plant_watchdog_trip_is_the_boards_wd_fault():
    """The plant's amplifier watchdog trips its wire high (no V_sig for 0.5 s while enabled):
    the sim backend reports it once, as the serial board's ``F WD`` line, so that the HV
    driver latches it instead of believing it still drives the film."""
    from std_msgs.msg import Float64

    from deap_common import wires
    from deap_driver.backends.sim import SimAmplifier
    node = _AmplifierNode()
    amplifier = SimAmplifier(node)
    trip = node.callbacks[wires.AMPLIFIER_WATCHDOG]
    assert amplifier.take_faults() == []
    trip(Float64(data=wires.ENABLE_ON_V))
    trip(Float64(data=wires.ENABLE_ON_V))          # still high: the same trip
    faults = amplifier.take_faults()
    assert [f.code for f in faults] == ['WD'] and 'watchdog' in faults[0].text
    assert amplifier.take_faults() == []
    trip(Float64(data=0.0))                        # enabled again, then a new trip
    trip(Float64(data=wires.ENABLE_ON_V))
    assert [f.code for f in amplifier.take_faults()] == ['WD']
    amplifier.close()
    assert node.published[-2:] == [(wires.AMPLIFIER_INPUT, 0.0), (wires.AMPLIFIER_ENABLE, 0.0)]


class _WatchedPublisher:
    """A publisher whose topic has ``subscribers`` subscriptions; what it publishes is kept."""

    def __init__(self, topic: str, published: list, subscribers: int = 0) -> None:
        self.topic, self.published, self.subscribers = topic, published, subscribers

    def publish(self, msg) -> None:
        self.published.append((self.topic, msg.data))

    def get_subscription_count(self) -> int:
        return self.subscribers

    def wait_for_all_acked(self, _timeout) -> bool:
        return True


class _BusAmplifierNode(_AmplifierNode):
    def __init__(self) -> None:
        super().__init__()
        self.publishers = {}

    def create_publisher(self, _msg_type, topic, _qos):
        pub = self.publishers[topic] = _WatchedPublisher(topic, self.published)
        return pub

    def create_subscription(self, *_args, **_kwargs):
        raise AssertionError('on a wire bus the backend subscribes to no wire')


def test_a_wire_has_one_receiver_and_a_send_with_none_does_nothing():
    from deap_common.wire_bus import WireBus
    bus = WireBus()
    wire = bus.wire('sim/x')
    assert bus.wire('sim/x') is wire and not wire.connected
    assert wire.send(1.0) is False
    got = []
    wire.connect(got.append)
    wire.connect(got.append)                       # the same receiver again: no change
    assert wire.send(2.0) is True and got == [2.0]
    with pytest.raises(ValueError, match='sim/x has a receiver already'):
        wire.connect(lambda _v: None)
    wire.disconnect(lambda _v: None)               # not the one connected: no change
    assert wire.connected
    wire.disconnect(got.append)
    assert wire.send(3.0) is False and got == [2.0]


def test_on_a_bus_the_sim_backends_take_the_plants_wires_by_call():
    """The composed bench's wires: the bridge sample reaches the load cell in the plant's call,
    with its stamp; the DAC value and enable level reach the plant's receivers; the monitors and
    the watchdog reach the amplifier; the 1 kHz DAC topic is published only while watched."""
    from deap_common import wires
    from deap_common.cdr import WireValue
    from deap_common.wire_bus import WireBus
    from deap_driver.backends.sim import SimAmplifier, SimLoadCell
    bus = WireBus()
    node = _FakeNode(1_700_000_000 * NS)
    taken = []
    load_cell = SimLoadCell(node, listener=taken.append, wire_bus=bus)
    assert not hasattr(node, 'deliver')            # no subscription to the bridge topic
    stamp_ns = node.clock_ns - 2_000_000           # taken 2 ms before the call
    assert bus.wire(wires.LOAD_CELL_BRIDGE).send(WireValue(*divmod(stamp_ns, NS), 1.5e-3))
    assert len(taken) == 1 and taken[0].signal_v == 1.5e-3 and load_cell.stats()['received'] == 1
    assert load_cell.connected
    load_cell.close()
    assert not bus.wire(wires.LOAD_CELL_BRIDGE).connected and not load_cell.connected

    plant_input, plant_enable = [], []
    bus.wire(wires.AMPLIFIER_INPUT).connect(plant_input.append)
    bus.wire(wires.AMPLIFIER_ENABLE).connect(plant_enable.append)
    amp_node = _BusAmplifierNode()
    amplifier = SimAmplifier(amp_node, wire_bus=bus)
    assert amplifier.connected
    assert amplifier.set_enabled(True) and amplifier.write(3.25)
    assert plant_input == [3.25] and plant_enable == [wires.ENABLE_ON_V]
    # the enable line (a latched level) is published always; the DAC only while watched
    assert amp_node.published == [(wires.AMPLIFIER_ENABLE, wires.ENABLE_ON_V)]
    amp_node.publishers[wires.AMPLIFIER_INPUT].subscribers = 1
    amplifier.write(3.5)
    assert plant_input == [3.25, 3.5] and amp_node.published[-1] == (wires.AMPLIFIER_INPUT, 3.5)

    bus.wire(wires.HV_MONITOR).send(4.0)           # 4000 V at 1 mV/V
    bus.wire(wires.CURRENT_MONITOR).send(wires.BREAKDOWN_CURRENT_A * wires.CURRENT_MONITOR_V_PER_A)
    monitor = amplifier.read_monitor()
    assert monitor.hv_v == pytest.approx(4000.0) and monitor.over_current
    bus.wire(wires.AMPLIFIER_WATCHDOG).send(wires.ENABLE_ON_V)
    assert [f.code for f in amplifier.take_faults()] == ['WD']

    amplifier.close()                              # 0 V and disabled, by call, then off the bus
    assert plant_input[-1] == 0.0 and plant_enable[-1] == 0.0
    assert not bus.wire(wires.HV_MONITOR).connected and not bus.wire(wires.AMPLIFIER_WATCHDOG).connected
    assert not amplifier.write(1.0) and plant_input[-1] == 0.0
