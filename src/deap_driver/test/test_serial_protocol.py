"""Tests of the board's line protocol (deap_driver.protocol): parsers, framer, decoders."""

import pytest

from deap_driver.backends.serial_load_cell import BoardClock
from deap_driver.protocol import (
    DISABLED,
    ENABLED,
    AmplifierStreamDecoder,
    BoardMode,
    BoardState,
    EnableCommand,
    FaultLine,
    InfoLine,
    LineFramer,
    LoadCellStreamDecoder,
    MonitorLine,
    RawLoadCellSample,
    Reject,
    Rejected,
    ResetCommand,
    VoltageCommand,
    checksum,
    format_enable_command,
    format_fault_line,
    format_load_cell_line,
    format_monitor_line,
    format_reset_command,
    format_voltage_command,
    parse_amplifier_command,
    parse_amplifier_line,
    parse_load_cell_line,
)


def reason(result):
    assert isinstance(result, Rejected), result
    return result.reason


# ------------------------------------------------------------ checksum
def test_checksum_is_xor_of_payload():
    # '1' ^ '0' ^ '0' ^ '0' ^ ',' ^ '-' ^ '4' ^ '2' = 0x31^0x30^0x30^0x30^0x2C^0x2D^0x34^0x32
    assert checksum(b'1000,-42') == 0x06
    assert format_load_cell_line(1000, -42, with_checksum=True) == b'1000,-42*06\n'
    assert checksum(b'') == 0


# ---------------------------------------------------------- load-cell line
def test_load_cell_line_valid_forms():
    assert parse_load_cell_line(b'1234567,-81234') == RawLoadCellSample(1234567, -81234)
    assert parse_load_cell_line(b'0,0\r') == RawLoadCellSample(0, 0)
    assert parse_load_cell_line(b'1000,-42*06') == RawLoadCellSample(1000, -42)
    assert parse_load_cell_line(b'1000,-42*06', require_checksum=True) == (1000, -42)
    assert parse_load_cell_line(b'5,8388607') == (5, 8388607)     # 24-bit maximum
    assert parse_load_cell_line(b'5,-8388608') == (5, -8388608)   # 24-bit minimum
    assert parse_load_cell_line(b'18446744073709551615,1') == (2 ** 64 - 1, 1)


@pytest.mark.parametrize('line, why', [
    (b'', Reject.EMPTY),
    (b'\r', Reject.EMPTY),
    (b'12\xff34,5', Reject.NON_ASCII),
    (b'\xc3\xa9,1', Reject.NON_ASCII),
    (b'12\x0034,5', Reject.NON_ASCII),
    (b'12\t,5', Reject.NON_ASCII),
    (b'1' * 64, Reject.TOO_LONG),
    (b'1000', Reject.MALFORMED),
    (b'1000,', Reject.MALFORMED),
    (b',5', Reject.MALFORMED),
    (b'1000,5,6', Reject.MALFORMED),
    (b'-1000,5', Reject.MALFORMED),
    (b'+1000,5', Reject.MALFORMED),
    (b' 1000,5', Reject.MALFORMED),
    (b'1000, 5', Reject.MALFORMED),
    (b'1_000,5', Reject.MALFORMED),
    (b'1000,5.0', Reject.MALFORMED),
    (b'0x10,5', Reject.MALFORMED),
    (b'abc,def', Reject.MALFORMED),
    (b'1000,-42*07', Reject.BAD_CHECKSUM),
    (b'1000,-41*06', Reject.BAD_CHECKSUM),
    (b'1000,-42*0', Reject.MALFORMED),          # not a checksum: grammar fails
    (b'18446744073709551616,1', Reject.OUT_OF_RANGE),
    (b'5,8388608', Reject.OUT_OF_RANGE),
    (b'5,-8388609', Reject.OUT_OF_RANGE),
])
def test_load_cell_line_rejections(line, why):
    assert reason(parse_load_cell_line(line)) is why


def test_missing_checksum_when_required():
    assert reason(parse_load_cell_line(b'1000,-42', require_checksum=True)) is \
        Reject.MISSING_CHECKSUM


