"""The simulated film seen through the acquisition board's converters (no ROS).

In hardware-in-the-loop the real firmware runs in simavr (``firmware/sim/deap_sim.c``,
plant mode) and asks, every 1 ms of the simulated MCU's clock, for one step of the
plant: it gives the MCP4921 code it last latched and the level of the HV enable line,
and wants back what its converters then read. :class:`BoardPlant` answers with the
project's own plant (:class:`deap_sim.plant.Plant`, Eqs. 1-14), so the physics has one
source:

* DAC code -> amplifier input V_sig = code x 10.240 V / 4096 (the 4.096 V reference and
  the x2.5 output stage, ``firmware/core/config.h``), into Eq. 12;
* the load cell's bridge signal (Eq. 14 with its noise) -> ADS1220 counts at gain 128
  and a 2.5 V reference, the inverse of the host's ``counts * volts_per_count /
  adc_gain`` (:class:`deap_driver.fake_load_cell.LoadCellCalibration`);
* the HV and current monitors (1 V per kV, 1 V per 100 uA, as the simulated bench's
  wires) -> the MCU ADC pins A0 and A1 behind their 3:1 dividers, in mV, 0-5000.

The firmware samples the bridge on its 1 kHz tick, so a sample lags the plant by at most
one step: the zero-order hold of a real converter.
"""

from __future__ import annotations

from dataclasses import dataclass

from deap_common import wires
from deap_driver.fake_load_cell import LoadCellCalibration
from deap_sim.plant import Plant

#: The DAC's full scale at the amplifier input (``BOARD_DAC_FULL_SCALE_MV``) [mV].
DAC_FULL_SCALE_MV = 10240
#: The MCP4921's codes.
DAC_CODES = 4096
#: The monitors' dividers in front of the MCU ADC (``BOARD_MONITOR_DIVIDER``).
MONITOR_DIVIDER = 3
#: The MCU ADC's reference (``BOARD_ADC_REF_MV``) [mV]: a pin reads 0 to this.
ADC_REF_MV = 5000


@dataclass(frozen=True)
class BoardReading:
    """What the board's converters read after one plant step."""

    counts: int            #: the ADS1220's conversion of the bridge
    hv_pin_mv: int         #: pin A0: the HV monitor behind its divider [mV]
    current_pin_mv: int    #: pin A1: the current monitor behind its divider [mV]


def dac_volts(code: int) -> float:
    """V_sig [V] for an MCP4921 code (0-4095)."""
    if isinstance(code, bool) or not 0 <= code < DAC_CODES:
        raise ValueError(f'a DAC code is an integer in [0, {DAC_CODES - 1}], got {code!r}')
    return code * DAC_FULL_SCALE_MV / DAC_CODES / 1000.0


def pin_millivolts(monitor_v: float) -> int:
    """The MCU pin voltage [mV] of a monitor output [V] behind its divider, clipped to 0..ref."""
    return min(ADC_REF_MV, max(0, round(monitor_v * 1000.0 / MONITOR_DIVIDER)))


class BoardPlant:
    """One plant step per request of the simulated board (module docstring).

    Args:
        plant: the plant to step, at its own ``dt_s`` (1 ms: the harness asks every 1 ms).
        calibration: the board's ADC as the host converts it.
    """

    def __init__(self, plant: Plant, calibration: LoadCellCalibration | None = None) -> None:
        self.plant = plant
        self.calibration = calibration if calibration is not None else LoadCellCalibration()
        self.steps = 0
        self._surge_steps = 0

    def surge(self, duration_s: float = 0.02) -> None:
        """A current surge on the monitor for ``duration_s`` (the breakdown's current, with the
        film intact): what an arc in the wiring or the amplifier's own fault would show."""
        self._surge_steps = max(1, round(duration_s / self.plant.dt_s))

    def step(self, dac_code: int, enabled: bool) -> BoardReading:
        bridge_v = self.plant.step(dac_volts(dac_code), enabled)
        self.steps += 1
        state = self.plant.state
        surging = self._surge_steps > 0
        if surging:
            self._surge_steps -= 1
        current_a = wires.BREAKDOWN_CURRENT_A if state.over_current or surging else 0.0
        return BoardReading(
            counts=self.calibration.counts_for_signal(bridge_v),
            hv_pin_mv=pin_millivolts(state.voltage_v * wires.HV_MONITOR_V_PER_V),
            current_pin_mv=pin_millivolts(current_a * wires.CURRENT_MONITOR_V_PER_A))

    def answer(self, request: str) -> str:
        """The harness's ``t=<us> plant <code> <enable>`` line -> its ``step ...`` answer."""
        fields = request.split()
        if len(fields) != 4 or fields[1] != 'plant':
            raise ValueError(f'not a plant request: {request!r}')
        reading = self.step(int(fields[2]), fields[3] == '1')
        return f'step {reading.counts} {reading.hv_pin_mv} {reading.current_pin_mv}\n'
