/* Arduino Mega 2560 wiring (firmware/README.md has the table). */
#ifndef DEAP_PINS_H
#define DEAP_PINS_H

#include <avr/io.h>

/* SPI bus (hardware SPI: D52 SCK, D51 MOSI, D50 MISO). */
#define SPI_DDR DDRB
#define SPI_SCK PB1
#define SPI_MOSI PB2
#define SPI_MISO PB3
/* ADS1220 chip select: D53 (PB0, the SPI SS pin: as an output it also keeps
 * the SPI in master mode). */
#define ADC_CS_PORT PORTB
#define ADC_CS_DDR DDRB
#define ADC_CS PB0
/* MCP4921 DAC chip select: D10 (PB4). LDAC tied to GND. */
#define DAC_CS_PORT PORTB
#define DAC_CS_DDR DDRB
#define DAC_CS PB4
/* HV enable line to the amplifier: D22 (PA0), active high, with a 10k
 * pull-down on the board so it is low during reset and bootloader. */
#define HV_EN_PORT PORTA
#define HV_EN_DDR DDRA
#define HV_EN PA0
/* Monitors on the MCU ADC: A0 = HV monitor, A1 = current monitor. */
#define MON_HV_CHANNEL 0
#define MON_CURRENT_CHANNEL 1

#endif
