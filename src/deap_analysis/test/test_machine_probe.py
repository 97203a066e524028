"""The machine probe (``deap_common.machine_probe``): its interval logic, its processes, and the report's use of it.

A pause of the whole machine is simulated by stopping every probe process at
once (SIGSTOP, then SIGCONT): to the probes that is what a host that does not
run the virtual CPUs looks like. No ROS here.
"""

from __future__ import annotations

import math
import os
import signal
import tempfile
import time

import pytest

from deap_analysis import analyze_run, load_run
from deap_analysis.metrics import largest_gap_window
from deap_common.machine_probe import (
    RESULT_FILE,
    MachineProbe,
    ProbeResult,
    _read_all,
    covered_s,
    cpu_steal_s,
    cpu_times_s,
    intersect,
    machine_pauses,
    merge,
)


def test_merge_and_intersect():
    assert merge([(5.0, 6.0), (1.0, 2.0), (1.5, 3.0)]) == [(1.0, 3.0), (5.0, 6.0)]
    assert merge([]) == []
    assert intersect([(0.0, 2.0), (3.0, 5.0)], [(1.0, 4.0)]) == [(1.0, 2.0), (3.0, 4.0)]
    assert intersect([(0.0, 1.0)], [(1.0, 2.0)]) == []          # touching is not overlapping
    assert covered_s((0.5, 3.5), [(0.0, 1.0), (3.0, 4.0)]) == pytest.approx(1.0)
    assert covered_s((10.0, 11.0), [(0.0, 1.0)]) == 0.0


def test_a_machine_pause_is_every_cpu_late_at_once():
    late = {0: [(1.000, 1.030), (5.0, 5.010)], 1: [(1.010, 1.040), (7.0, 7.010)]}
    assert machine_pauses(late) == [(1.010, 1.030)]               # CPU 0 alone at 5 s, CPU 1 alone at 7 s
    assert machine_pauses(late, min_s=0.025) == []
    assert machine_pauses({0: [(1.0, 2.0)]}) == [(1.0, 2.0)]      # one CPU: its late wake-ups
    assert machine_pauses({}) == []


def test_the_result_survives_its_file(tmp_path):
    result = ProbeResult(priority=99, threshold_s=0.002, duration_s=12.0,
                         per_cpu={0: {'wakeups': 12000, 'max_ms': 30.0, 'over_ms': {'1': 3, '5': 2, '20': 1},
                                      'steal_s': 0.25, 'idle_s': 1.5},
                                  1: {'wakeups': 12000, 'max_ms': 25.0, 'over_ms': {'1': 2, '5': 1, '20': 1}}},
                         late={0: [(100.0, 100.030)], 1: [(100.005, 100.025)]})
    result.write(tmp_path / 'probe.json')
    back = ProbeResult.read(tmp_path / 'probe.json')
    assert back == result
    assert back.pauses == [(100.005, 100.025)]
    assert back.longest_pause_s == pytest.approx(0.020)
    assert back.latest_wakeup_s == pytest.approx(0.030)
    assert back.pause_in_s((100.0, 100.010)) == pytest.approx(0.005)
    assert 'SCHED_FIFO 99' in back.summary() and 'the longest 20.0 ms' in back.summary()
    assert back.steal_s == pytest.approx(0.25) and 'steal 0.25 s' in back.summary()   # CPU 1: not known
    assert back.idle_s == pytest.approx(1.5) and 'idle 1.5 s' in back.summary()
    assert ProbeResult(priority=99, threshold_s=0.002).idle_s is None
    # a run folder: the file by its name, None where there is none or it is not a result
    result.write(tmp_path / RESULT_FILE)
    assert ProbeResult.read_run_folder(tmp_path) == result
    assert ProbeResult.read_run_folder(tmp_path / 'absent') is None
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / RESULT_FILE).write_text('{"priority": 99}\n')
    assert ProbeResult.read_run_folder(tmp_path / 'bad') is None


