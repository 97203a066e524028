/* The amplifier link's safety state machine: the board's half of the safety
 * (docs/serial-protocol.md, board rules). Hardware-free.
 *
 *   - at power-up (amp_init) the output is 0 and disabled, no fault latched;
 *   - only an `E 1` enables it, and not while a fault is latched (refused);
 *   - a fault (over-current, over-voltage) or the command watchdog (no valid
 *     `V` line for longer than the watchdog period while enabled, or none at all
 *     since power-up or reset) zeroes and disables it in the same poll and
 *     latches: `V` and `E` change nothing until an `R` clears the latch;
 *   - `R` returns to the power-up state (0, disabled, no fault, no V seen);
 *   - `E 0` disables it and zeroes the setpoint; it does not clear a fault;
 *   - only a valid `V` feeds the watchdog; a V value above 10000 mV never gets
 *     here: the parser rejects it;
 *   - the output rises towards the setpoint by at most slew_mv_per_tick per tick
 *     and falls at once.
 */
#ifndef DEAP_SAFETY_H
#define DEAP_SAFETY_H

#include <stdbool.h>
#include <stdint.h>

#include "proto.h"

typedef enum { AMP_OK = 0, AMP_FAULT_WD, AMP_FAULT_OC, AMP_FAULT_OV } amp_fault_t;

/* What the M lines report: 'E' enabled, 'D' disabled, 'F' faulted (with its code). */
typedef enum { AMP_MODE_DISABLED = 'D', AMP_MODE_ENABLED = 'E', AMP_MODE_FAULTED = 'F' } amp_mode_t;

/* The answer to a command: applied, or refused (E 1 while a fault is latched). */
typedef enum { AMP_APPLIED = 0, AMP_REFUSED } amp_result_t;

typedef struct {
    int32_t over_current_na;     /* a current above this trips OC */
    int32_t over_voltage_dv;     /* a high voltage above this trips OV */
} amp_limits_t;

/* Time is the sample timer's tick count (32 bits, wrap-safe): no division
 * on the AVR's hot path. */
typedef struct {
    bool enabled;
    amp_fault_t fault;           /* latched until CMD_RESET */
    bool fed;                    /* a valid V arrived since power-up or the last R */
    uint16_t setpoint_mv;        /* last valid V (0 after E 0, a fault or R) */
    uint16_t output_mv;          /* what is applied: the setpoint, reached at the slew limit */
    uint32_t last_v;             /* tick of the last valid V */
    uint32_t last_step;          /* tick of the last poll (the slew's time base) */
    uint32_t watchdog_ticks;     /* the watchdog period in ticks */
    uint16_t slew_mv_per_tick;   /* largest rise of the output per tick */
} amp_t;

void amp_init(amp_t *a, uint32_t watchdog_ticks, uint16_t slew_mv_per_tick);
amp_result_t amp_command(amp_t *a, const command_t *cmd, uint32_t now);
/* Check the watchdog and the monitors, and step the slew; on a fault the output is
 * already zeroed and disabled when this returns. Faults are checked only while
 * enabled, so a fault is reported once and not at every poll afterwards. */
amp_fault_t amp_poll(amp_t *a, uint32_t now, int32_t hv_dv, int32_t current_na,
                     const amp_limits_t *limits);
/* What goes to the DAC: the slewed output while enabled, else 0. */
uint16_t amp_output_mv(const amp_t *a);
amp_mode_t amp_mode(const amp_t *a);
/* Fault code as sent in `F <CODE>` lines ("WD", "OC", "OV"; "" for none). */
const char *amp_fault_code(amp_fault_t fault);

/* DAC code for an output in mV: a 12-bit DAC whose full scale (code 4096)
 * is dac_full_scale_mv at the op-amp stage's output. Rounded to nearest. */
uint16_t dac_code_of_mv(uint16_t mv, uint16_t dac_full_scale_mv);

#endif
