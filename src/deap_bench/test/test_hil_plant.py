"""The simulated film seen through the board's converters (deap_bench.hil_plant), without ROS."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from deap_bench.hil_plant import (
    ADC_REF_MV,
    DAC_FULL_SCALE_MV,
    MONITOR_DIVIDER,
    BoardPlant,
    dac_volts,
    pin_millivolts,
)
from deap_common import wires
from deap_driver.fake_load_cell import LoadCellCalibration
from deap_sim.plant import Plant

CONFIG_H = Path(__file__).resolve().parents[3] / 'firmware' / 'core' / 'config.h'


def _define(name: str) -> int:
    match = re.search(rf'^#define {name} (\d+)[uUlL]*\b', CONFIG_H.read_text(), re.M)
    assert match, name
    return int(match.group(1))


def test_the_converters_are_the_firmware_s() -> None:
    assert DAC_FULL_SCALE_MV == _define('BOARD_DAC_FULL_SCALE_MV')
    assert MONITOR_DIVIDER == _define('BOARD_MONITOR_DIVIDER')
    assert ADC_REF_MV == _define('BOARD_ADC_REF_MV')
    # the monitors' scales are the simulated bench's wires: 1 V per kV, 1 V per 100 uA
    assert _define('BOARD_HV_V_PER_MONITOR_V') == round(1.0 / wires.HV_MONITOR_V_PER_V)
    assert _define('BOARD_UA_PER_MONITOR_V') == round(1e6 / wires.CURRENT_MONITOR_V_PER_A)


def test_dac_codes_and_pins() -> None:
    assert dac_volts(0) == 0.0
    assert dac_volts(4000) == pytest.approx(10.0)
    assert dac_volts(800) == pytest.approx(2.0)
    for bad in (-1, 4096, True):
        with pytest.raises(ValueError, match='DAC code'):
            dac_volts(bad)
    assert pin_millivolts(10.0) == 3333
    assert pin_millivolts(20.0) == ADC_REF_MV      # a pin cannot read above its reference
    assert pin_millivolts(-1.0) == 0


def test_at_rest_the_board_reads_the_pretension() -> None:
    plant = Plant(seed=3)
    board = BoardPlant(plant)
    readings = [board.step(0, False) for _ in range(200)]
    expected = LoadCellCalibration().counts_for_force(plant.state.force_n)
    mean = sum(r.counts for r in readings) / len(readings)
    # the load cell's noise is 0.9 uV rms: ~390 counts; the mean of 200 within 5 sigma/sqrt(200)
    assert abs(mean - expected) < 5 * 390 / 200 ** 0.5
    assert all(r.hv_pin_mv == 0 and r.current_pin_mv == 0 for r in readings)
    assert board.steps == 200


def test_a_driven_film_shows_on_the_monitor_and_a_breakdown_on_the_current() -> None:
    board = BoardPlant(Plant(seed=0))
    rest = board.step(0, True)
    for _ in range(500):
        driven = board.step(1200, True)          # 3 V: about 3.6 kV through Eq. 12
    assert board.plant.state.voltage_v > 3000.0
    assert driven.hv_pin_mv == pin_millivolts(board.plant.state.voltage_v * wires.HV_MONITOR_V_PER_V)
    assert driven.counts < rest.counts            # the film's force fell
    for _ in range(5000):
        broken = board.step(4000, True)          # 10 V: the film breaks down
        if board.plant.breakdown:
            break
    assert board.plant.breakdown
    assert broken.current_pin_mv == pin_millivolts(wires.BREAKDOWN_CURRENT_A * wires.CURRENT_MONITOR_V_PER_A)


def test_the_harness_lines() -> None:
    board = BoardPlant(Plant(seed=0))
    answer = board.answer('t=1000 plant 0 0\n')
    fields = answer.split()
    assert fields[0] == 'step' and len(fields) == 4 and answer.endswith('\n')
    for bad in ('t=1000 dac 5', 't=1000 plant 5', 't=1 plant x 1'):
        with pytest.raises(ValueError):
            board.answer(bad)
