/* simavr harness: runs the real firmware image (build/deap_board.elf) on a
 * simulated ATmega2560 at 16 MHz and gives it the board's surroundings:
 *
 *   - UART0 (load-cell link) and UART1 (amplifier link) bridged to ptys, with
 *     stable symlinks the drivers open as their serial.port;
 *   - an ADS1220 bridge ADC on SPI (chip select PB0): answers RESET, WREG,
 *     START and RDATA with the counts set on stdin;
 *   - an MCP4921 DAC on SPI (chip select PB4): every code written is reported;
 *   - the HV enable line (PA0): every change is reported;
 *   - the HV and current monitors: the MCU ADC pins A0/A1, set on stdin.
 *
 * Simulated time is paced to wall time (speed, 0 = as fast as possible): the
 * harness sleeps while the simulated clock is ahead of the wall clock times
 * speed, and runs as fast as it can while behind; it never skips simulated
 * time, so a slow machine slows the board instead of breaking its timing.
 *
 *   - a plant in lock-step on request (the fifth argument "plant"): every 1 ms
 *     of simulated time the harness writes "t=<sim_us> plant <dac_code> <enable>"
 *     and waits for "step <counts> <hv_monitor_mV> <current_monitor_mV>" on
 *     stdin before it runs the MCU on, so the plant (deap_bench.hil) is
 *     stepped on the MCU's clock, whatever the wall clock does;
 *
 *   - a noisy amplifier link on request: the next fault line, or the next monitor
 *     line that says "faulted", with one bit flipped or dropped.
 *
 * stdin:  counts <n> | adc <channel> <mV> | stats | quit
 *         step <counts> <hv_mV> <current_mV>   the plant's answer (plant mode): the
 *                                     bridge counts, the A0 and A1 pin voltages
 *         corrupt F|MF <byte> <bit>   flip bit <bit> of byte <byte> of the next F line
 *                                     (F) or the next M line with state F (MF) on UART1
 *         drop F|MF                   drop the next such line
 *         unplug 0|1                  the USB link of UART0 (load cell) or UART1 (amplifier)
 *                                     pulled: its pty closes (the host reads a hang-up), the
 *                                     board runs on and its bytes go nowhere
 * stdout: ready <load_cell_path> <amplifier_path>
 *         t=<sim_us> plant <dac_code> <enable>   (plant mode) one request per 1 ms
 *         t=<sim_us> dac <code> | t=<sim_us> enable <0|1> | t=<sim_us> ads1220 config <r0..r3>
 *         t=<sim_us> host <line>      each line the host sent on the amplifier link
 *         t=<sim_us> board <line>     each F line the board sent (as sent, before any flip)
 *         t=<sim_us> corrupted <F|MF> <byte> <bit> | t=<sim_us> dropped <F|MF>
 *         stats sim_s=<> wall_s=<> speed=<> lc_bytes=<> amp_bytes=<> lc_dropped=<> amp_dropped=<>
 *         (dropped: bytes the pty could not take, e.g. before the host opened it)
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_adc.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>

#include "spi.h"

static avr_t *avr;

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static uint64_t sim_us(void)
{
    return avr->cycle * 1000000ull / avr->frequency;
}

/* ---------------------------------------------------------------- ptys */
typedef struct {
    char name;                  /* '0' or '1' */
    int master, slave;
    char link[512];
    uint8_t out[1 << 16];
    size_t out_len;
    uint8_t in[4096];
    size_t in_len, in_pos;
    bool xon;
    uint64_t bytes_out, dropped;
} pty_uart_t;

static pty_uart_t uarts[2];

static void out_byte(pty_uart_t *u, uint8_t byte)
{
    if (u->out_len < sizeof u->out)
        u->out[u->out_len++] = byte;
    else
        u->dropped++;
}

/* The amplifier link's lines, one at a time, so one can be corrupted or dropped. */
enum { RULE_F, RULE_MF, RULES };
static const char *const RULE_NAMES[RULES] = {"F", "MF"};
typedef struct {
    bool active, drop;
    int byte, bit;
} rule_t;
static rule_t rules[RULES];
static uint8_t amp_line[256];
static size_t amp_line_len;

