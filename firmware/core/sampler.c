#include "sampler.h"

void sampler_init(sampler_t *s, uint32_t period_us)
{
    s->period_us = period_us;
    s->taken = 0;
    s->t_us = 0;
    s->skipped = 0;
}

bool sampler_take(sampler_t *s, uint64_t ticks, uint64_t *t_us)
{
    if (ticks <= s->taken)
        return false;
    if (ticks - s->taken > SAMPLER_MAX_LAG) {
        s->skipped += (uint32_t)(ticks - s->taken - 1u);
        s->taken = ticks - 1u;
        s->t_us = s->taken * (uint64_t)s->period_us;    /* rare: a multiply is fine */
    }
    s->taken++;
    s->t_us += s->period_us;
    *t_us = s->t_us;
    return true;
}