def test_adc_bits_set_counts_range():
    assert parse_load_cell_line(b'5,2047', adc_bits=12) == (5, 2047)
    assert reason(parse_load_cell_line(b'5,2048', adc_bits=12)) is Reject.OUT_OF_RANGE


def test_parser_never_raises_on_arbitrary_bytes():
    import random
    rng = random.Random(7)
    for _ in range(2000):
        line = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 80)))
        result = parse_load_cell_line(line)
        assert isinstance(result, (RawLoadCellSample, Rejected))
        result = parse_amplifier_line(line)
        assert isinstance(result, (MonitorLine, FaultLine, InfoLine, Rejected))


# ---------------------------------------------------------- amplifier lines
def test_amplifier_board_lines():
    assert parse_amplifier_line(b'M 6999.5,12.25 E') == MonitorLine(6999.5, 12.25e-6, ENABLED)
    assert parse_amplifier_line(b'M -3,0 D') == MonitorLine(-3.0, 0.0, DISABLED)
    oc = BoardState(BoardMode.FAULTED, 'OC')
    assert parse_amplifier_line(b'M 0.0,250.0 F OC') == MonitorLine(0.0, 250e-6, oc)
    assert oc.faulted and not oc.enabled and ENABLED.enabled and not DISABLED.faulted
    assert parse_amplifier_line(b'F OC 900 uA') == FaultLine('OC', '900 uA')
    assert parse_amplifier_line(b'F WD').over_current is False
    assert parse_amplifier_line(b'F OC').over_current is True
    assert parse_amplifier_line(b'I deap-board 1.0') == InfoLine('deap-board 1.0')
    line = format_monitor_line(1.5, 2e-6, ENABLED, with_checksum=True)
    assert line.startswith(b'M 1.5,2.000 E*')
    hv_v, current_a, state = parse_amplifier_line(line[:-1])
    assert hv_v == 1.5 and current_a == pytest.approx(2e-6) and state == ENABLED
    assert format_monitor_line(0.0, 0.0, oc) == b'M 0.0,0.000 F OC\n'


def test_reset_command():
    assert format_reset_command() == b'R\n'
    assert format_reset_command(with_checksum=True) == b'R*52\n'
    assert parse_amplifier_command(b'R') == ResetCommand()
    assert parse_amplifier_command(b'R*52', require_checksum=True) == ResetCommand()
    for bad in (b'R 0', b'R ', b'r', b'RR', b' R'):
        assert reason(parse_amplifier_command(bad)) is Reject.MALFORMED


@pytest.mark.parametrize('line, why', [
    (b'M 1,2,3', Reject.MALFORMED),
    (b'M 1,2', Reject.MALFORMED),                 # no state
    (b'M 1,2 X', Reject.MALFORMED),
    (b'M 1,2 F', Reject.MALFORMED),               # faulted without a code
    (b'M 1,2 E OC', Reject.MALFORMED),
    (b'M 1,2 D OC', Reject.MALFORMED),
    (b'M 1,2 F oc', Reject.MALFORMED),
    (b'M 1,2  E', Reject.MALFORMED),
    (b'M 1', Reject.MALFORMED),
    (b'M1,2', Reject.MALFORMED),
    (b'M nan,1', Reject.MALFORMED),
    (b'M 1e3,1', Reject.MALFORMED),
    (b'F oc', Reject.MALFORMED),
    (b'F O', Reject.MALFORMED),
    (b'X 1', Reject.MALFORMED),
    (b'M 1,2\xb5', Reject.NON_ASCII),
    (b'M 1,2*00', Reject.BAD_CHECKSUM),
    (b'', Reject.EMPTY),
])
def test_amplifier_line_rejections(line, why):
    assert reason(parse_amplifier_line(line)) is why


