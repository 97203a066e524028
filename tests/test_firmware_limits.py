"""The firmware's compiled trip limits (firmware/README.md, "Compiled limits") against the
built core, the fake board and the host's defaults (deap_driver.hv_safety, read only).

The values come from the built core itself (the test shell's ``limits`` command prints the
constants it was compiled with), so this checks what runs, not a copy of config.h.
"""

from __future__ import annotations

import re

import pytest

from deap_driver.fake_board import BoardLimits
from deap_driver.hv_safety import HV_SAFETY_PARAMS, HvSafetySettings
from deap_driver.protocol import KEEPALIVE_PERIOD_S, MAX_COMMAND_MV
from deap_testing.board_vectors import FIRMWARE, CoreShell
from deap_testing.firmware_build import build_firmware

HOST = HvSafetySettings()
RANGE = {spec.name: spec for spec in HV_SAFETY_PARAMS}


@pytest.fixture(scope='module')
def compiled() -> dict[str, int]:
    shell = CoreShell(build_firmware().core_shell)
    try:
        (line,) = shell.call('limits')
    finally:
        shell.close()
    return {k: int(v) for k, v in (item.split('=') for item in line.decode().split()[1:])}


@pytest.fixture(scope='module')
def readme_rows() -> dict[str, list[str]]:
    text = (FIRMWARE / 'README.md').read_text(encoding='utf-8')
    table = text[text.index('## Compiled limits'):]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 5 and cells[1].startswith('`'):
            rows[cells[1].strip('`')] = cells
    return rows


def _number(text: str) -> float:
    return float(re.match(r'[\d.]+', text.replace(' ', '')).group(0))


def test_the_readme_states_the_compiled_limits(compiled, readme_rows) -> None:
    assert set(readme_rows) == {'BOARD_WATCHDOG_MS', 'BOARD_OVER_CURRENT_NA',
                                'BOARD_OVER_VOLTAGE_DV', 'BOARD_SLEW_MV_PER_MS',
                                'PROTO_MAX_COMMAND_MV'}
    assert _number(readme_rows['BOARD_WATCHDOG_MS'][2]) == compiled['watchdog_ms']        # ms
    assert _number(readme_rows['BOARD_OVER_CURRENT_NA'][2]) * 1000 == \
        compiled['over_current_na']                                                     # uA
    assert _number(readme_rows['BOARD_OVER_VOLTAGE_DV'][2]) * 10_000 == \
        compiled['over_voltage_dv']                                                     # kV
    assert _number(readme_rows['BOARD_SLEW_MV_PER_MS'][2]) == compiled['slew_mv_per_ms']
    assert _number(readme_rows['PROTO_MAX_COMMAND_MV'][2]) == compiled['max_mv']
    assert f"DAC code {compiled['max_dac']}" in readme_rows['PROTO_MAX_COMMAND_MV'][2]


def test_the_fake_board_has_the_compiled_limits(compiled) -> None:
    fake = BoardLimits()
    assert (fake.watchdog_ms, fake.over_current_na, fake.over_voltage_dv,
            fake.slew_mv_per_ms) == (compiled['watchdog_ms'], compiled['over_current_na'],
                                     compiled['over_voltage_dv'], compiled['slew_mv_per_ms'])
    assert compiled['max_mv'] == MAX_COMMAND_MV


def test_watchdog_against_the_host(compiled) -> None:
    """board <= the host's default command timeout; >= 10 of the driver's V periods."""
    watchdog_s = compiled['watchdog_ms'] / 1000.0
    assert watchdog_s <= HOST.command_timeout_s
    assert watchdog_s >= 10 * KEEPALIVE_PERIOD_S


def test_over_current_against_the_host(compiled) -> None:
    """board <= the host's default over_current_limit_a."""
    assert compiled['over_current_na'] * 1e-9 <= HOST.over_current_limit_a + 1e-15


def test_over_voltage_against_the_host(compiled) -> None:
    """board > the largest v_kv_max_v the host allows (and so > its default)."""
    board_v = compiled['over_voltage_dv'] / 10.0
    assert board_v > RANGE['v_kv_max_v'].max >= HOST.v_kv_max_v
    # the largest V_sig the host may command at its largest v_kv_max_v stays below the trip
    # by Eq. 12 with the default gain
    largest = HvSafetySettings(v_kv_max_v=RANGE['v_kv_max_v'].max)
    assert largest.v_kv_of(largest.v_sig_limit_v) < board_v


def test_slew_against_the_host(compiled) -> None:
    """board >= the largest slew_rate_v_per_s the host allows (and so >= its default)."""
    board_v_per_s = compiled['slew_mv_per_ms']          # mV/ms = V/s
    assert board_v_per_s >= RANGE['slew_rate_v_per_s'].max >= HOST.slew_rate_v_per_s


def test_dac_limit_against_the_host(compiled) -> None:
    """board = the largest v_sig_max_v the host allows, its default; the DAC code fits."""
    assert compiled['max_mv'] / 1000.0 == RANGE['v_sig_max_v'].max == HOST.v_sig_max_v
    assert compiled['max_dac'] == 4000 < 4096
