/* The sample scheduler: a hardware timer ticks at the sample rate and the
 * main loop takes one ADC sample per tick. Hardware-free: the timer ISR only
 * increments a tick counter; this module turns ticks into stamps.
 *
 * Stamps are the tick's time in microseconds on a 64-bit count that never
 * wraps (protocol: t_us strictly increasing). If the main loop falls more
 * than SAMPLER_MAX_LAG ticks behind, the oldest ticks are skipped (counted
 * in `skipped`) rather than sent late in a burst: stamps stay increasing,
 * and the host sees the gap. */
#ifndef DEAP_SAMPLER_H
#define DEAP_SAMPLER_H

#include <stdbool.h>
#include <stdint.h>

#define SAMPLER_MAX_LAG 4u

typedef struct {
    uint32_t period_us;
    uint64_t taken;              /* ticks already turned into samples */
    uint64_t t_us;               /* stamp of the last sample (kept by addition) */
    uint32_t skipped;
} sampler_t;

void sampler_init(sampler_t *s, uint32_t period_us);
/* `ticks`: the timer's tick count now. True when a sample is due: *t_us is its stamp. */
bool sampler_take(sampler_t *s, uint64_t ticks, uint64_t *t_us);

#endif