def test_commands_round_trip_and_limits():
    assert format_voltage_command(1.2345) == b'V 1234\n'    # round half to even: 1234.5 -> 1234
    assert format_voltage_command(6.3399) == b'V 6340\n'
    assert format_voltage_command(0.0) == b'V 0\n'
    assert format_voltage_command(10.0) == b'V 10000\n'
    assert format_enable_command(True) == b'E 1\n' and format_enable_command(False) == b'E 0\n'
    for bad in (-0.001, 10.001, float('nan')):
        with pytest.raises(ValueError, match='v_sig_v'):
            format_voltage_command(bad)
    assert parse_amplifier_command(b'V 6340') == VoltageCommand(6340)
    assert parse_amplifier_command(format_voltage_command(2.0, with_checksum=True)[:-1],
                                   require_checksum=True) == VoltageCommand(2000)
    assert parse_amplifier_command(b'E 1') == EnableCommand(True)
    assert reason(parse_amplifier_command(b'V 10001')) is Reject.OUT_OF_RANGE
    assert reason(parse_amplifier_command(b'V -1')) is Reject.MALFORMED
    assert reason(parse_amplifier_command(b'E 2')) is Reject.MALFORMED
    assert reason(parse_amplifier_command(b'V 5', require_checksum=True)) is \
        Reject.MISSING_CHECKSUM
    assert format_fault_line('OC', 'x') == b'F OC x\n' and format_fault_line('WD') == b'F WD\n'


# ------------------------------------------------------------------ framer
def test_framer_joins_lines_split_across_reads():
    f = LineFramer(sync=False)
    assert f.feed(b'12') == []
    assert f.pending == 2
    assert f.feed(b'34,5') == []
    assert f.feed(b'6\n78,9\n1') == [b'1234,56', b'78,9']
    assert f.feed(b'0,1\n') == [b'10,1']
    assert f.pending == 0


def test_framer_discards_up_to_first_lf_after_connect():
    f = LineFramer()
    assert f.feed(b'45,67') == []
    out = f.feed(b'8\n100,1\n')
    assert out[0] == Rejected(Reject.PARTIAL_AT_CONNECT, '6 bytes') and out[1] == b'100,1'
    g = LineFramer()
    assert g.feed(b'\n100,1\n') == [b'100,1']      # nothing before the LF: nothing counted


def test_framer_too_long_line_is_reported_once_and_skipped():
    f = LineFramer(max_line_bytes=16, sync=False)
    out = f.feed(b'x' * 40)
    assert [r.reason for r in out] == [Reject.TOO_LONG]
    assert f.pending == 0                          # memory stays bounded
    assert f.feed(b'y' * 1000) == []
    assert f.feed(b'zz\n1,2\n') == [b'1,2']
    assert f.feed(b'a' * 16 + b'\n')[0].reason is Reject.TOO_LONG   # 17 bytes with LF
    assert f.feed(b'a' * 15 + b'\n') == [b'a' * 15]                  # 16 bytes: fits


def test_framer_reset_reports_truncated_partial():
    f = LineFramer(sync=False)
    f.feed(b'1000,4')
    assert f.reset() == Rejected(Reject.TRUNCATED, '6 bytes')
    out = f.feed(b'2\n3,4\n')                         # re-synchronises on the next LF
    assert out == [Rejected(Reject.PARTIAL_AT_CONNECT, '1 bytes'), b'3,4']
    assert f.reset() is None


# ------------------------------------------------------ load-cell decoder
def lines(*pairs):
    return b''.join(format_load_cell_line(t, c) for t, c in pairs)


def test_decoder_accepts_increasing_and_rejects_out_of_order():
    d = LoadCellStreamDecoder()
    d.feed(b'\n')
    got = d.feed(lines((1000, 1), (2000, 2), (1500, 3), (2000, 4), (3000, 5)))
    assert got == [(1000, 1), (2000, 2), (3000, 5)]
    assert d.rejected[Reject.OUT_OF_ORDER] == 2
    assert d.accepted == 3


def test_decoder_garbage_and_truncated_lines_never_reach_the_caller():
    d = LoadCellStreamDecoder()
    d.feed(b'\n')
    stream = (lines((1000, 10)) + b'\x00\xff\xfegarbage\n' + b'2000,2'   # truncated: no LF
              + lines((3000, 30), (4000, 40)) + b'\n' + b'x' * 80 + b'\n' + lines((5000, 50)))
    got = []
    for k in range(0, len(stream), 7):           # arbitrary read boundaries
        got += d.feed(stream[k:k + 7])
    assert got == [(1000, 10), (4000, 40), (5000, 50)]
    # '2000,2' fused with '3000,30' into '2000,23000,30': malformed
    assert d.rejected[Reject.NON_ASCII] == 1
    assert d.rejected[Reject.MALFORMED] == 1
    assert d.rejected[Reject.EMPTY] == 1
    assert d.rejected[Reject.TOO_LONG] == 1


