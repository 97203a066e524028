"""Property tests of the firmware core built for the host, and of the fake board's copy of it.

Hypothesis draws sequences of commands (``V`` values valid and invalid, ``E 0``/``E 1``,
``R``, junk lines), time steps (ticks the main loop runs, stalls it does not) and
over-current / over-voltage readings of the monitors. Each sequence runs on the core
(firmware/tests/core_shell.c, one ``trace`` line per tick) and on
``deap_driver.fake_board.BoardCore`` tick by tick; at every tick:

* both agree: the same enable line, output, DAC code and fault, and the same lines sent;
* the output is never above the compiled limit (10000 mV, DAC code 4000);
* it never rises faster than the compiled slew limit between two observations (falls,
  e.g. to 0 on a fault, are allowed);
* a fault has set the output to 0 and disabled it in the same tick it appears;
* after a fault nothing is energised unless an ``R`` and then an ``E 1`` came since;
* the watchdog fires at the first poll after its deadline (the last valid ``V`` plus the
  watchdog period; at once when enabled without a ``V`` since power-up or ``R``), and
  never before it.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deap_driver.fake_board import BoardCore, BoardLimits
from deap_driver.protocol import (
    EnableCommand,
    LineFramer,
    Rejected,
    ResetCommand,
    VoltageCommand,
    frame,
    parse_amplifier_command,
)
from deap_testing.board_vectors import CoreShell
from deap_testing.firmware_build import build_firmware
from deap_testing.sim_board import DAC_FULL_SCALE_MV

LIMITS = BoardLimits()
MAX_MV = 10000
MAX_DAC = 4000


def dac_code(mv: int) -> int:
    return min(4095, (mv * 4096 + DAC_FULL_SCALE_MV // 2) // DAC_FULL_SCALE_MV)


def _with_checksum(draw, payload: bytes) -> bytes:
    kind = draw(st.sampled_from(['none', 'none', 'good', 'bad']))
    if kind == 'none':
        return payload
    line = frame(payload, with_checksum=True)[:-1]
    if kind == 'bad':
        line = line[:-1] + (b'0' if line[-1:] != b'0' else b'1')
    return line


@st.composite
def command_lines(draw) -> bytes:
    choice = draw(st.sampled_from(['V', 'V', 'V', 'Vbad', 'E1', 'E1', 'E0', 'R', 'junk']))
    if choice == 'V':
        payload = b'V %d' % draw(st.integers(0, MAX_MV))
    elif choice == 'Vbad':
        payload = draw(st.sampled_from([b'V %d' % draw(st.integers(MAX_MV + 1, 99999)),
                                        b'V -1', b'V 1x', b'V', b'V  5', b'V 100000',
                                        b'v 100', b'V 1.5']))
    elif choice == 'E1':
        payload = b'E 1'
    elif choice == 'E0':
        payload = b'E 0'
    elif choice == 'R':
        payload = b'R'
    else:
        payload = draw(st.binary(min_size=0, max_size=70).filter(lambda b: b'\n' not in b))
    return _with_checksum(draw, payload) + b'\n'


steps = st.one_of(
    st.tuples(st.just('send'), command_lines()),
    st.tuples(st.just('trace'), st.integers(1, 120)),
    st.tuples(st.just('trace'), st.integers(400, 650)),
    st.tuples(st.just('stall'), st.integers(1, 60)),
    st.tuples(st.just('current'), st.sampled_from(
        [0, 0, 150_000, LIMITS.over_current_na, LIMITS.over_current_na + 1, 900_000, -5])),
    st.tuples(st.just('hv'), st.sampled_from(
        [0, 0, 50_000, LIMITS.over_voltage_dv, LIMITS.over_voltage_dv + 1, 120_000])),
)


class Lockstep:
    """The core and its Python copy, run side by side, with the properties checked."""

    def __init__(self, shell: CoreShell) -> None:
        self.shell = shell
        self.py = BoardCore(LIMITS, with_checksum=True)
        self.py_lines = [self.py.banner()]
        self.framer = LineFramer(sync=False)
        self.tick = 0
        self.hv_dv = self.na = 0
        self.prev = (0, 0)                  # (tick, output_mv) of the last observation
        self.enabled_before = False
        # the test's own account of the rules
        self.fed = False
        self.last_v = 0
        self.faulted = False
        self.r_since_fault = True
        self.e1_since_r = False
        self.observations = 0
        self.faults_seen: list[str] = []

    def lines(self) -> None:
        core = [line + b'\n' for line in self.shell.call('amp')]
        assert core == self.py_lines, (core, self.py_lines)
        self.py_lines = []

    def observe(self, tick: int, enabled: bool, output_mv: int, dac: int, fault: str,
                polled: bool) -> None:
        py = self.py
        assert (enabled, output_mv, dac, fault) == (
            py.enabled, py.output_mv, dac_code(py.output_mv), py.fault), (tick, py.__dict__)
        assert 0 <= output_mv <= MAX_MV and dac <= MAX_DAC
        last_tick, last_mv = self.prev
        assert output_mv - last_mv <= LIMITS.slew_mv_per_ms * (tick - last_tick), \
            (tick, last_tick, output_mv, last_mv)
        new_fault = fault and not self.faulted
        if fault:
            assert not enabled and output_mv == 0 and dac == 0, (tick, fault)
        if polled and self.enabled_before:
            overdue = not self.fed or tick - self.last_v > LIMITS.watchdog_ms
            if overdue:
                assert fault == 'WD', (tick, self.last_v, fault)
            elif new_fault:
                assert fault in ('OC', 'OV'), (tick, self.last_v, fault)
        if new_fault:
            self.faults_seen.append(fault)
            self.r_since_fault = self.e1_since_r = False
        self.faulted = bool(fault)
        if enabled or output_mv:
            assert self.r_since_fault and self.e1_since_r, (tick, 'energised after a fault')
        self.prev = (tick, output_mv)
        self.enabled_before = enabled
        self.observations += 1

    def state(self) -> None:
        (line,) = self.shell.call('state')
        f = dict(item.split(b'=') for item in line.split()[1:])
        self.observe(self.tick, f[b'enabled'] == b'1', int(f[b'output_mv']), int(f[b'dac']),
                     f[b'fault'].decode().strip('-'), polled=False)

    def send(self, data: bytes) -> None:
        self.shell.call(f'feed {data.hex()}')
        for item in self.framer.feed(data):
            command = item if isinstance(item, Rejected) else parse_amplifier_command(item)
            self.py_lines += self.py.command(command, self.tick)
            if isinstance(command, ResetCommand):
                self.fed, self.r_since_fault, self.e1_since_r = False, True, False
            elif isinstance(command, VoltageCommand) and not self.py.fault:
                self.fed, self.last_v = True, self.tick
            elif command == EnableCommand(True) and self.r_since_fault and not self.py.fault:
                self.e1_since_r = True
        self.state()
        self.lines()

    def _read(self) -> tuple[int, int]:
        return self.hv_dv, self.na

    def trace(self, ms: int) -> None:
        for line in self.shell.call(f'trace {ms}'):
            _, tick, enabled, output_mv, dac, fault = line.split()
            self.tick += 1
            assert int(tick) == self.tick
            self.py_lines += self.py.poll(self.tick, self._read)
            self.observe(self.tick, enabled == b'1', int(output_mv), int(dac),
                         fault.decode().strip('-'), polled=True)
        self.lines()

    def stall(self, ticks: int) -> None:
        self.shell.call(f'stall {ticks}')
        self.tick += ticks
        self.py_lines += self.py.poll(self.tick, self._read)
        (line,) = self.shell.call('state')
        f = dict(item.split(b'=') for item in line.split()[1:])
        self.observe(self.tick, f[b'enabled'] == b'1', int(f[b'output_mv']), int(f[b'dac']),
                     f[b'fault'].decode().strip('-'), polled=True)
        self.lines()

    def monitors(self, hv_dv: int, na: int) -> None:
        self.hv_dv, self.na = hv_dv, na
        self.shell.call(f'monitor {hv_dv} {na}')


@pytest.fixture(scope='module')
def firmware():
    return build_firmware()


def _run(firmware, sequence) -> Lockstep:
    shell = CoreShell(firmware.core_shell)
    try:
        run = Lockstep(shell)
        run.lines()
        for kind, arg in sequence:
            if kind == 'send':
                run.send(arg)
            elif kind == 'trace':
                run.trace(arg)
            elif kind == 'stall':
                run.stall(arg)
            elif kind == 'current':
                run.monitors(run.hv_dv, arg)
            else:
                run.monitors(arg, run.na)
        return run
    finally:
        shell.close()


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sequence=st.lists(steps, min_size=1, max_size=40))
def test_random_sequences_keep_every_rule_on_the_core_and_the_fake(firmware, sequence) -> None:
    _run(firmware, sequence)


# a sequence that arms the board first, so that the random part starts from live output
ARMED = [('send', b'V 4000\n'), ('send', b'E 1\n'), ('trace', 50)]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sequence=st.lists(steps, min_size=1, max_size=40))
def test_random_sequences_from_a_live_output(firmware, sequence) -> None:
    run = _run(firmware, ARMED + sequence)
    assert run.observations > 50


def test_the_properties_catch_what_they_claim(firmware) -> None:
    """The checks see each rule at work at least once: a ramp, every fault, a refused E 1,
    a reset and a re-enable (so the random tests above are not vacuous)."""
    run = _run(firmware, [
        ('send', b'V 10000\n'), ('send', b'E 1\n'), ('trace', 120),        # ramp to full scale
        ('current', LIMITS.over_current_na + 1), ('trace', 10),             # OC
        # (the board reads its monitors every 10 ms: a reading still above the trip trips
        # an E 1 again, so the readings fall back first)
        ('current', 0), ('trace', 10), ('send', b'E 1\n'), ('send', b'R\n'),   # E 1 refused
        ('send', b'V 1000\n'), ('send', b'E 1\n'), ('trace', 20),
        ('hv', LIMITS.over_voltage_dv + 1), ('trace', 10), ('hv', 0),      # OV
        ('trace', 10), ('send', b'R\n'), ('send', b'E 1\n'), ('trace', 2),   # WD: no V since R
        ('send', b'R\n'), ('send', b'V 500\n'), ('send', b'E 1\n'), ('trace', 500),
        ('stall', 1),                                                        # WD at 501 ticks
    ])
    assert run.faults_seen == ['OC', 'OV', 'WD', 'WD']
    assert run.py.rejected == 0