def test_steal_and_idle_time_are_read_from_the_cpus_line(tmp_path):
    stat = tmp_path / 'stat'
    ticks = os.sysconf('SC_CLK_TCK')
    stat.write_text('cpu  10 0 5 100 0 0 0 7 0 0\n'
                    f'cpu0 5 0 2 50 0 0 0 {3 * ticks} 0 0\n'
                    'cpu1 5 0 3 50 0 0 0 4 0 0\n')
    assert cpu_steal_s(0, stat) == pytest.approx(3.0)
    assert cpu_steal_s(1, stat) == pytest.approx(4 / ticks)
    assert cpu_steal_s(2, stat) is None                              # no such CPU
    assert cpu_times_s(0, stat)['idle'] == pytest.approx(50 / ticks)   # idle and iowait
    stat.write_text('cpu0 5 0 2 50 6 0 0\n')
    assert cpu_times_s(0, stat) == {'idle': pytest.approx(56 / ticks)}  # no steal figure
    assert cpu_times_s(2, stat) == {}
    stat.write_text('cpu0 5 0 2 50\n')
    assert cpu_steal_s(0, stat) is None                              # a kernel without the figure
    assert cpu_steal_s(0, tmp_path / 'absent') is None
    assert cpu_steal_s(0) is None or cpu_steal_s(0) >= 0.0           # this machine's


def test_the_probe_refuses_bad_settings():
    with pytest.raises(ValueError, match='0-99'):
        MachineProbe(priority=100)
    with pytest.raises(ValueError, match='threshold_s'):
        MachineProbe(priority=0, threshold_s=0.0)


def test_stopping_every_probe_at_once_is_seen_as_a_machine_pause():
    """The probes on every CPU, at the normal priority (no rights needed), stopped together for 80 ms."""
    probe = MachineProbe(priority=0, threshold_s=0.010).start()
    try:
        procs = list(probe._procs)
        pids = [p.pid for p in procs]
        assert len(pids) == len(probe.cpus) >= 1
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        t_stop = time.time()
        time.sleep(0.08)                 # the pause being simulated, not a wait for anything
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
        t_cont = time.time()
    finally:
        result = probe.stop()
    assert result is probe.result and sorted(result.per_cpu) == probe.cpus
    for summary in result.per_cpu.values():
        assert summary['wakeups'] >= 250 and summary['max_ms'] >= 70.0
    pauses = [p for p in result.pauses if p[1] - p[0] > 0.05]
    assert len(pauses) == 1, result.pauses
    lo, hi = pauses[0]
    assert t_stop - 0.01 <= lo and hi <= t_cont + 0.05, (t_stop, lo, hi, t_cont)
    assert all(p.poll() is not None for p in procs)   # nothing left running


def test_a_probe_that_is_late_at_every_wake_up_is_never_held_up_by_its_own_output():
    """A threshold below any wake-up's lateness: a line every 1 ms, 3 s long (about 190 KB,
    three pipes' worth). Written to a pipe nobody read before the stop, it blocked the probe
    once the pipe was full, and the blocked write was a late wake-up of seconds."""
    probe = MachineProbe(priority=0, threshold_s=1e-9, cpus=[min(os.sched_getaffinity(0))]).start()
    time.sleep(3.0)                      # the run being measured, not a wait for anything
    result = probe.stop()
    late = result.late[probe.cpus[0]]
    assert len(late) >= 1000 and result.per_cpu[probe.cpus[0]]['wakeups'] >= 1000
    assert max(hi - lo for lo, hi in late) < 1.0, max(hi - lo for lo, hi in late)


class _ProbeWritingAtEveryChance:
    """A probe's file whose probe writes a line whenever the reader moves the shared offset: a
    probe on a real-time priority preempts its reader anywhere, between a seek and a read too."""

    LINE = b'{"from_s": 1.0, "to_s": 2.0}\n'

    def __init__(self, file) -> None:
        self.file = file

    def fileno(self) -> int:
        return self.file.fileno()

    def seek(self, *args):
        at = self.file.seek(*args)
        os.write(self.file.fileno(), self.LINE)   # the probe's fd shares this offset
        return at

    def read(self, *args):
        return self.file.read(*args)


