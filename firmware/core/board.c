#include "board.h"

#include <stddef.h>

static void send_amp(board_t *b, const char *line, uint8_t len)
{
    if (!b->hal->send_amplifier(line, len))
        b->lines_dropped++;
}

/* Bring the hardware in line with the safety core, after every change. */
static void apply_output(board_t *b)
{
    uint16_t mv = amp_output_mv(&b->amp);
    uint16_t code = dac_code_of_mv(mv, b->cfg.dac_full_scale_mv);
    bool enabled = b->amp.enabled;
    if (code == b->dac_code && enabled == b->output_enabled)
        return;
    b->dac_code = code;
    b->output_enabled = enabled;
    b->hal->set_output(enabled, code);
}

static void send_fault(board_t *b, amp_fault_t fault, const char *text)
{
    char line[PROTO_MAX_LINE];
    if (!text)
        text = fault == AMP_FAULT_WD ? "no V command within the watchdog period"
             : fault == AMP_FAULT_OC ? "over-current" : "over-voltage";
    send_amp(b, line, proto_format_fault(line, amp_fault_code(fault), text, b->cfg.with_checksum));
}

void board_init(board_t *b, const board_hal_t *hal, const board_config_t *cfg)
{
    b->hal = hal;
    b->cfg = *cfg;
    sampler_init(&b->sampler, cfg->sample_period_us);
    /* 32-bit arithmetic: int is 16 bits on the AVR */
    amp_init(&b->amp, (uint32_t)cfg->watchdog_ms * 1000ul / cfg->sample_period_us,
             (uint16_t)((uint32_t)cfg->slew_mv_per_ms * cfg->sample_period_us / 1000ul));
    framer_init(&b->framer);
    b->monitor_ticks = (uint32_t)BOARD_MONITOR_PERIOD_MS * 1000ul / cfg->sample_period_us;
    b->next_monitor = b->monitor_ticks;
    b->hv_dv = b->current_na = 0;
    b->rejected = b->lines_dropped = 0;
    b->dac_code = 0;
    b->output_enabled = false;
    hal->set_output(false, 0);      /* power-up: 0 and disabled, whatever came before */
    char line[PROTO_MAX_LINE];
    send_amp(b, line, proto_format_info(line, "deap-board firmware " BOARD_FW_VERSION,
                                        cfg->with_checksum));
}

void board_on_amplifier_byte(board_t *b, uint8_t byte, uint64_t ticks)
{
    proto_reject_t reason;
    command_t cmd;
    switch (framer_feed(&b->framer, byte)) {
    case FRAMER_NONE:
        return;
    case FRAMER_TOO_LONG:
        reason = REJ_TOO_LONG;
        break;
    default:
        reason = proto_parse_command(b->framer.buf, b->framer.len, b->cfg.require_checksum, &cmd);
        break;
    }
    if (reason == REJ_NONE) {
        amp_result_t result = amp_command(&b->amp, &cmd, (uint32_t)ticks);
        apply_output(b);
        if (result == AMP_REFUSED)      /* E 1 on a faulted board: say the fault again */
            send_fault(b, b->amp.fault, "latched, E 1 refused until R");
        return;
    }
    /* a rejected line changes nothing (and feeds no watchdog); say why */
    b->rejected++;
    char line[PROTO_MAX_LINE];
    char text[24] = "rejected ";
    const char *name = proto_reject_name(reason);
    uint8_t n = 9;
    while (*name && n < sizeof text - 1)
        text[n++] = *name++;
    text[n] = '\0';
    send_amp(b, line, proto_format_info(line, text, b->cfg.with_checksum));
}

void board_poll(board_t *b, uint64_t ticks)
{
    uint64_t t_us;
    char line[PROTO_MAX_LINE];
    while (sampler_take(&b->sampler, ticks, &t_us)) {
        int32_t counts = b->hal->read_bridge();
        if (!b->hal->send_load_cell(line, proto_format_load_cell(line, t_us, counts,
                                                                 b->cfg.with_checksum)))
            b->lines_dropped++;
    }
    uint32_t now = (uint32_t)ticks;
    bool monitor_due = (int32_t)(now - b->next_monitor) >= 0;
    if (monitor_due) {
        b->next_monitor += b->monitor_ticks;
        if ((int32_t)(now - b->next_monitor) >= 0)   /* fell behind: no burst */
            b->next_monitor = now + b->monitor_ticks;
        b->hal->read_monitors(&b->hv_dv, &b->current_na);
    }
    amp_fault_t fault = amp_poll(&b->amp, now, b->hv_dv, b->current_na, &b->cfg.limits);
    apply_output(b);                /* the slew's step, or the zeroing of a fault */
    if (fault != AMP_OK)
        send_fault(b, fault, NULL); /* after the hardware is at 0 */
    if (monitor_due)                /* every M line says the state: a lost F line hides nothing */
        send_amp(b, line, proto_format_monitor(line, b->hv_dv, b->current_na,
                                               (char)amp_mode(&b->amp),
                                               amp_fault_code(b->amp.fault),
                                               b->cfg.with_checksum));
}