def test_decoder_rejects_time_jump_from_fused_line():
    d = LoadCellStreamDecoder()
    d.feed(b'\n')
    # '12' + '3000,7' fuses into '123000,7': 120 ms ahead of 3000 us, within 1 s: accepted
    # with max_gap 1 s; with a 50 ms gap it is a time jump.
    strict = LoadCellStreamDecoder(max_gap_us=50_000)
    strict.feed(b'\n')
    got = strict.feed(lines((2000, 1)) + b'12' + lines((3000, 7), (4000, 8)))
    assert got == [(2000, 1), (4000, 8)]
    assert strict.rejected[Reject.TIME_JUMP] == 1


def test_decoder_resynchronises_after_board_restart():
    d = LoadCellStreamDecoder(resync_lines=3)
    d.feed(b'\n')
    assert d.feed(lines((5_000_000, 1), (5_001_000, 2))) == [(5_000_000, 1), (5_001_000, 2)]
    # The board restarts: stamps from 0 again. Two rejected, the third re-bases.
    got = d.feed(lines((1000, 3), (2000, 4), (3000, 5), (4000, 6)))
    assert got == [(3000, 5), (4000, 6)]
    assert d.rejected[Reject.OUT_OF_ORDER] == 2 and d.resyncs == 1


def test_decoder_single_bad_stamp_does_not_resync():
    d = LoadCellStreamDecoder(resync_lines=2)
    d.feed(b'\n')
    got = d.feed(lines((10_000, 1), (5_000, 2), (11_000, 3), (6_000, 4), (12_000, 5)))
    assert got == [(10_000, 1), (11_000, 3), (12_000, 5)]
    assert d.resyncs == 0


def test_decoder_reset_counts_truncated_and_drops_time_base():
    d = LoadCellStreamDecoder()
    d.feed(b'\n' + lines((9000, 1)) + b'100')
    d.reset()
    assert d.rejected[Reject.TRUNCATED] == 1
    assert d.feed(b'junk\n' + lines((10, 2))) == [(10, 2)]   # earlier t accepted after reset
    assert d.rejected[Reject.PARTIAL_AT_CONNECT] == 1


def test_decoder_with_required_checksum():
    d = LoadCellStreamDecoder(require_checksum=True)
    d.feed(b'\n')
    good = format_load_cell_line(1000, -42, with_checksum=True)
    assert d.feed(good + b'2000,5\n' + b'3000,5*00\n') == [(1000, -42)]
    assert d.rejected[Reject.MISSING_CHECKSUM] == 1 and d.rejected[Reject.BAD_CHECKSUM] == 1


def test_decoder_argument_checks():
    with pytest.raises(ValueError, match='adc_bits'):
        LoadCellStreamDecoder(adc_bits=40)
    with pytest.raises(ValueError, match='max_gap_us'):
        LoadCellStreamDecoder(max_gap_us=0)
    with pytest.raises(ValueError, match='resync_lines'):
        LoadCellStreamDecoder(resync_lines=0)
    with pytest.raises(ValueError, match='max_line_bytes'):
        LineFramer(max_line_bytes=1)


def test_amplifier_decoder():
    d = AmplifierStreamDecoder()
    # No discard at connect: a fault line first thing is kept; a tail is malformed.
    assert d.feed(b'F OC first\n') == [FaultLine('OC', 'first')]
    d.reset()
    assert d.feed(b'00.5,1.0\nM 1,') == []
    out = d.feed(b'2 D\nM 7000.0,5.5 E\nF OC 2 mA\nI hello\nbogus\n')
    assert out == [MonitorLine(1.0, 2e-6, DISABLED), MonitorLine(7000.0, 5.5e-6, ENABLED),
                   FaultLine('OC', '2 mA'), InfoLine('hello')]
    assert d.rejected[Reject.MALFORMED] == 2 and d.rejected[Reject.PARTIAL_AT_CONNECT] == 0
    d.feed(b'M 1')
    d.reset()
    assert d.rejected[Reject.TRUNCATED] == 1


