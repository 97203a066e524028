/* The amplifier link's safety state machine: the board's half of the safety
 * (README "The serial acquisition board", board rules). Hardware-free.
 *
 *   - at power-up (amp_init) the output is 0 and disabled;
 *   - only an `E 1` enables it;
 *   - a fault (over-current, over-voltage) or the command watchdog (no valid
 *     `V` line for AMP_WATCHDOG_MS while enabled) zeroes and disables it
 *     until the next `E 1`;
 *   - `E 0` disables it and zeroes the setpoint;
 *   - a V value above 10000 mV never gets here: the parser rejects it.
 */
#ifndef DEAP_SAFETY_H
#define DEAP_SAFETY_H

#include <stdbool.h>
#include <stdint.h>

#include "proto.h"

#define AMP_WATCHDOG_MS 500u

typedef enum { AMP_OK = 0, AMP_FAULT_WD, AMP_FAULT_OC, AMP_FAULT_OV } amp_fault_t;

typedef struct {
    int32_t over_current_na;     /* a current above this trips OC */
    int32_t over_voltage_dv;     /* a high voltage above this trips OV */
} amp_limits_t;

/* Time is the sample timer's tick count (32 bits, wrap-safe): no division
 * on the AVR's hot path. */
typedef struct {
    bool enabled;
    uint16_t setpoint_mv;        /* last valid V; applies only while enabled */
    uint32_t last_v;             /* tick of the last valid V (or of E 1) */
    uint32_t watchdog_ticks;     /* AMP_WATCHDOG_MS in ticks */
} amp_t;

void amp_init(amp_t *a, uint32_t watchdog_ticks);
void amp_command(amp_t *a, const command_t *cmd, uint32_t now);
/* Check the watchdog and the monitors; on a fault the output is already zeroed
 * and disabled when this returns. Faults are checked only while enabled, so a
 * fault is reported once and not at every poll afterwards. */
amp_fault_t amp_poll(amp_t *a, uint32_t now, int32_t hv_dv, int32_t current_na,
                     const amp_limits_t *limits);
/* What goes to the DAC: the setpoint while enabled, else 0. */
uint16_t amp_output_mv(const amp_t *a);
/* Fault code as sent in `F <CODE>` lines ("WD", "OC", "OV"). */
const char *amp_fault_code(amp_fault_t fault);

/* DAC code for an output in mV: a 12-bit DAC whose full scale (code 4096)
 * is dac_full_scale_mv at the op-amp stage's output. Rounded to nearest. */
uint16_t dac_code_of_mv(uint16_t mv, uint16_t dac_full_scale_mv);

#endif