static void amp_line_done(pty_uart_t *u)
{
    int kind = -1;
    if (amp_line_len >= 2 && amp_line[0] == 'F' && amp_line[1] == ' ') {
        kind = RULE_F;
        size_t n = amp_line[amp_line_len - 1] == '\n' ? amp_line_len - 1 : amp_line_len;
        printf("t=%llu board %.*s\n", (unsigned long long)sim_us(), (int)n, amp_line);
        fflush(stdout);
    } else if (amp_line_len >= 2 && amp_line[0] == 'M' && memmem(amp_line, amp_line_len, " F ", 3)) {
        kind = RULE_MF;
    }
    if (kind >= 0 && rules[kind].active) {
        rule_t *r = &rules[kind];
        r->active = false;
        if (r->drop) {
            printf("t=%llu dropped %s\n", (unsigned long long)sim_us(), RULE_NAMES[kind]);
            fflush(stdout);
            amp_line_len = 0;
            return;
        }
        if (r->byte >= 0 && (size_t)r->byte < amp_line_len)
            amp_line[r->byte] ^= (uint8_t)(1u << (r->bit & 7));
        printf("t=%llu corrupted %s %d %d\n", (unsigned long long)sim_us(), RULE_NAMES[kind],
               r->byte, r->bit);
        fflush(stdout);
    }
    for (size_t i = 0; i < amp_line_len; i++)
        out_byte(u, amp_line[i]);
    amp_line_len = 0;
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    pty_uart_t *u = param;
    if (u->name != '1') {
        out_byte(u, (uint8_t)value);
        return;
    }
    if (amp_line_len < sizeof amp_line)
        amp_line[amp_line_len++] = (uint8_t)value;
    if ((uint8_t)value == '\n' || amp_line_len == sizeof amp_line)
        amp_line_done(u);
}

/* The host's lines on the amplifier link, reported as the board reads them. */
static char host_line[256];
static size_t host_line_len;

static void host_byte(uint8_t byte)
{
    if (byte == '\n' || host_line_len == sizeof host_line - 1) {
        printf("t=%llu host %.*s\n", (unsigned long long)sim_us(), (int)host_line_len, host_line);
        fflush(stdout);
        host_line_len = 0;
        return;
    }
    host_line[host_line_len++] = (char)((byte >= 0x20 && byte <= 0x7e) ? byte : '?');
}

static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value;
    ((pty_uart_t *)param)->xon = true;
}

static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value;
    ((pty_uart_t *)param)->xon = false;
}

static void uart_attach(pty_uart_t *u, char name, const char *link)
{
    u->name = name;
    if (openpty(&u->master, &u->slave, NULL, NULL, NULL) < 0) {
        perror("openpty");
        exit(1);
    }
    struct termios t;
    tcgetattr(u->slave, &t);
    cfmakeraw(&t);
    tcsetattr(u->slave, TCSANOW, &t);
    fcntl(u->master, F_SETFL, fcntl(u->master, F_GETFL) | O_NONBLOCK);
    /* the slave end stays open here, so the host can open and close it freely */
    snprintf(u->link, sizeof u->link, "%s", link);
    char tmp[600];
    snprintf(tmp, sizeof tmp, "%s.tmp%d", link, (int)getpid());
    unlink(tmp);
    if (symlink(ttyname(u->slave), tmp) < 0 || rename(tmp, link) < 0) {
        perror("symlink");
        exit(1);
    }
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(name), &flags);
    flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;       /* bytes go to the pty, not our stdout */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(name), &flags);
    u->xon = true;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUTPUT),
                            uart_out_hook, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUT_XON),
                            uart_xon_hook, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUT_XOFF),
                            uart_xoff_hook, u);
}

static void uart_unplug(pty_uart_t *u)
{
    if (u->master < 0)
        return;
    close(u->master);
    close(u->slave);
    u->master = u->slave = -1;
    unlink(u->link);
    printf("t=%llu unplugged %c\n", (unsigned long long)sim_us(), u->name);
    fflush(stdout);
}

static void uart_pump(pty_uart_t *u)
{
    if (u->master < 0) {            /* unplugged: what the board sends is lost */
        u->dropped += u->out_len;
        u->out_len = 0;
        return;
    }
    if (u->out_len) {
        ssize_t n = write(u->master, u->out, u->out_len);
        if (n < 0)
            n = 0;
        /* what the pty cannot take is lost, like a UART nobody reads */
        u->dropped += u->out_len - (size_t)n;
        u->bytes_out += (uint64_t)n;
        u->out_len = 0;
    }
    if (u->in_pos == u->in_len) {
        ssize_t n = read(u->master, u->in, sizeof u->in);
        u->in_pos = 0;
        u->in_len = n > 0 ? (size_t)n : 0;
    }
    avr_irq_t *input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(u->name), UART_IRQ_INPUT);
    while (u->xon && u->in_pos < u->in_len) {
        if (u->name == '1')
            host_byte(u->in[u->in_pos]);
        avr_raise_irq(input, u->in[u->in_pos++]);
    }
}

