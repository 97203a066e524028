"""The simulated bench for the integration tests.

:func:`start_sim_bench` starts ``plant``, ``load_cell`` and ``hv_amplifier`` on the
test's domain with :meth:`deap_bench.starter.BenchStarter.start_bench` -- as the
composed bench (``ros2 run deap_bench bench``, one process, the arrangement the
demo uses) unless a test signals one of them on its own, then each
``ros2 run``-resolved as its own process -- and waits, on received messages,
until the load cell streams and the amplifier is armed. The
:class:`Wires` inbox set watches what the HV driver really writes to the
amplifier (the DAC wire and the enable line) — the ground truth for every
"output went to 0" assertion.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64

from deap_bench.starter import BenchConfig, NodeConfig
from deap_common import rosutil, wires
from deap_msgs.msg import ActuatorState
from deap_testing.rosgraph import Inbox, RosGraph, RosProcess


@dataclass
class SimBench:
    graph: RosGraph
    plant: RosProcess
    load_cell: RosProcess
    hv: RosProcess
    wrench: Inbox
    dac: Inbox
    enable: Inbox
    hv_voltage: Inbox
    actuator: Inbox
    diagnostics: Inbox

    @property
    def probe(self):
        return self.graph.probe

    def command_publisher(self):
        pub = self.probe.publisher(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
        self.probe.wait_for_subscribers(pub, 1, timeout=60.0)
        return pub

    def ramp_to(self, pub, value_v: float, timeout: float = 20.0) -> None:
        """Command ``value_v`` every 10 ms on ``pub`` until the driver writes it (a controller's
        rate, not a synchronisation)."""
        deadline = time.monotonic() + timeout
        while self.output_v() < value_v - 1e-6:
            pub.publish(Float64(data=value_v))
            time.sleep(0.01)
            assert time.monotonic() < deadline, 'output never reached the command'

    def output_v(self) -> float:
        """The amplifier input the driver wrote last (0 when the enable line is off)."""
        dac, enable = self.dac.last(), self.enable.last()
        if dac is None or enable is None or enable.data < wires.ENABLE_THRESHOLD_V:
            return 0.0
        return dac.data

    def wait_output(self, predicate, timeout: float, what: str) -> float:
        """Wait until ``predicate(output_v)`` holds; return the monotonic time it did."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.output_v()
            if predicate(value):
                return time.monotonic()
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f'timed out after {timeout:g} s waiting for output {what} '
                                     f'(output {value:.4f} V)')
            # woken by the next DAC or enable message
            with self.dac.cond:
                self.dac.cond.wait(min(left, 0.01))

    def hv_fault(self) -> str | None:
        """The HV driver's latched fault code from its last diagnostics, or None."""
        for array in reversed(self.diagnostics.snapshot()[0]):
            for status in array.status:
                if status.name == 'hv_amplifier':
                    values = {kv.key: kv.value for kv in status.values}
                    code = values.get('fault_code', 'NONE')
                    return None if code == 'NONE' else code
        return None

    def hv_fault_reason(self) -> str:
        """The HV driver's latched fault reason from its last diagnostics ('' without one)."""
        for array in reversed(self.diagnostics.snapshot()[0]):
            for status in array.status:
                if status.name == 'hv_amplifier':
                    return {kv.key: kv.value for kv in status.values}.get('fault_reason', '')
        return ''

    def wait_fault(self, code: str, timeout: float = 5.0) -> None:
        self.diagnostics.wait_for(lambda _m: self.hv_fault() == code, timeout,
                                  f'hv_amplifier fault {code}')


#: The HV driver's load-cell watchdog in tests that do not test it (those pass their own):
#: on a 2-core machine full of 1 kHz Python nodes the simulated chain stalls for up to
#: ~0.35 s now and then (docs/performance.md), which the 0.2 s default latches.
HV_TEST_DEFAULTS = {'sensor_timeout_s': 1.0}
#: The same for the controller's own load-cell watchdog (0.15 s by default).
CONTROLLER_TEST_DEFAULTS = {'sensor_timeout_s': 1.0}


#: The arrangement of :func:`start_sim_bench` when a test does not choose: the composed
#: bench, about half the CPU of one process per node (docs/performance.md), which is what
#: lets the graph tests keep their loops beside a busy process on 2 cores. Tests that
#: stop or kill one node pass ``composed=False``; ``DEAP_TEST_ARRANGEMENT=processes``
#: runs every other test that way too.
COMPOSED_BY_DEFAULT = os.environ.get('DEAP_TEST_ARRANGEMENT', 'composed') != 'processes'


