/* The board's thin hardware layer: timer, UARTs, SPI devices, MCU ADC and
 * enable line wired into the hardware-free core (core/board.c). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#include "board.h"
#include "config.h"
#include "pins.h"
#include "spi.h"
#include "uart.h"

/* The only state an ISR touches: the sample tick count (64 bits, never wraps). */
static volatile uint64_t timer_ticks;

ISR(TIMER1_COMPA_vect)
{
    timer_ticks++;
}

static uint64_t ticks_now(void)
{
    uint64_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        t = timer_ticks;
    }
    return t;
}

static void timer_init(uint32_t period_us)
{
    /* CTC, prescaler 8: 2 counts per us; 1000 us -> OCR1A = 1999 */
    TCCR1A = 0;
    TCCR1B = _BV(WGM12) | _BV(CS11);
    OCR1A = (uint16_t)(period_us * (F_CPU / 8000000UL) - 1u);
    TIMSK1 = _BV(OCIE1A);
}

static uint16_t mcu_adc_read(uint8_t channel)
{
    ADMUX = (uint8_t)(_BV(REFS0) | (channel & 0x07));  /* AVCC reference */
    ADCSRB = 0;
    ADCSRA |= _BV(ADSC);
    while (ADCSRA & _BV(ADSC)) {
    }
    return ADC;
}

/* monitor pin mV -> monitor output V -> the quantity, in fixed point */
static int32_t adc_to_monitor_mv(uint16_t adc)
{
    return (int32_t)adc * BOARD_ADC_REF_MV * BOARD_MONITOR_DIVIDER / 1023L;
}

static void read_monitors(int32_t *hv_dv, int32_t *current_na)
{
    int32_t hv_mon_mv = adc_to_monitor_mv(mcu_adc_read(MON_HV_CHANNEL));
    int32_t i_mon_mv = adc_to_monitor_mv(mcu_adc_read(MON_CURRENT_CHANNEL));
    *hv_dv = hv_mon_mv * BOARD_HV_V_PER_MONITOR_V / 100L;     /* mV * (V/V) -> 0.1 V */
    *current_na = i_mon_mv * BOARD_UA_PER_MONITOR_V;          /* mV * (uA/V) -> nA */
}

static void set_output(bool enabled, uint16_t dac_code)
{
    if (!enabled)
        HV_EN_PORT &= (uint8_t)~_BV(HV_EN);        /* disable first, then zero */
    mcp4921_write(dac_code);
    if (enabled)
        HV_EN_PORT |= _BV(HV_EN);                  /* the value first, then enable */
}

static bool send_load_cell(const char *line, uint8_t len) { return uart0_write(line, len); }
static bool send_amplifier(const char *line, uint8_t len) { return uart1_write(line, len); }

static const board_hal_t HAL = {
    .read_bridge = ads1220_read,
    .read_monitors = read_monitors,
    .set_output = set_output,
    .send_load_cell = send_load_cell,
    .send_amplifier = send_amplifier,
};

static const board_config_t CONFIG = {
    .with_checksum = BOARD_WITH_CHECKSUM,
    .require_checksum = BOARD_REQUIRE_CHECKSUM,
    .sample_period_us = BOARD_SAMPLE_PERIOD_US,
    .dac_full_scale_mv = BOARD_DAC_FULL_SCALE_MV,
    .watchdog_ms = BOARD_WATCHDOG_MS,
    .slew_mv_per_ms = BOARD_SLEW_MV_PER_MS,
    .limits = {.over_current_na = BOARD_OVER_CURRENT_NA,
               .over_voltage_dv = BOARD_OVER_VOLTAGE_DV},
};

static board_t board;

int main(void)
{
    /* Enable line low before anything else (the pull-down held it so far). */
    HV_EN_PORT &= (uint8_t)~_BV(HV_EN);
    HV_EN_DDR |= _BV(HV_EN);
    /* A hung main loop must not hold the output: the hardware watchdog resets
     * the MCU (and a reset disables the output) after 120 ms. */
    MCUSR = 0;
    wdt_enable(WDTO_120MS);

    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1);  /* 16 MHz / 64 = 250 kHz: ~52 us */
    spi_init();
    uart_init(BOARD_BAUD);
    timer_init(BOARD_SAMPLE_PERIOD_US);
    sei();
    ads1220_init();
    board_init(&board, &HAL, &CONFIG);             /* DAC 0, output disabled, banner */

    for (;;) {
        wdt_reset();
        int16_t c;
        while ((c = uart1_read()) >= 0)
            board_on_amplifier_byte(&board, (uint8_t)c, ticks_now());
        board_poll(&board, ticks_now());
    }
}
