/* The board's behaviour on both links, hardware-free: the AVR main loop and
 * the host test shell drive the same code through board_hal_t.
 *
 * Load-cell link: one `t_us,counts` line per sampler tick; nothing is read.
 * Amplifier link: V/E/R commands in; M lines (with the board's state) at
 * BOARD_MONITOR_PERIOD_MS, F lines on faults and on an E 1 refused while a fault
 * is latched, I lines for the banner and for rejected commands out. */
#ifndef DEAP_BOARD_H
#define DEAP_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "proto.h"
#include "safety.h"
#include "sampler.h"

#define BOARD_MONITOR_PERIOD_MS 10u   /* 100 Hz M lines (protocol: 50-200 Hz) */
#define BOARD_FW_VERSION "1.1"

typedef struct {
    int32_t (*read_bridge)(void);                         /* signed ADC counts */
    void (*read_monitors)(int32_t *hv_dv, int32_t *current_na);
    /* Drive the output. Called with enabled=false before any zeroing takes
     * effect, so the hardware layer can drop the enable line first. */
    void (*set_output)(bool enabled, uint16_t dac_code);
    /* Queue a line on a link; false (line dropped, counted) if it does not fit. */
    bool (*send_load_cell)(const char *line, uint8_t len);
    bool (*send_amplifier)(const char *line, uint8_t len);
} board_hal_t;

typedef struct {
    bool with_checksum;           /* append *HH to every line the board sends */
    bool require_checksum;        /* reject commands without a valid *HH */
    uint32_t sample_period_us;
    uint16_t dac_full_scale_mv;   /* op-amp stage output at DAC code 4096 */
    uint16_t watchdog_ms;         /* no valid V for longer than this while enabled trips WD */
    uint16_t slew_mv_per_ms;      /* largest rise of the output */
    amp_limits_t limits;
} board_config_t;

typedef struct {
    const board_hal_t *hal;
    board_config_t cfg;
    sampler_t sampler;
    amp_t amp;
    line_framer_t framer;
    uint32_t next_monitor;        /* tick of the next M line */
    uint32_t monitor_ticks;
    int32_t hv_dv, current_na;    /* latest monitor reading */
    uint16_t dac_code;            /* what the DAC holds now */
    bool output_enabled;          /* what the enable line says now */
    uint32_t rejected;            /* commands rejected, all reasons */
    uint32_t lines_dropped;       /* lines that did not fit a TX buffer */
} board_t;

/* Power-up: output 0 and disabled (set_output(false, 0) is called), banner sent. */
void board_init(board_t *b, const board_hal_t *hal, const board_config_t *cfg);
/* One byte received on the amplifier link at tick count `ticks`. */
void board_on_amplifier_byte(board_t *b, uint8_t byte, uint64_t ticks);
/* Call from the main loop as often as possible: due samples, watchdog, monitors. */
void board_poll(board_t *b, uint64_t ticks);

#endif
