#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

/* 256-byte rings indexed by uint8_t: the wrap is free. 1 Mbaud drains 100
 * bytes per ms, so a few lines of backlog at most. */
typedef struct {
    volatile uint8_t buf[256];
    volatile uint8_t head, tail;
} ring_t;

static ring_t tx0, tx1, rx1;

static uint8_t ring_free(const ring_t *r)
{
    return (uint8_t)(255u - (uint8_t)(r->head - r->tail));
}

void uart_init(uint32_t baud)
{
    /* U2X: UBRR = F_CPU / (8 baud) - 1; 1 Mbaud -> 1, exact at 16 MHz */
    uint16_t ubrr = (uint16_t)(F_CPU / (8UL * baud) - 1UL);
    UBRR0 = ubrr;
    UCSR0A = _BV(U2X0);
    UCSR0B = _BV(TXEN0);                           /* the load-cell link is send-only */
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);            /* 8N1 */
    UBRR1 = ubrr;
    UCSR1A = _BV(U2X1);
    UCSR1B = _BV(TXEN1) | _BV(RXEN1) | _BV(RXCIE1);
    UCSR1C = _BV(UCSZ11) | _BV(UCSZ10);
}

static bool ring_put(ring_t *r, const char *data, uint8_t len)
{
    if (ring_free(r) < len)
        return false;
    uint8_t h = r->head;
    for (uint8_t i = 0; i < len; i++)
        r->buf[h++] = (uint8_t)data[i];
    r->head = h;                                   /* publish after the bytes */
    return true;
}

bool uart0_write(const char *data, uint8_t len)
{
    bool ok = ring_put(&tx0, data, len);
    UCSR0B |= _BV(UDRIE0);
    return ok;
}

bool uart1_write(const char *data, uint8_t len)
{
    bool ok = ring_put(&tx1, data, len);
    UCSR1B |= _BV(UDRIE1);
    return ok;
}

int16_t uart1_read(void)
{
    if (rx1.head == rx1.tail)
        return -1;
    uint8_t c = rx1.buf[rx1.tail];
    rx1.tail++;
    return c;
}

ISR(USART0_UDRE_vect)
{
    if (tx0.head == tx0.tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx0.buf[tx0.tail++];
}

ISR(USART1_UDRE_vect)
{
    if (tx1.head == tx1.tail) {
        UCSR1B &= (uint8_t)~_BV(UDRIE1);
        return;
    }
    UDR1 = tx1.buf[tx1.tail++];
}

ISR(USART1_RX_vect)
{
    uint8_t c = UDR1;
    if ((uint8_t)(rx1.head + 1u) != rx1.tail)      /* full: drop (the framer copes) */
        rx1.buf[rx1.head++] = c;
}
