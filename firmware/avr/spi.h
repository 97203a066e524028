/* SPI master, the ADS1220 bridge ADC and the MCP4921 DAC. */
#ifndef DEAP_SPI_H
#define DEAP_SPI_H

#include <stdint.h>

void spi_init(void);
/* ADS1220: reset, configure (AIN0/AIN1, gain 128, 2000 SPS turbo, continuous,
 * external ratiometric reference REFP0/REFN0), start conversions. */
void ads1220_init(void);
/* The latest conversion, sign-extended 24-bit counts (RDATA command). */
int32_t ads1220_read(void);
/* 12-bit code to the MCP4921 (1x gain, buffered reference off, active). */
void mcp4921_write(uint16_t code);

/* ADS1220 commands and register values, shared with the simulator harness. */
#define ADS1220_RESET 0x06
#define ADS1220_START 0x08
#define ADS1220_RDATA 0x10
#define ADS1220_WREG0_4 0x43          /* WREG from register 0, 4 registers */
#define ADS1220_REG0 0x0E             /* MUX AIN0/AIN1, gain 128, PGA on */
#define ADS1220_REG1 0xD4             /* 2000 SPS turbo, continuous */
#define ADS1220_REG2 0x40             /* external reference REFP0/REFN0 */
#define ADS1220_REG3 0x00

#endif
