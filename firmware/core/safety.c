#include "safety.h"

void amp_init(amp_t *a, uint32_t watchdog_ticks, uint16_t slew_mv_per_tick)
{
    a->enabled = false;
    a->fault = AMP_OK;
    a->fed = false;
    a->setpoint_mv = 0;
    a->output_mv = 0;
    a->last_v = 0;
    a->last_step = 0;
    a->watchdog_ticks = watchdog_ticks;
    a->slew_mv_per_tick = slew_mv_per_tick;
}

static void zero_and_disable(amp_t *a)
{
    a->enabled = false;
    a->setpoint_mv = 0;
    a->output_mv = 0;
}

amp_result_t amp_command(amp_t *a, const command_t *cmd, uint32_t now)
{
    switch (cmd->kind) {
    case CMD_RESET:
        zero_and_disable(a);
        a->fault = AMP_OK;
        a->fed = false;                 /* the host sends V again before its E 1 */
        return AMP_APPLIED;
    case CMD_VOLTAGE:
        if (a->fault != AMP_OK)
            return AMP_APPLIED;         /* latched: nothing changes until R */
        a->setpoint_mv = cmd->value;
        a->fed = true;                  /* only a valid V feeds the watchdog */
        a->last_v = now;
        if (a->output_mv > a->setpoint_mv)
            a->output_mv = a->setpoint_mv;      /* falls at once */
        return AMP_APPLIED;
    case CMD_ENABLE:
    default:
        if (!cmd->value) {
            zero_and_disable(a);        /* a latched fault stays latched */
            return AMP_APPLIED;
        }
        if (a->fault != AMP_OK)
            return AMP_REFUSED;
        a->enabled = true;              /* the output rises from 0 at the slew limit */
        return AMP_APPLIED;
    }
}

amp_fault_t amp_poll(amp_t *a, uint32_t now, int32_t hv_dv, int32_t current_na,
                     const amp_limits_t *limits)
{
    uint32_t dt = now - a->last_step;   /* wrap-safe */
    a->last_step = now;
    if (!a->enabled)
        return AMP_OK;
    amp_fault_t fault = AMP_OK;
    if (!a->fed || (uint32_t)(now - a->last_v) > a->watchdog_ticks)   /* wrap-safe */
        fault = AMP_FAULT_WD;
    else if (current_na > limits->over_current_na)
        fault = AMP_FAULT_OC;
    else if (hv_dv > limits->over_voltage_dv)
        fault = AMP_FAULT_OV;
    if (fault != AMP_OK) {
        zero_and_disable(a);
        a->fault = fault;
        return fault;
    }
    if (a->output_mv < a->setpoint_mv) {
        uint16_t room = (uint16_t)(a->setpoint_mv - a->output_mv);
        /* room <= 10000, so dt * slew is only computed when it is below room */
        uint32_t rise = dt >= room ? room : dt * a->slew_mv_per_tick;
        a->output_mv = (uint16_t)(a->output_mv + (rise > room ? room : rise));
    }
    return AMP_OK;
}

uint16_t amp_output_mv(const amp_t *a)
{
    return a->enabled ? a->output_mv : 0;
}

amp_mode_t amp_mode(const amp_t *a)
{
    if (a->fault != AMP_OK)
        return AMP_MODE_FAULTED;
    return a->enabled ? AMP_MODE_ENABLED : AMP_MODE_DISABLED;
}

const char *amp_fault_code(amp_fault_t fault)
{
    switch (fault) {
    case AMP_FAULT_WD: return "WD";
    case AMP_FAULT_OC: return "OC";
    case AMP_FAULT_OV: return "OV";
    default: return "";
    }
}

uint16_t dac_code_of_mv(uint16_t mv, uint16_t dac_full_scale_mv)
{
    uint32_t code = ((uint32_t)mv * 4096u + dac_full_scale_mv / 2u) / dac_full_scale_mv;
    return code > 4095u ? 4095u : (uint16_t)code;
}