/* ---------------------------------------------------------------- SPI devices */
static bool adc_selected, dac_selected;
static int32_t bridge_counts;
/* The conversion result an RDATA shifts out, taken as the command byte arrives: the real
 * ADS1220 holds its output register through a read, and the plant may step between the
 * bytes (a read torn across a step read 2^16 counts off where the counts crossed one). */
static uint32_t rdata_latched;
static uint8_t spi_frame[8];
static unsigned spi_len;
static unsigned dac_code_reported = 0xffff;

static void report_dac(void)
{
    if (spi_len >= 2) {
        unsigned code = ((unsigned)spi_frame[0] << 8 | spi_frame[1]) & 0x0fffu;
        printf("t=%llu dac %u\n", (unsigned long long)sim_us(), code);
        fflush(stdout);
        dac_code_reported = code;
    }
}

static void report_adc_frame(void)
{
    if (spi_len == 5 && spi_frame[0] == ADS1220_WREG0_4) {
        printf("t=%llu ads1220 config %02x %02x %02x %02x\n", (unsigned long long)sim_us(),
               spi_frame[1], spi_frame[2], spi_frame[3], spi_frame[4]);
        fflush(stdout);
    }
}

static void cs_adc_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    bool selected = value == 0;
    if (adc_selected && !selected)
        report_adc_frame();
    if (selected && !adc_selected)
        spi_len = 0;
    adc_selected = selected;
}

static void cs_dac_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    bool selected = value == 0;
    if (dac_selected && !selected)
        report_dac();
    if (selected && !dac_selected)
        spi_len = 0;
    dac_selected = selected;
}

/* The MCU clocked out one byte; answer with the byte the device shifts back. */
static void spi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    uint8_t reply = 0xff;
    if (spi_len < sizeof spi_frame)
        spi_frame[spi_len] = (uint8_t)value;
    spi_len++;
    if (adc_selected && spi_frame[0] == ADS1220_RDATA) {
        if (spi_len == 1)
            rdata_latched = (uint32_t)bridge_counts & 0xffffffu;
        else if (spi_len <= 4)
            reply = (uint8_t)(rdata_latched >> (8 * (4 - spi_len)));   /* MSB first */
    }
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT), reply);
}

static bool enable_level;

static void enable_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    enable_level = value != 0;
    printf("t=%llu enable %u\n", (unsigned long long)sim_us(), value ? 1u : 0u);
    fflush(stdout);
}

/* ---------------------------------------------------------------- control */
static double wall_start;
static bool quit;
static bool step_answered;     /* plant mode: the answer to the last request came */

static void control_line(char *line)
{
    long a, b, c;
    if (sscanf(line, "step %ld %ld %ld", &a, &b, &c) == 3) {
        bridge_counts = (int32_t)a;
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, 0), (uint32_t)b);
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, 1), (uint32_t)c);
        step_answered = true;
    } else if (sscanf(line, "counts %ld", &a) == 1) {
        bridge_counts = (int32_t)a;
    } else if (sscanf(line, "adc %ld %ld", &a, &b) == 2) {
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, (int)a), (uint32_t)b);
    } else if (strncmp(line, "corrupt ", 8) == 0 || strncmp(line, "drop ", 5) == 0) {
        bool drop = line[0] == 'd';
        char kind[4] = "";
        int byte = -1, bit = 0;
        if (drop ? sscanf(line, "drop %3s", kind) == 1
                 : sscanf(line, "corrupt %3s %d %d", kind, &byte, &bit) == 3) {
            int k = strcmp(kind, "F") == 0 ? RULE_F : strcmp(kind, "MF") == 0 ? RULE_MF : -1;
            if (k >= 0)
                rules[k] = (rule_t){.active = true, .drop = drop, .byte = byte, .bit = bit};
        }
    } else if (sscanf(line, "unplug %ld", &a) == 1) {
        if (a == 0 || a == 1)
            uart_unplug(&uarts[a]);
    } else if (strncmp(line, "stats", 5) == 0) {
        double sim_s = (double)avr->cycle / avr->frequency;
        double wall_s = wall_now() - wall_start;
        printf("stats sim_s=%.6f wall_s=%.6f speed=%.3f lc_bytes=%llu amp_bytes=%llu "
               "lc_dropped=%llu amp_dropped=%llu\n",
               sim_s, wall_s, sim_s / wall_s, (unsigned long long)uarts[0].bytes_out,
               (unsigned long long)uarts[1].bytes_out, (unsigned long long)uarts[0].dropped,
               (unsigned long long)uarts[1].dropped);
        fflush(stdout);
    } else if (strncmp(line, "quit", 4) == 0) {
        quit = true;
    }
}