def test_reading_a_probe_s_file_never_loses_its_ready_line():
    """The probe writes through a copy of the reader's descriptor (one file offset for both).
    Read with a seek(0), a line the probe writes between that seek and the read goes over its
    ready line, and the probe seems never to start."""
    with tempfile.TemporaryFile('w+', encoding='utf-8') as file:
        os.write(file.fileno(), b'{"ready": true}\n')
        out = _ProbeWritingAtEveryChance(file)
        for _ in range(3):
            assert _read_all(out).startswith('{"ready": true}\n')
            os.write(file.fileno(), out.LINE)     # the probe's next late wake-up, at its offset
        lines = _read_all(out).splitlines()
    assert lines == ['{"ready": true}', *[out.LINE.decode().strip()] * 3]


def test_a_step_says_how_much_of_its_largest_gap_the_machine_was_paused(tmp_path):
    from deap_analysis.synthetic import write_staircase_run
    bag = write_staircase_run(tmp_path / 'pid', duration_s=3.0, rate_hz=500.0, initial_n=4.3,
                              steps=((1.0, 4.0), (2.0, 3.7)), kind='first_order', tau_s=0.05)
    run = load_run(bag)
    plain = analyze_run(run)
    assert all(math.isnan(s.machine_pause_s) for s in plain.steps)      # not probed: unknown
    assert analyze_run(run, machine_pauses=[]).steps[0].machine_pause_s == 0.0
    everything = [(run.start_ns * 1e-9 - 10.0, run.start_ns * 1e-9 + 100.0)]
    for s in analyze_run(run, machine_pauses=everything).steps:
        assert s.machine_pause_s == pytest.approx(s.max_loop_gap_s, abs=1e-6)   # system time: 0.2 µs steps
        assert s.max_loop_gap_s == pytest.approx(0.002, abs=1e-6)


def test_the_largest_gap_window_names_where_the_gap_opens():
    import numpy as np
    t = np.arange(10) * 0.001
    stamps = t.copy()
    stamps[5:] += 0.020
    opens, gap = largest_gap_window(t, stamps, 0.0, 1.0)
    assert opens == pytest.approx(0.004) and gap == pytest.approx(0.021)
    assert all(math.isnan(x) for x in largest_gap_window(t, stamps, 5.0, 6.0))


def test_analyze_reads_the_probe_of_the_run_folder(tmp_path, capsys):
    """``analyze BAG`` takes the demo's machine_probe.json from the run folder the bag lies in."""
    from deap_analysis.cli import main as analyze
    from deap_analysis.synthetic import write_staircase_run
    bag = write_staircase_run(tmp_path / 'run' / 'pid', duration_s=3.0, rate_hz=500.0, initial_n=4.3,
                              steps=((1.0, 4.0), (2.0, 3.7)), kind='first_order', tau_s=0.05)

    def last_two_cells() -> list[list[str]]:
        assert analyze([str(bag), '--out', str(tmp_path / 'figures')]) == 0
        rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith('| 0 ')
                or line.startswith('| 1 ')]
        return [[c.strip() for c in row.strip('|').split('|')][-2:] for row in rows]

    assert last_two_cells() == [['2', '—'], ['2', '—']]       # no probe file: not probed
    start_s = load_run(bag).start_ns * 1e-9
    ProbeResult(priority=99, threshold_s=0.002, per_cpu={0: {'wakeups': 1, 'max_ms': 1.0, 'over_ms': {}}},
                late={0: [(start_s - 1.0, start_s + 10.0)]}).write(tmp_path / 'run' / 'machine_probe.json')
    assert last_two_cells() == [['2', '2'], ['2', '2']]       # the whole run inside a pause
