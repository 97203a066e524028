/* Interrupt-driven UART0 (load-cell link, via the Mega's USB bridge) and
 * UART1 (amplifier link, D18 TX1 / D19 RX1). */
#ifndef DEAP_UART_H
#define DEAP_UART_H

#include <stdbool.h>
#include <stdint.h>

void uart_init(uint32_t baud);
/* Queue a whole line, or nothing if it does not fit (a line is never cut). */
bool uart0_write(const char *data, uint8_t len);
bool uart1_write(const char *data, uint8_t len);
/* One received byte of UART1, or -1. */
int16_t uart1_read(void);

#endif
