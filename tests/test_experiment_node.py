"""The experiment node as a process: waits for the bench, plays a profile, ends with a code.

Most tests stand in for the bench with the test's probe (load-cell, controller,
HV monitor and diagnostics publishers on timers, subscribers on the profile's
topic), so that exactly what the node sends can be checked; one plays an
open-loop ramp against the simulated bench (plant and both drivers as
processes) and stops at the film's breakdown.
"""

import signal
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64, String

from deap_bench.experiment_node import EXIT_ABORTED, EXIT_BAD_CONFIG, EXIT_BENCH_NOT_UP, EXIT_DONE, EXIT_INTERRUPTED
from deap_bench.profiles import profile_from_yaml
from deap_common import rosutil
from deap_msgs.msg import ControllerState
from deap_testing.benchgraph import start_sim_bench


def write_profile(tmp_path: Path, data: dict, name: str = 'profile.yaml') -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path



class FakeBench:
    """The probe plays the bench: load cell, controller, HV monitor and HV diagnostics."""

    def __init__(self, probe, *, hv_state: str = 'armed') -> None:
        self.probe = probe
        self.hv_state = hv_state
        self.fault = ('NONE', '')
        self._wrench = probe.publisher(WrenchStamped, '/load_cell/wrench', rosutil.SENSOR_PUB_QOS)
        self._state = probe.publisher(ControllerState, '/controller/state', rosutil.RELIABLE_QOS)
        self._hv = probe.publisher(Float64, '/hv_amplifier/voltage', rosutil.SENSOR_PUB_QOS)
        self._diag = probe.publisher(DiagnosticArray, '/diagnostics', 10)
        self.diagnostics_sent = probe.subscribe(DiagnosticArray, '/diagnostics', 10)
        self._timers = []

    def start(self) -> None:
        node = self.probe.node
        self._timers = [node.create_timer(0.01, self._sensors), node.create_timer(0.05, self._diagnostics)]

    def _sensors(self) -> None:
        w = WrenchStamped()
        w.wrench.force.y = 4.5
        self._wrench.publish(w)
        self._state.publish(ControllerState(controller_type='pid'))
        self._hv.publish(Float64(data=210.0))

    def _diagnostics(self) -> None:
        code, reason = self.fault
        values = [KeyValue(key='state', value='fault' if code != 'NONE' else self.hv_state),
                  KeyValue(key='fault_code', value=code), KeyValue(key='fault_reason', value=reason)]
        self._diag.publish(DiagnosticArray(status=[DiagnosticStatus(name='hv_amplifier', values=values)]))


def runs(values: list[float]) -> list[tuple[float, int]]:
    """Consecutive equal values collapsed: [(value, how many)]."""
    out: list[list] = []
    for v in values:
        if out and out[-1][0] == v:
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [tuple(r) for r in out]


def test_staircase_waits_for_the_bench_then_plays_the_levels(ros_graph, tmp_path):
    levels = [4.3, 4.0, 3.7]
    path = write_profile(tmp_path, {'type': 'staircase', 'name': 'short', 'levels_n': levels,
                                    'dwell_s': 0.6, 'lead_in_s': 0.6})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    profile_early = probe.subscribe(String, '/experiment/profile', rosutil.LATCHED_QOS)
    bench = FakeBench(probe)
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path), 'rate_hz': 50.0})

    # nothing is published while the bench is missing
    exp.wait_output('waiting for: the load cell streaming')
    assert len(setpoints) == 0
    assert 'the controller publishing /controller/state' in exp.output()
    assert 'the HV driver armed' in exp.output()
    bench.start()
    assert exp.wait(30.0) == EXIT_DONE, exp.output()

    values = [m.data for m in setpoints.wait_count(1, 1.0)]
    collapsed = runs(values)
    assert [v for v, _ in collapsed] == levels
    # 0.6 s per level at 50 Hz: about 30 messages each (fewer if the machine is busy)
    assert all(8 <= n <= 32 for _, n in collapsed), collapsed
    # the level changes arrive 0.6 s apart
    _, times = setpoints.snapshot()
    changes = [times[i] for i in range(1, len(values)) if values[i] != values[i - 1]]
    gap = changes[1] - changes[0]
    assert 0.45 < gap < 0.8, gap
    out = exp.output()
    assert 'bench up after' in out and 'level 3/3' in out and 'the set point stays at 3.7 N' in out

    # the profile, as YAML that loads back, latched: a late subscriber gets it too
    text = profile_early.wait_count(1, 5.0)[0].data
    loaded = profile_from_yaml(text)
    assert loaded.name == 'short' and loaded.levels == tuple(levels)
    assert loaded.fields['dwell_s'] == 0.6 and loaded.fields['lead_in_s'] == 0.6