# ------------------------------------------------------------- board clock
def test_board_clock_keeps_spacing_within_a_chunk():
    c = BoardClock(drift_ppm=0.0)
    # Five samples 1 ms apart received together at 100.010 s: the last one gets
    # the receive time, the others the board spacing before it.
    stamps = c.map_chunk([0.000, 0.001, 0.002, 0.003, 0.004], 100.010)
    assert stamps == pytest.approx([100.006, 100.007, 100.008, 100.009, 100.010], abs=1e-9)
    # Next chunk arrives later than the envelope: offset kept.
    assert c.map_chunk([0.005, 0.006], 100.0125) == pytest.approx([100.011, 100.012], abs=1e-9)
    # A chunk with 0.2 ms less latency: the offset falls, by at most half of the
    # 1 ms board step since the previous chunk (here 0.2 ms is allowed).
    assert c.map_chunk([0.007], 100.0128) == pytest.approx([100.0128], abs=1e-9)
    assert c.offset_s == pytest.approx(100.0058, abs=1e-9)


def test_board_clock_fall_is_limited_so_stamps_increase():
    # (a tolerance above the 3 ms by which the second sample is early for the first offset)
    c = BoardClock(drift_ppm=0.0, tolerance_s=0.005)
    c.map_chunk([0.000], 100.005)                    # offset 100.005 (5 ms latency seen)
    # 1 ms later with 2 ms latency: wants offset 100.002, may fall 0.5 ms only.
    assert c.to_host(0.001, 100.003) == pytest.approx(100.0055, abs=1e-9)
    assert c.to_host(0.002, 100.004) == pytest.approx(100.006, abs=1e-9)


def test_board_clock_follows_slow_board_by_drift_allowance():
    c = BoardClock(drift_ppm=100.0)
    c.map_chunk([0.0], 10.0)
    # After 1000 s of board time the offset may have grown by 100 ppm = 0.1 s.
    assert c.to_host(1000.0, 1010.5) == pytest.approx(1010.1, abs=1e-9)


def test_board_clock_backwards_relocks():
    c = BoardClock(relock_samples=2)
    c.map_chunk([9.999, 10.0], 20.0)
    # A chunk that restarts at 0 inside: the first board time of the new base is an outlier,
    # the second agrees with it and the mapping is taken from them.
    stamps = c.map_chunk([10.001, 0.0, 0.001], 20.5)
    assert stamps[0] == pytest.approx(20.001) and stamps[1] is None
    assert stamps[2] == pytest.approx(20.5)
    assert (c.outliers, c.relocks) == (1, 1)
    assert c.map_chunk([], 21.0) == []
    with pytest.raises(ValueError, match='drift_ppm'):
        BoardClock(drift_ppm=-1.0)
    with pytest.raises(ValueError, match='max_fall_fraction'):
        BoardClock(max_fall_fraction=1.0)


# ------------------------------------------------------------ the board's state, the host's writes
from deap_driver.protocol import (  # noqa: E402
    MONITOR_TIMEOUT_S,
    STATE_GRACE_S,
    BoardStateCheck,
    OutputSchedule,
)

OC = BoardState(BoardMode.FAULTED, 'OC')


def kinds(findings):
    return [(f.kind, f.code) for f in findings]


def test_state_check_reports_a_fault_once_until_a_reset():
    c = BoardStateCheck()
    assert kinds(c.monitor(DISABLED, 1.0)) == []
    assert kinds(c.monitor(OC, 1.01)) == [('fault', 'OC')]
    assert kinds(c.monitor(OC, 1.02)) == []                  # once
    c.reset_sent(1.03)
    assert kinds(c.monitor(OC, 1.03 + STATE_GRACE_S - 0.001)) == []   # in flight before the R
    assert kinds(c.monitor(OC, 1.03 + STATE_GRACE_S)) == [('fault', 'OC')]   # the R was lost
    c2 = BoardStateCheck()
    c2.fault_line('OV', 1.0)                                   # the F line came through
    assert kinds(c2.monitor(BoardState(BoardMode.FAULTED, 'OV'), 1.01)) == []


