/* Build-time settings of the board. Change them here for another amplifier
 * or wiring (firmware/README.md explains each). */
#ifndef DEAP_CONFIG_H
#define DEAP_CONFIG_H

/* 1 Mbaud = 16 MHz / (8 * (1 + 1)) with U2X: exact at 16 MHz (0 % error). */
#define BOARD_BAUD 1000000UL

#define BOARD_SAMPLE_PERIOD_US 1000u      /* 1 kHz load-cell stream */

/* Board -> host lines carry *HH: cheap insurance on a raw UART, and the
 * host always verifies a checksum that is present. */
#define BOARD_WITH_CHECKSUM 1
/* Commands must carry *HH (set the host's serial.use_checksum:=true too). */
#define BOARD_REQUIRE_CHECKSUM 0

/* DAC: 12-bit MCP4921 with a 4.096 V reference, then a non-inverting op-amp
 * stage of gain 2.5: code 4096 would be 10.240 V, so 1 code = 2.5 mV and
 * 10000 mV = code 4000. */
#define BOARD_DAC_FULL_SCALE_MV 10240u

/* Monitors on the MCU ADC (10 bit, AVCC = 5 V reference): the amplifier's
 * monitor outputs, each through a 3:1 divider (firmware/README.md). */
#define BOARD_ADC_REF_MV 5000L
#define BOARD_MONITOR_DIVIDER 3L          /* 20k over 10k: 0-15 V -> 0-5 V */
#define BOARD_HV_V_PER_MONITOR_V 1000L    /* amplifier: 1 kV of HV per monitor volt */
#define BOARD_UA_PER_MONITOR_V 100L       /* amplifier: 100 uA per monitor volt */

/* Trip limits (firmware/README.md, "Compiled limits", and tests/test_firmware_limits.py
 * hold them against the host's defaults). A trip zeroes and disables the output and
 * latches until an `R` command. */
#define BOARD_WATCHDOG_MS 500u            /* no valid V for longer than this while enabled */
#define BOARD_OVER_CURRENT_NA 200000L     /* 200 uA: not above the host's over_current_limit_a */
#define BOARD_OVER_VOLTAGE_DV 105000L     /* 10.5 kV: above any HV the host may command (10 kV) */
/* Rise limit of the output: at most this many mV per 1 ms tick (100 V/s at V_sig, the
 * host's largest slew_rate_v_per_s); falls are immediate (the safe direction). */
#define BOARD_SLEW_MV_PER_MS 100u

#endif
