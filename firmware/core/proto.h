/* Line protocol of the acquisition board (the board's half of
 * src/deap_driver/deap_driver/protocol.py). Hardware-free: host tests compile it
 * with gcc, the image with avr-gcc. Every rule here mirrors protocol.py; the
 * shared vectors in firmware/tests/vectors.json keep the two in step. */
#ifndef DEAP_PROTO_H
#define DEAP_PROTO_H

#include <stdbool.h>
#include <stdint.h>

/* Longest valid line, LF included [bytes] (protocol.MAX_LINE_BYTES). */
#define PROTO_MAX_LINE 64
/* Largest V command [mV] (protocol.MAX_COMMAND_MV). */
#define PROTO_MAX_COMMAND_MV 10000u

/* Why a line was not used; the names are protocol.Reject's values. */
typedef enum {
    REJ_NONE = 0,
    REJ_EMPTY,
    REJ_NON_ASCII,
    REJ_TOO_LONG,
    REJ_MALFORMED,
    REJ_BAD_CHECKSUM,
    REJ_MISSING_CHECKSUM,
    REJ_OUT_OF_RANGE,
} proto_reject_t;

const char *proto_reject_name(proto_reject_t reason);

/* ---- framing: bytes in, lines out, memory bounded whatever arrives ---- */
typedef enum { FRAMER_NONE, FRAMER_LINE, FRAMER_TOO_LONG } framer_event_t;

typedef struct {
    uint8_t buf[PROTO_MAX_LINE];  /* the line so far, without its LF */
    uint8_t len;
    bool skipping;                /* inside a too-long line, up to its LF */
    bool complete;                /* buf holds a line handed out by the last call */
} line_framer_t;

void framer_init(line_framer_t *f);
/* Feed one byte. FRAMER_LINE: f->buf[0..f->len) holds a complete line (valid
 * until the next call). FRAMER_TOO_LONG: a line exceeded PROTO_MAX_LINE; it is
 * reported once and skipped up to its LF. */
framer_event_t framer_feed(line_framer_t *f, uint8_t byte);

/* ---- host -> board commands ---- */
typedef enum { CMD_VOLTAGE, CMD_ENABLE, CMD_RESET } command_kind_t;

typedef struct {
    command_kind_t kind;
    uint16_t value;               /* mV for CMD_VOLTAGE, 0/1 for CMD_ENABLE, 0 for CMD_RESET */
} command_t;

/* Parse one line without its LF (a trailing CR is ignored). */
proto_reject_t proto_parse_command(const uint8_t *line, uint8_t len, bool require_checksum,
                                   command_t *out);

/* ---- board -> host lines. Each writes a whole line with its LF into out
 * (at least PROTO_MAX_LINE bytes) and returns its length. ---- */
uint8_t proto_checksum(const uint8_t *data, uint8_t len);
uint8_t proto_format_load_cell(char *out, uint64_t t_us, int32_t counts, bool with_checksum);
/* hv in 0.1 V and current in nA: fixed point, no floats on the AVR. `mode` is the
 * board's state, 'E', 'D' or 'F'; `code` the fault code after an 'F' (ignored otherwise). */
uint8_t proto_format_monitor(char *out, int32_t hv_dv, int32_t current_na, char mode,
                             const char *code, bool with_checksum);
uint8_t proto_format_fault(char *out, const char *code, const char *text, bool with_checksum);
uint8_t proto_format_info(char *out, const char *text, bool with_checksum);

#endif