def test_profile_is_latched_for_a_late_recorder(ros_graph, tmp_path):
    path = write_profile(tmp_path, {'type': 'step', 'name': 'late', 'from_n': 4.0, 'to_n': 3.5,
                                    'step_at_s': 0.2, 'hold_s': 30.0})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    FakeBench(probe).start()
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path), 'time_scale': 0.5})
    setpoints.wait_for(lambda m: any(x.data == 3.5 for x in m), 20.0, 'the step to 3.5 N')
    late = probe.subscribe(String, '/experiment/profile', rosutil.LATCHED_QOS)
    profile = profile_from_yaml(late.wait_count(1, 10.0)[0].data)
    # time_scale 0.5 is applied to what is published
    assert (profile.fields['step_at_s'], profile.fields['hold_s']) == (0.1, 15.0)
    # SIGINT: a set-point profile stops publishing and exits with 130
    exp.signal(signal.SIGINT)
    assert exp.wait(10.0) == EXIT_INTERRUPTED
    assert 'interrupted at' in exp.output()


def test_waits_for_the_recorder_when_asked(ros_graph, tmp_path):
    path = write_profile(tmp_path, {'type': 'step', 'name': 'rec', 'from_n': 4.0, 'to_n': 3.5,
                                    'step_at_s': 0.2, 'hold_s': 0.2})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    FakeBench(probe).start()
    exp = ros_graph.launch('deap_bench', 'experiment',
                           params={'profile_file': str(path), 'wait_for_recorder': True})
    exp.wait_output('a recorder subscribed to /experiment/profile')
    assert len(setpoints) == 0
    probe.subscribe(String, '/experiment/profile', rosutil.LATCHED_QOS)  # the "recorder"
    assert exp.wait(30.0) == EXIT_DONE, exp.output()
    assert [v for v, _ in runs([m.data for m in setpoints.snapshot()[0]])] == [4.0, 3.5]


def test_waits_for_the_start_call(ros_graph, tmp_path):
    from std_srvs.srv import Trigger
    path = write_profile(tmp_path, {'type': 'step', 'name': 'go', 'from_n': 4.0, 'to_n': 3.5,
                                    'step_at_s': 0.2, 'hold_s': 0.2})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    bench = FakeBench(probe)
    bench.fault = ('COMMAND_TIMEOUT', 'no command for 0.6 s')  # being cleared by the script
    bench.start()
    exp = ros_graph.launch('deap_bench', 'experiment',
                           params={'profile_file': str(path), 'wait_for_start': True, 'bench_timeout_s': 1.0})
    exp.wait_output('waiting for a call of /experiment/start')
    # neither the fault nor the bench timeout counts before the call
    bench.diagnostics_sent.wait_count(30, 10.0)  # 1.5 s of diagnostics, past bench_timeout_s
    assert exp.alive() and len(setpoints) == 0
    bench.fault = ('NONE', '')
    reply = probe.call(Trigger, '/experiment/start', Trigger.Request())
    assert reply.success and 'starts as soon as the bench is up' in reply.message
    assert exp.wait(30.0) == EXIT_DONE, exp.output()
    assert [v for v, _ in runs([m.data for m in setpoints.snapshot()[0]])] == [4.0, 3.5]
    again = probe.call(Trigger, '/experiment/start', Trigger.Request()) if exp.alive() else None
    assert again is None  # the node is gone once the profile is done


def test_aborts_on_an_hv_fault_during_a_setpoint_profile(ros_graph, tmp_path):
    path = write_profile(tmp_path, {'type': 'step', 'name': 'f', 'from_n': 4.0, 'to_n': 3.0,
                                    'step_at_s': 30.0, 'hold_s': 1.0})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    bench = FakeBench(probe)
    bench.start()
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path)})
    setpoints.wait_count(3, 30.0)
    bench.fault = ('BREAKDOWN', 'force jump of 1.2 N')
    assert exp.wait(10.0) == EXIT_ABORTED, exp.output()
    assert 'aborted at' in exp.output() and 'BREAKDOWN: force jump of 1.2 N' in exp.output()
    assert all(m.data == 4.0 for m in setpoints.snapshot()[0])  # the step never came


def test_refuses_to_start_on_a_latched_fault(ros_graph, tmp_path):
    path = write_profile(tmp_path, {'type': 'step', 'name': 'f', 'from_n': 4.0, 'to_n': 3.0,
                                    'step_at_s': 1.0, 'hold_s': 1.0})
    probe = ros_graph.probe
    setpoints = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    bench = FakeBench(probe)
    bench.fault = ('COMMAND_TIMEOUT', 'no command for 0.6 s')
    bench.start()
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path)})
    assert exp.wait(30.0) == EXIT_BENCH_NOT_UP, exp.output()
    assert 'latched fault (COMMAND_TIMEOUT: no command for 0.6 s)' in exp.output()
    assert '/hv_amplifier/reset' in exp.output()
    assert len(setpoints) == 0