/* Read and act on what stdin holds; wait up to timeout_ms (-1: until something comes). */
static void control_pump(int timeout_ms)
{
    static char buf[1024];
    static size_t len;
    struct pollfd p = {.fd = 0, .events = POLLIN};
    if (poll(&p, 1, timeout_ms) <= 0)
        return;
    ssize_t n = read(0, buf + len, sizeof buf - 1 - len);
    if (n <= 0) {
        quit = true;                /* the test process went away */
        return;
    }
    len += (size_t)n;
    char *nl;
    while ((nl = memchr(buf, '\n', len)) != NULL) {
        *nl = '\0';
        control_line(buf);
        size_t used = (size_t)(nl - buf) + 1;
        memmove(buf, nl + 1, len - used);
        len -= used;
    }
    if (len == sizeof buf - 1)
        len = 0;
}

/* Plant mode: ask for the plant's step over the last 1 ms and wait for its answer. The
 * DAC code is the last one the MCU latched (0 before the first), the enable the PA0 level. */
static void plant_exchange(void)
{
    unsigned code = dac_code_reported == 0xffff ? 0u : dac_code_reported;
    printf("t=%llu plant %u %u\n", (unsigned long long)sim_us(), code, enable_level ? 1u : 0u);
    fflush(stdout);
    step_answered = false;
    while (!step_answered && !quit)
        control_pump(-1);
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: %s <firmware.elf> <load_cell_link> <amplifier_link> [speed [plant]]\n",
                argv[0]);
        return 2;
    }
    double speed = argc > 4 ? atof(argv[4]) : 1.0;
    bool plant_mode = argc > 5 && strcmp(argv[5], "plant") == 0;
    if (argc > 5 && !plant_mode) {
        fprintf(stderr, "unknown mode %s (the only one is: plant)\n", argv[5]);
        return 2;
    }
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) {
        fprintf(stderr, "simavr has no atmega2560\n");
        return 1;
    }
    avr_init(avr);
    avr->frequency = 16000000;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr_load_firmware(avr, &fw);
    avr->frequency = 16000000;

    uart_attach(&uarts[0], '0', argv[2]);
    uart_attach(&uarts[1], '1', argv[3]);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT),
                            spi_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 0), cs_adc_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 4), cs_dac_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('A'), 0), enable_hook, NULL);
    adc_selected = dac_selected = false;

    printf("ready %s %s\n", argv[2], argv[3]);
    fflush(stdout);
    wall_start = wall_now();
    /* The ptys are pumped and the pace checked every 0.1 ms of simulated time, and the harness
     * sleeps once it is 0.2 ms ahead: a byte the UART sent reaches its pty within about 0.3 ms
     * of the wall time it was sent at, as the host would see it from a real board. */
    const avr_cycle_count_t chunk = avr->frequency / 10000;
    const avr_cycle_count_t plant_period = avr->frequency / 1000;   /* the plant's 1 ms step */
    avr_cycle_count_t next = chunk, next_plant = plant_period;
    while (!quit) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "the simulated MCU stopped (state %d)\n", state);
            return 1;
        }
        if (avr->cycle < next)
            continue;
        next += chunk;
        if (plant_mode && avr->cycle >= next_plant) {
            next_plant += plant_period;
            plant_exchange();
        }
        uart_pump(&uarts[0]);
        uart_pump(&uarts[1]);
        control_pump(0);
        if (speed > 0) {
            double ahead = (double)avr->cycle / avr->frequency / speed - (wall_now() - wall_start);
            if (ahead > 0.0002)
                usleep((useconds_t)(ahead * 1e6));
        }
    }
    for (int i = 0; i < 2; i++)
        if (uarts[i].master >= 0)
            unlink(uarts[i].link);
    return 0;
}
