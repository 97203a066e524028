"""The acquisition-board firmware: its build, and its hardware-free core on the host.

The core (firmware/core: line framing and parsing, formatting, the safety state
machine, the sample scheduler) is compiled with the host compiler into a test
shell and driven with the shared vectors of firmware/tests/vectors.json. The
same vectors run against the Python fake board, so the firmware and the fake
cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from deap_driver.protocol import (
    MAX_LINE_BYTES,
    BoardMode,
    BoardState,
    InfoLine,
    LineFramer,
    LoadCellStreamDecoder,
    MonitorLine,
    Reject,
    Rejected,
    format_load_cell_line,
    format_monitor_line,
    parse_amplifier_command,
    parse_amplifier_line,
    parse_load_cell_line,
)
from deap_testing.board_vectors import CoreShell, FakeBoardBackend, load_vectors, outcome, run_sequence, to_bytes
from deap_testing.firmware_build import FirmwareBuild, build_firmware

VECTORS = load_vectors()
SEQUENCES = VECTORS['sequences']


@pytest.fixture(scope='module')
def firmware() -> FirmwareBuild:
    return build_firmware()


@pytest.fixture
def core(firmware: FirmwareBuild) -> Iterator[CoreShell]:
    shell = CoreShell(firmware.core_shell)
    yield shell
    shell.close()


@pytest.fixture
def fake() -> Iterator[FakeBoardBackend]:
    backend = FakeBoardBackend()
    yield backend
    backend.close()


# ---------------------------------------------------------------- the build

def test_image_is_an_avr_elf_and_fits_the_atmega2560(firmware: FirmwareBuild) -> None:
    header = firmware.elf.read_bytes()[:20]
    assert header[:4] == b'\x7fELF'
    assert int.from_bytes(header[18:20], 'little') == 83          # EM_AVR
    assert firmware.hex.read_text().startswith(':')
    assert firmware.flash_limit == 256 * 1024 - 8 * 1024         # minus the bootloader
    assert firmware.ram_limit <= 8 * 1024
    assert 0 < firmware.flash_bytes <= firmware.flash_limit
    assert 0 < firmware.ram_bytes <= firmware.ram_limit
    print(f'firmware: flash {firmware.flash_bytes} B, RAM {firmware.ram_bytes} B')


# ---------------------------------------------------------------- line vectors

@pytest.mark.parametrize('vector', VECTORS['commands'], ids=lambda v: repr(v['line'])[:40])
def test_command_vector_on_the_core(core: CoreShell, vector: dict) -> None:
    ((result, required),) = core.parse(to_bytes(vector['line']) + b'\n')
    assert (result, required) == (vector['expect'], vector['expect_required'])


@pytest.mark.parametrize('vector', VECTORS['commands'], ids=lambda v: repr(v['line'])[:40])
def test_command_vector_on_the_fake_board(vector: dict) -> None:
    line = to_bytes(vector['line'])
    assert outcome(parse_amplifier_command(line)) == vector['expect']
    assert outcome(parse_amplifier_command(line, require_checksum=True)) == \
        vector['expect_required']


def _fake_framing(data: bytes) -> list[str]:
    events = []
    for item in LineFramer(sync=False).feed(data):
        events.append(outcome(item) if isinstance(item, Rejected)
                      else outcome(parse_amplifier_command(item)))
    return events


@pytest.mark.parametrize('vector', VECTORS['framing'], ids=lambda v: repr(v['bytes'])[:40])
def test_framing_vector_on_the_core_and_the_fake_board(core: CoreShell, vector: dict) -> None:
    data = to_bytes(vector['bytes'])
    assert [result for result, _ in core.parse(data)] == vector['events']
    assert _fake_framing(data) == vector['events']


def test_framing_byte_by_byte_equals_whole_stream(core: CoreShell) -> None:
    """The firmware gets bytes one at a time; the host framer gets chunks: same lines."""
    data = b''.join(to_bytes(v['bytes']) for v in VECTORS['framing'])
    events = [result for result, _ in core.parse(data)]
    framer = LineFramer(sync=False)
    items: list = []
    for byte in data:
        items += framer.feed(bytes([byte]))
    chunked = [outcome(i) if isinstance(i, Rejected) else outcome(parse_amplifier_command(i))
               for i in items]
    assert events == chunked == _fake_framing(data)
    assert 'reject:too_long' in events


@pytest.mark.parametrize('vector', VECTORS['load_cell_lines'], ids=lambda v: v['line'].strip())
def test_load_cell_line_format(core: CoreShell, vector: dict) -> None:
    expected = to_bytes(vector['line'])
    (line,) = core.call(f"fmt_lc {vector['t_us']} {vector['counts']} {int(vector['checksum'])}")
    assert line + b'\n' == expected
    assert format_load_cell_line(vector['t_us'], vector['counts'],
                                 with_checksum=vector['checksum']) == expected
    parsed = parse_load_cell_line(line, require_checksum=vector['checksum'])
    assert (parsed.t_us, parsed.counts) == (vector['t_us'], vector['counts'])


@pytest.mark.parametrize('vector', VECTORS['monitor_lines'], ids=lambda v: str(v['hv_dv']))
@pytest.mark.parametrize('with_checksum', [False, True])
def test_monitor_line_format(core: CoreShell, vector: dict, with_checksum: bool) -> None:
    (line,) = core.call(f"fmt_m {vector['hv_dv']} {vector['current_na']} {int(with_checksum)} "
                        f"{vector['state']}")
    mode, _, code = vector['state'].partition(' ')
    state = BoardState(BoardMode(mode), code)
    expected = MonitorLine(vector['hv_v'], vector['current_ua'] * 1e-6, state)
    fake_line = format_monitor_line(expected.hv_v, expected.current_a, state,
                                    with_checksum=with_checksum).rstrip(b'\n')
    assert line == fake_line
    for text in (line, fake_line):
        parsed = parse_amplifier_line(text, require_checksum=with_checksum)
        assert isinstance(parsed, MonitorLine), (text, parsed)
        assert parsed.hv_v == pytest.approx(expected.hv_v, abs=1e-9)
        assert parsed.current_a == pytest.approx(expected.current_a, abs=1e-12)
        assert parsed.state == state


def test_fault_line_stays_valid_whatever_the_text(core: CoreShell) -> None:
    (line,) = core.call('fmt_f OC 1 ' + 'x*' * 60)
    assert len(line) + 1 <= MAX_LINE_BYTES
    parsed = parse_amplifier_line(line, require_checksum=True)
    assert parsed.code == 'OC' and parsed.over_current


# ---------------------------------------------------------------- the safety state machine

@pytest.mark.parametrize('sequence', SEQUENCES, ids=lambda s: s['name'])
def test_sequence_on_the_core(core: CoreShell, sequence: dict) -> None:
    assert run_sequence(core, sequence['steps']) >= 1


@pytest.mark.parametrize('sequence', [s for s in SEQUENCES if 'fake' in s.get('backends', ['fake'])],
                         ids=lambda s: s['name'])
def test_sequence_on_the_fake_board(fake: FakeBoardBackend, sequence: dict) -> None:
    assert run_sequence(fake, sequence['steps']) >= 1


def test_vectors_cover_every_board_rule() -> None:
    names = {s['name'] for s in SEQUENCES}
    for rule in ('power_up_disabled_and_zero', 'v_alone_does_not_enable',
                 'v_then_e1_ramps_to_the_setpoint', 'rise_at_the_slew_limit', 'falls_at_once',
                 'e1_without_v_trips_the_watchdog', 'watchdog_fed_by_v',
                 'watchdog_counts_from_the_last_v_not_e1', 'above_10000_rejected_not_clamped',
                 'over_current_latches_until_reset', 'e0_does_not_clear_a_fault',
                 'reset_returns_to_power_up', 'over_voltage', 'malformed_lines_change_nothing'):
        assert rule in names
    reasons = {v['expect'] for v in VECTORS['commands']} | \
        {v['expect_required'] for v in VECTORS['commands']} | \
        {e for v in VECTORS['framing'] for e in v['events']}
    rejects = {r.value for r in Reject} - {'out_of_order', 'time_jump', 'truncated',
                                           'partial_at_connect'}   # host-side only
    assert {f'reject:{r}' for r in rejects} <= reasons


def test_rejected_command_answers_an_info_line_and_changes_nothing(core: CoreShell) -> None:
    core.send(b'V 700')
    core.send(b'E 1')
    core.send(b'V 20000')
    core.wait_ms(10)
    state = core.state()
    assert state['enabled'] and state['output_mv'] == 700
    infos = [parse_amplifier_line(line) for line in core.amp_lines if line.startswith(b'I ')]
    assert all(isinstance(i, InfoLine) for i in infos)
    assert [i.text for i in infos] == ['deap-board firmware 1.1', 'rejected out_of_range']


def test_watchdog_fires_at_500_ms_to_the_millisecond(core: CoreShell) -> None:
    core.send(b'V 1000')
    core.send(b'E 1')
    core.wait_ms(500)
    assert core.check({'enabled': True, 'faults': []})
    core.wait_ms(1)
    assert core.check({'enabled': False, 'output_mv': 0, 'dac': 0, 'faults': ['WD']})
    fault = parse_amplifier_line(core.amp_lines[-1] if core.amp_lines[-1].startswith(b'F')
                                 else next(line for line in core.amp_lines if line.startswith(b'F')),
                                 require_checksum=True)
    assert fault.code == 'WD'


# ---------------------------------------------------------------- the sample scheduler

def _stream(core: CoreShell) -> list:
    decoder = LoadCellStreamDecoder(require_checksum=True)
    # the leading LF stands for the connection: the host drops bytes up to the first LF
    samples = decoder.feed(b'\n' + b''.join(line + b'\n' for line in core.call('lc')))
    assert not decoder.rejected, decoder.rejected
    return samples


def test_scheduler_one_sample_per_tick_with_increasing_stamps(core: CoreShell) -> None:
    core.call('counts -81234')
    core.wait_ms(250)
    samples = _stream(core)
    assert [s.t_us for s in samples] == [1000 * k for k in range(1, 251)]
    assert {s.counts for s in samples} == {-81234}
    monitors = [parse_amplifier_line(line, require_checksum=True) for line in core.call('amp')
                if line.startswith(b'M ')]
    assert len(monitors) == 25                                   # 100 Hz
    assert all(isinstance(m, MonitorLine) for m in monitors)


def test_scheduler_catches_up_a_short_stall_and_skips_a_long_one(core: CoreShell) -> None:
    core.wait_ms(10)
    core.call('stall 3')                 # within SAMPLER_MAX_LAG: all three sent, in order
    core.call('stall 50')                # too late: skipped, not sent in a burst
    stamps = [s.t_us for s in _stream(core)]
    assert stamps[:13] == [1000 * k for k in range(1, 14)]
    assert stamps[13:] == [63000]
    assert int(core.call('state')[0].split(b'skipped=')[1].split()[0]) == 49