def test_profile_topic_is_the_recorders():
    from deap_bag import run_info
    from deap_bench.experiment_node import PROFILE_TOPIC
    assert PROFILE_TOPIC == run_info.PROFILE_TOPIC == '/experiment/profile'


def test_gives_up_when_the_bench_does_not_come_up(ros_graph):
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile': 'step', 'bench_timeout_s': 1.0})
    assert exp.wait(30.0) == EXIT_BENCH_NOT_UP
    out = exp.output()
    assert 'did not come up within 1 s; still missing: the load cell streaming' in out
    assert 'a subscriber on /force_setpoint (the controller)' in out


BAD_CONFIGURATIONS = [
    ({}, 'give exactly one of profile:=NAME'),
    ({'profile': 'step', 'profile_file': '/tmp/x.yaml'}, 'give exactly one of'),
    ({'profile': 'no_such_profile'}, "no built-in profile 'no_such_profile'"),
    ({'profile_file': '/nonexistent/p.yaml'}, 'cannot read it'),
    ({'profile': 'step', 'time_scale': 0.0}, 'time_scale out of range'),
]


def test_bad_configuration_exits_with_a_reason(ros_graph):
    processes = [ros_graph.launch('deap_bench', 'experiment', params=params) for params, _ in BAD_CONFIGURATIONS]
    for process, (params, message) in zip(processes, BAD_CONFIGURATIONS):
        assert process.wait(30.0) == EXIT_BAD_CONFIG, params
        assert message in process.output(), (params, process.output())


def test_voltage_ramp_sigint_commands_zero(ros_graph, tmp_path):
    path = write_profile(tmp_path, {'type': 'voltage_ramp', 'name': 'slow', 'v_sig_from_v': 0.0,
                                    'v_sig_to_v': 2.0, 'duration_s': 60.0})
    probe = ros_graph.probe
    commands = probe.subscribe(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    FakeBench(probe).start()
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path)})
    commands.wait_for(lambda m: m and m[-1].data > 0.02, 30.0, 'the ramp under way')
    exp.signal(signal.SIGINT)
    assert exp.wait(10.0) == EXIT_INTERRUPTED
    values = [m.data for m in commands.snapshot()[0]]
    assert values[-1] == 0.0 and max(values) > 0.02
    assert values[:-1] == sorted(values[:-1])  # a rising ramp until then
    assert 'interrupted at' in exp.output() and 'commanded 0 V' in exp.output()


def test_open_loop_ramp_stops_at_breakdown(ros_graph, tmp_path):
    # V_sig 6 -> 7.5 V in 3 s: through Eq. 12 the model's breakdown (7.5 kV, V_sig 6.807 V)
    # comes (6.807 - 6) / 1.5 * 3 = 1.6 s into the ramp
    path = write_profile(tmp_path, {'type': 'voltage_ramp', 'name': 'to_breakdown', 'v_sig_from_v': 6.0,
                                    'v_sig_to_v': 7.5, 'duration_s': 3.0})
    commands = ros_graph.probe.subscribe(Float64, '/hv_amplifier/command', rosutil.RELIABLE_QOS)
    # the node first (it waits for the bench): its start-up burst of CPU does not land on the
    # running bench, whose load-cell watchdog (0.2 s) a busy 2-core machine can trip
    exp = ros_graph.launch('deap_bench', 'experiment', params={'profile_file': str(path),
                                                               'bench_timeout_s': 60.0})
    exp.wait_output('waiting for the bench')
    bench = start_sim_bench(ros_graph, hv_params={'v_kv_max_v': 10000.0})
    assert exp.wait(60.0) == EXIT_DONE, exp.output()
    out = exp.output()
    assert 'breakdown (' in out and 'profile done' not in out
    values = [m.data for m in commands.wait_count(10, 5.0)]
    assert values[-1] == 0.0  # 0 V commanded at the end
    v_sig_at_stop = max(values)
    assert v_sig_at_stop == pytest.approx((7500.0 - 210.0) / 1071.0, abs=0.2)
    # the ground truth saw it, at a voltage near the model's 7.5 kV
    states = bench.actuator.wait_for(lambda m: any(s.breakdown for s in m), 5.0, 'breakdown')
    first = next(i for i, s in enumerate(states) if s.breakdown)
    assert 7200.0 < max(s.voltage_v for s in states[:first]) < 7800.0