def start_sim_bench(graph: RosGraph, *, hv_params: dict | None = None,
                    plant_params: dict | None = None, load_cell_params: dict | None = None,
                    auto_activate: bool = True, wait_armed: bool = True,
                    composed: bool | None = None, controller_params: dict | None = None,
                    wrench_qos=rosutil.SENSOR_PUB_QOS, watch_dac: bool = True,
                    wrench_decoded: bool = False) -> SimBench:
    """The sim bench: ``composed``, ``ros2 run deap_bench bench`` (one process; with
    ``controller_params`` not None, ``--controller`` too), or each node its own process
    (``composed=False``); by default :data:`COMPOSED_BY_DEFAULT`.

    In the composed bench every node gets its parameters by name (``-p node:name:=value``),
    so ``SimBench.plant``, ``load_cell`` and ``hv`` are the same process.

    ``watch_dac=False`` leaves the 1 kHz DAC wire unwatched (``output_v`` then
    reads 0): a test of the loop's timing keeps its own observer light, since
    on two cores every 1 kHz subscription of the test process takes CPU from
    the graph it measures. ``wrench_decoded=True`` takes the wrench raw too: its
    inbox then holds :class:`deap_common.cdr.Wrench` tuples (a tenth of the cost).
    """
    probe = graph.probe
    wrench = (probe.subscribe_decoded if wrench_decoded else probe.subscribe)(
        WrenchStamped, '/load_cell/wrench', wrench_qos)
    dac = (probe.subscribe(Float64, wires.AMPLIFIER_INPUT, rosutil.RELIABLE_QOS) if watch_dac
           else Inbox(wires.AMPLIFIER_INPUT))
    enable = probe.subscribe(Float64, wires.AMPLIFIER_ENABLE, rosutil.LATCHED_QOS)
    hv_voltage = probe.subscribe(Float64, '/hv_amplifier/voltage', rosutil.SENSOR_PUB_QOS)
    actuator = probe.subscribe(ActuatorState, '/sim/actuator_state', rosutil.RELIABLE_QOS)
    diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
    hv_all = {'auto_activate': auto_activate, **HV_TEST_DEFAULTS, **(hv_params or {})}
    if composed is None:
        composed = COMPOSED_BY_DEFAULT
    config = BenchConfig(
        composed=composed, controller=composed and controller_params is not None,
        nodes={'plant': NodeConfig(plant_params or {}), 'load_cell': NodeConfig(load_cell_params or {}),
               'hv_amplifier': NodeConfig(hv_all), 'force_controller': NodeConfig(controller_params or {})})
    started = graph.start_bench(config)
    plant, load_cell, hv = started['plant'], started['load_cell'], started['hv_amplifier']
    bench = SimBench(graph, plant, load_cell, hv, wrench, dac, enable, hv_voltage, actuator,
                     diagnostics)
    wrench.wait_count(50, timeout=60.0)
    if auto_activate and wait_armed:
        enable.wait_for(lambda m: m and m[-1].data > wires.ENABLE_THRESHOLD_V, 60.0,
                        'the amplifier enabled (armed)')
    return bench


def start_closed_loop(graph: RosGraph, controller_params: dict | None = None, *,
                      controller_env: dict | None = None, composed: bool | None = None):
    """The sim bench and a ``force_controller``; return (bench, controller, states inbox,
    set-point publisher) once the controller publishes states and hears set points.

    The controller starts first: its start-up burst of CPU would otherwise land on the
    running bench's 1 kHz loops (the HV driver arms only after a second of steady
    streaming). It runs with :data:`CONTROLLER_TEST_DEFAULTS` under ``controller_params``,
    in the graph's environment updated by ``controller_env`` (e.g. a ``PYTHONPATH`` with
    another package's control laws), beside the bench of :func:`start_sim_bench` (``composed``).
    """
    from deap_msgs.msg import ControllerState
    probe = graph.probe
    states = probe.subscribe(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
    controller = graph.launch('deap_control', 'force_controller',
                              params={**CONTROLLER_TEST_DEFAULTS, **(controller_params or {})},
                              env=controller_env)
    bench = start_sim_bench(graph, composed=composed)
    setpoint = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    probe.wait_for_subscribers(setpoint, 1, timeout=60.0)
    states.wait_count(100, timeout=60.0)
    return bench, controller, states, setpoint


def diagnostic_status(inbox: Inbox, name: str):
    """The newest ``/diagnostics`` status named ``name`` and its values as a dict, or (None, {})."""
    for array in reversed(inbox.snapshot()[0]):
        for status in array.status:
            if status.name == name:
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


def mean_force(inbox: Inbox, since_s: float) -> float:
    """Mean force.y of the wrenches received after monotonic time ``since_s``."""
    messages, times = inbox.snapshot()
    values = [m.wrench.force.y for m, t in zip(messages, times) if t >= since_s]
    assert values, 'no wrench received in the window'
    return math.fsum(values) / len(values)


def command_until_held(publisher, board, v_sig_v: float, timeout: float = 10.0) -> None:
    """Publish ``v_sig_v`` on the HV driver's command topic until the fake amplifier board
    (:class:`deap_driver.fake_board.FakeAmplifier`) is enabled and holds it."""
    millivolts = round(v_sig_v * 1000.0)
    deadline = time.monotonic() + timeout
    while not (board.state.enabled and board.state.millivolts == millivolts):
        publisher.publish(Float64(data=v_sig_v))
        board.wait_for(lambda: board.state.millivolts == millivolts, 0.02)
        assert time.monotonic() < deadline, board.state
