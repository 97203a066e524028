#include "safety.h"

void amp_init(amp_t *a, uint32_t watchdog_ticks)
{
    a->enabled = false;
    a->setpoint_mv = 0;
    a->last_v = 0;
    a->watchdog_ticks = watchdog_ticks;
}

static void zero_and_disable(amp_t *a)
{
    a->enabled = false;
    a->setpoint_mv = 0;
}

void amp_command(amp_t *a, const command_t *cmd, uint32_t now)
{
    if (cmd->kind == CMD_VOLTAGE) {
        a->setpoint_mv = cmd->value;
        a->last_v = now;                /* only a valid V feeds the watchdog */
    } else if (cmd->value) {
        a->enabled = true;
        a->last_v = now;                /* the host gets a full period for its first V */
    } else {
        zero_and_disable(a);
    }
}

amp_fault_t amp_poll(amp_t *a, uint32_t now, int32_t hv_dv, int32_t current_na,
                     const amp_limits_t *limits)
{
    if (!a->enabled)
        return AMP_OK;
    amp_fault_t fault = AMP_OK;
    if ((uint32_t)(now - a->last_v) > a->watchdog_ticks)   /* wrap-safe */
        fault = AMP_FAULT_WD;
    else if (current_na > limits->over_current_na)
        fault = AMP_FAULT_OC;
    else if (hv_dv > limits->over_voltage_dv)
        fault = AMP_FAULT_OV;
    if (fault != AMP_OK)
        zero_and_disable(a);
    return fault;
}

uint16_t amp_output_mv(const amp_t *a)
{
    return a->enabled ? a->setpoint_mv : 0;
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
