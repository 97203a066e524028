/* Host test shell of the firmware core: drives board.c with a simulated
 * clock, bridge ADC, monitors and DAC from commands on stdin, so pytest can
 * run the shared vectors (firmware/tests/vectors.json) against the very code
 * the image runs. Every command's output ends with a line "ok".
 *
 *   feed <hex>                bytes on the amplifier link
 *   advance <ms>              run the main loop for ms (one poll per tick)
 *   trace <ms>                as advance, printing after each poll
 *                             "t <tick> <enabled> <output_mv> <dac> <fault or ->"
 *   stall <ticks>             the timer ticks but the main loop does not run
 *   monitor <hv_dv> <na>      what the monitors read from now on
 *   counts <n>                what the bridge ADC reads from now on
 *   state                     "state enabled=E output_mv=M dac=D rejected=R skipped=S fault=F"
 *                             (fault: the latched code, or - for none)
 *   amp                       lines the board sent on the amplifier link since last time
 *   lc                        load-cell lines since last time
 *   parse <hex>               framer + parser only: "cmd V 100" / "rej malformed" per line
 *   fmt_lc <t_us> <counts> <ck>, fmt_m <hv_dv> <na> <ck> <mode> [code], fmt_f <code> <ck> [text]
 *   limits                    the compiled limits: "limits watchdog_ms=.. over_current_na=..
 *                             over_voltage_dv=.. slew_mv_per_ms=.. max_mv=.. max_dac=.."
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "board.h"
#include "config.h"

static int32_t bridge_counts;
static int32_t mon_hv_dv, mon_na;
static bool out_enabled;
static uint16_t out_code;
static char amp_out[65536];
static size_t amp_len;
static char lc_out[1 << 20];
static size_t lc_len;
static uint64_t ticks;

static int32_t read_bridge(void) { return bridge_counts; }
static void read_monitors(int32_t *hv_dv, int32_t *na) { *hv_dv = mon_hv_dv; *na = mon_na; }
static void set_output(bool enabled, uint16_t code) { out_enabled = enabled; out_code = code; }

static bool append(char *buf, size_t *len, size_t cap, const char *line, uint8_t n)
{
    if (*len + n >= cap)
        return false;
    memcpy(buf + *len, line, n);
    *len += n;
    return true;
}
static bool send_lc(const char *l, uint8_t n) { return append(lc_out, &lc_len, sizeof lc_out, l, n); }
static bool send_amp(const char *l, uint8_t n) { return append(amp_out, &amp_len, sizeof amp_out, l, n); }

static const board_hal_t HAL = {read_bridge, read_monitors, set_output, send_lc, send_amp};

static size_t unhex(const char *hex, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (hex[0] && hex[1] && n < cap) {
        unsigned v;
        if (sscanf(hex, "%2x", &v) != 1)
            break;
        out[n++] = (uint8_t)v;
        hex += 2;
    }
    return n;
}

static void dump(char *buf, size_t *len)
{
    fwrite(buf, 1, *len, stdout);
    *len = 0;
}

int main(void)
{
    static board_t board;
    const board_config_t cfg = {
        .with_checksum = BOARD_WITH_CHECKSUM, .require_checksum = BOARD_REQUIRE_CHECKSUM,
        .sample_period_us = BOARD_SAMPLE_PERIOD_US, .dac_full_scale_mv = BOARD_DAC_FULL_SCALE_MV,
        .watchdog_ms = BOARD_WATCHDOG_MS, .slew_mv_per_ms = BOARD_SLEW_MV_PER_MS,
        .limits = {.over_current_na = BOARD_OVER_CURRENT_NA,
                   .over_voltage_dv = BOARD_OVER_VOLTAGE_DV},
    };
    out_enabled = true;             /* garbage before init: board_init must clear it */
    out_code = 4095;
    board_init(&board, &HAL, &cfg);
    static char cmd[4096];
    static uint8_t bytes[2048];
    char arg[4096];
    while (fgets(cmd, sizeof cmd, stdin)) {
        long long a = 0, b = 0, c = 0;
        if (sscanf(cmd, "feed %4095s", arg) == 1) {
            size_t n = unhex(arg, bytes, sizeof bytes);
            for (size_t i = 0; i < n; i++)
                board_on_amplifier_byte(&board, bytes[i], ticks);
        } else if (sscanf(cmd, "advance %lld", &a) == 1) {
            uint64_t per_ms = 1000u / BOARD_SAMPLE_PERIOD_US;
            for (long long i = 0; i < a * (long long)per_ms; i++)
                board_poll(&board, ++ticks);
        } else if (sscanf(cmd, "trace %lld", &a) == 1) {
            uint64_t per_ms = 1000u / BOARD_SAMPLE_PERIOD_US;
            for (long long i = 0; i < a * (long long)per_ms; i++) {
                board_poll(&board, ++ticks);
                const char *code = amp_fault_code(board.amp.fault);
                printf("t %" PRIu64 " %d %u %u %s\n", ticks, out_enabled,
                       amp_output_mv(&board.amp), out_code, *code ? code : "-");
            }
        } else if (sscanf(cmd, "stall %lld", &a) == 1) {
            ticks += (uint64_t)a;
            board_poll(&board, ticks);
        } else if (sscanf(cmd, "monitor %lld %lld", &a, &b) == 2) {
            mon_hv_dv = (int32_t)a;
            mon_na = (int32_t)b;
        } else if (sscanf(cmd, "counts %lld", &a) == 1) {
            bridge_counts = (int32_t)a;
        } else if (strncmp(cmd, "state", 5) == 0) {
            const char *code = amp_fault_code(board.amp.fault);
            printf("state enabled=%d output_mv=%u dac=%u rejected=%" PRIu32 " skipped=%" PRIu32
                   " fault=%s\n", out_enabled, amp_output_mv(&board.amp), out_code,
                   board.rejected, board.sampler.skipped, *code ? code : "-");
        } else if (strncmp(cmd, "limits", 6) == 0) {
            printf("limits watchdog_ms=%u over_current_na=%ld over_voltage_dv=%ld "
                   "slew_mv_per_ms=%u max_mv=%u max_dac=%u\n", BOARD_WATCHDOG_MS,
                   (long)BOARD_OVER_CURRENT_NA, (long)BOARD_OVER_VOLTAGE_DV, BOARD_SLEW_MV_PER_MS,
                   PROTO_MAX_COMMAND_MV,
                   dac_code_of_mv(PROTO_MAX_COMMAND_MV, BOARD_DAC_FULL_SCALE_MV));
        } else if (strncmp(cmd, "amp", 3) == 0) {
            dump(amp_out, &amp_len);
        } else if (strncmp(cmd, "lc", 2) == 0) {
            dump(lc_out, &lc_len);
        } else if (sscanf(cmd, "parse %4095s", arg) == 1 || strcmp(cmd, "parse\n") == 0) {
            if (strcmp(cmd, "parse\n") == 0)
                arg[0] = '\0';
            size_t n = unhex(arg, bytes, sizeof bytes);
            line_framer_t f;
            framer_init(&f);
            for (size_t i = 0; i < n; i++) {
                framer_event_t ev = framer_feed(&f, bytes[i]);
                if (ev == FRAMER_TOO_LONG) {
                    printf("rej too_long\n");
                } else if (ev == FRAMER_LINE) {
                    command_t parsed;
                    proto_reject_t r = proto_parse_command(f.buf, f.len, false, &parsed);
                    proto_reject_t rc = proto_parse_command(f.buf, f.len, true, &parsed);
                    if (r == REJ_NONE && parsed.kind == CMD_RESET)
                        printf("cmd R");
                    else if (r == REJ_NONE)
                        printf("cmd %c %u", parsed.kind == CMD_VOLTAGE ? 'V' : 'E', parsed.value);
                    else
                        printf("rej %s", proto_reject_name(r));
                    printf(" | %s\n", rc == REJ_NONE ? "ok" : proto_reject_name(rc));
                }
            }
        } else if (sscanf(cmd, "fmt_lc %llu %lld %lld", (unsigned long long *)&a, &b, &c) == 3) {
            char line[PROTO_MAX_LINE];
            fwrite(line, 1, proto_format_load_cell(line, (uint64_t)a, (int32_t)b, c != 0), stdout);
        } else if (sscanf(cmd, "fmt_m %lld %lld %lld %15s", &a, &b, &c, arg) == 4) {
            char line[PROTO_MAX_LINE];
            char code[16] = "";
            if (sscanf(cmd, "fmt_m %*d %*d %*d %*s %15s", code) != 1)
                code[0] = '\0';
            fwrite(line, 1, proto_format_monitor(line, (int32_t)a, (int32_t)b, arg[0], code, c != 0),
                   stdout);
        } else if (sscanf(cmd, "fmt_f %15s %lld", arg, &c) == 2) {
            char line[PROTO_MAX_LINE];
            const char *text = strchr(cmd + 6 + strlen(arg), ' ');
            text = text ? strchr(text + 1, ' ') : NULL;
            char t[256] = "";
            if (text) {
                strncpy(t, text + 1, sizeof t - 1);
                t[strcspn(t, "\n")] = '\0';
            }
            fwrite(line, 1, proto_format_fault(line, arg, t, c != 0), stdout);
        } else {
            printf("error unknown command %s", cmd);
        }
        printf("ok\n");
        fflush(stdout);
    }
    return 0;
}