def test_state_check_compares_enable_outside_the_grace():
    c = BoardStateCheck()
    c.enable_sent(True, 1.0)
    assert kinds(c.monitor(DISABLED, 1.05)) == []             # the line was in flight
    assert kinds(c.monitor(ENABLED, 1.2)) == []
    assert kinds(c.monitor(DISABLED, 1.3)) == [('disabled', '')]
    assert kinds(c.monitor(DISABLED, 1.31)) == []             # found again after a grace
    assert kinds(c.monitor(DISABLED, 1.3 + STATE_GRACE_S)) == [('disabled', '')]
    c.enable_sent(False, 2.0)
    assert kinds(c.monitor(ENABLED, 2.05)) == []
    assert kinds(c.monitor(ENABLED, 2.0 + STATE_GRACE_S)) == [('enabled', '')]
    c.enable_sent(False, 3.0)                                  # a repeated E 0: no grace
    assert kinds(c.monitor(ENABLED, 3.0 + 0.001)) == [('enabled', '')]
    assert kinds(c.monitor(ENABLED, 3.0 + 0.002)) == []       # the finding's own grace
    # a faulted board while the host has it enabled is a fault finding, again and again
    c3 = BoardStateCheck()
    c3.enable_sent(True, 0.0)
    c3.fault_line('OC', 1.0)
    assert kinds(c3.monitor(OC, 1.0)) == [('fault', 'OC')]
    assert kinds(c3.monitor(OC, 1.01)) == []
    assert kinds(c3.monitor(OC, 1.0 + STATE_GRACE_S)) == [('fault', 'OC')]


def test_state_check_finds_a_silent_monitor_while_enabled():
    c = BoardStateCheck()
    assert c.poll(100.0) is None                               # disabled: nothing to watch
    c.enable_sent(True, 10.0)
    assert c.poll(10.0 + MONITOR_TIMEOUT_S) is None
    assert c.poll(10.0 + MONITOR_TIMEOUT_S + 0.01).kind == 'silent'
    assert c.poll(20.0) is None                                # once per silence
    c.monitor(ENABLED, 20.0)
    assert c.poll(20.0 + MONITOR_TIMEOUT_S + 0.01).kind == 'silent'


def test_output_schedule_sends_e1_only_on_a_change_and_r_after_a_reset():
    s = OutputSchedule(keepalive_s=0.05)
    assert s.due(0.0, False, faulted=False, fault_count=0, now_s=0.0) == [('V', 0.0), ('E', False)]
    assert s.due(0.0, False, faulted=False, fault_count=0, now_s=0.01) == []
    assert s.due(0.0, True, faulted=False, fault_count=0, now_s=0.02) == [('V', 0.0), ('E', True)]
    assert s.due(0.5, True, faulted=False, fault_count=0, now_s=0.03) == [('V', 0.5)]
    # the keep-alive is V alone, never E 1
    out = [s.due(0.5, True, faulted=False, fault_count=0, now_s=0.03 + k * 0.01)
           for k in range(1, 30)]
    assert all(w == [] or w == [('V', 0.5)] for w in out) and out.count([('V', 0.5)]) >= 5
    # a fault: V 0 and E 0 (forced: E 0 again), no R while latched
    assert s.due(0.0, False, faulted=True, fault_count=1, now_s=1.0, force=True) == \
        [('V', 0.0), ('E', False)]
    assert s.due(0.0, False, faulted=True, fault_count=1, now_s=1.01, force=True) == \
        [('V', 0.0), ('E', False)]
    # the reset: R, then V before the E 1; once
    assert s.due(0.0, True, faulted=False, fault_count=1, now_s=2.0, force=True) == \
        [('R', None), ('V', 0.0), ('E', True)]
    assert s.due(0.0, True, faulted=False, fault_count=1, now_s=2.01, force=True) == [('V', 0.0)]


def test_output_schedule_never_repeats_the_enable():
    s = OutputSchedule(keepalive_s=0.05)
    s.due(0.0, True, faulted=False, fault_count=0, now_s=0.0)
    assert s.due(0.0, True, faulted=False, fault_count=0, now_s=0.01) == []
    for k in range(2, 40):                     # only V goes out as the keep-alive
        assert ('E', True) not in s.due(0.0, True, faulted=False, fault_count=0, now_s=0.06 * k)
