#include "spi.h"

#include <avr/io.h>
#include <util/delay.h>

#include "pins.h"

static uint8_t spi_transfer(uint8_t out)
{
    SPDR = out;
    while (!(SPSR & _BV(SPIF))) {
    }
    return SPDR;
}

/* ADS1220: SPI mode 1; MCP4921: mode 0. 2 MHz for both (ADS1220 max 4 MHz). */
static void spi_mode(uint8_t cpha)
{
    SPCR = (uint8_t)(_BV(SPE) | _BV(MSTR) | _BV(SPR0) | (cpha ? _BV(CPHA) : 0));
    SPSR = 0;                                      /* F_CPU / 16 = 1 MHz without SPI2X */
    SPSR |= _BV(SPI2X);                            /* -> F_CPU / 8 = 2 MHz */
}

void spi_init(void)
{
    ADC_CS_PORT |= _BV(ADC_CS);
    DAC_CS_PORT |= _BV(DAC_CS);
    ADC_CS_DDR |= _BV(ADC_CS);
    DAC_CS_DDR |= _BV(DAC_CS);
    SPI_DDR |= _BV(SPI_SCK) | _BV(SPI_MOSI);
    SPI_DDR &= (uint8_t)~_BV(SPI_MISO);
    spi_mode(0);
}

static void adc_select(void)
{
    spi_mode(1);
    ADC_CS_PORT &= (uint8_t)~_BV(ADC_CS);
}

static void adc_deselect(void)
{
    ADC_CS_PORT |= _BV(ADC_CS);
}

void ads1220_init(void)
{
    adc_select();
    spi_transfer(ADS1220_RESET);
    adc_deselect();
    _delay_us(100);                                /* reset takes 50 us + 32 clocks */
    adc_select();
    spi_transfer(ADS1220_WREG0_4);
    spi_transfer(ADS1220_REG0);
    spi_transfer(ADS1220_REG1);
    spi_transfer(ADS1220_REG2);
    spi_transfer(ADS1220_REG3);
    adc_deselect();
    adc_select();
    spi_transfer(ADS1220_START);
    adc_deselect();
}

int32_t ads1220_read(void)
{
    adc_select();
    spi_transfer(ADS1220_RDATA);
    uint32_t raw = (uint32_t)spi_transfer(0) << 16;
    raw |= (uint32_t)spi_transfer(0) << 8;
    raw |= spi_transfer(0);
    adc_deselect();
    if (raw & 0x800000ul)                          /* two's complement, 24 bits */
        raw |= 0xff000000ul;
    return (int32_t)raw;
}

void mcp4921_write(uint16_t code)
{
    uint16_t word = (uint16_t)(0x3000u | (code & 0x0fffu));    /* /GA=1 (1x), /SHDN=1 */
    spi_mode(0);
    DAC_CS_PORT &= (uint8_t)~_BV(DAC_CS);
    spi_transfer((uint8_t)(word >> 8));
    spi_transfer((uint8_t)word);
    DAC_CS_PORT |= _BV(DAC_CS);
}
