#include "proto.h"

#include <string.h>

const char *proto_reject_name(proto_reject_t reason)
{
    switch (reason) {
    case REJ_NONE: return "none";
    case REJ_EMPTY: return "empty";
    case REJ_NON_ASCII: return "non_ascii";
    case REJ_TOO_LONG: return "too_long";
    case REJ_MALFORMED: return "malformed";
    case REJ_BAD_CHECKSUM: return "bad_checksum";
    case REJ_MISSING_CHECKSUM: return "missing_checksum";
    case REJ_OUT_OF_RANGE: return "out_of_range";
    }
    return "?";
}

void framer_init(line_framer_t *f)
{
    f->len = 0;
    f->skipping = false;
    f->complete = false;
}

framer_event_t framer_feed(line_framer_t *f, uint8_t byte)
{
    if (f->complete) {              /* the previous call handed out a line */
        f->complete = false;
        f->len = 0;
    }
    if (byte == '\n') {
        if (f->skipping) {          /* the end of a line already reported too long */
            f->skipping = false;
            return FRAMER_NONE;
        }
        f->complete = true;
        return FRAMER_LINE;
    }
    if (f->skipping)
        return FRAMER_NONE;
    /* as protocol.LineFramer: a line is too long as soon as it plus its LF
     * exceed PROTO_MAX_LINE, even before the LF arrives */
    if ((uint16_t)f->len + 1u + 1u > PROTO_MAX_LINE) {
        f->len = 0;
        f->skipping = true;
        return FRAMER_TOO_LONG;
    }
    f->buf[f->len++] = byte;
    return FRAMER_NONE;
}

static bool is_hex(uint8_t c)
{
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
}

static uint8_t hex_value(uint8_t c)
{
    if (c <= '9')
        return (uint8_t)(c - '0');
    if (c >= 'a')
        return (uint8_t)(c - 'a' + 10);
    return (uint8_t)(c - 'A' + 10);
}

uint8_t proto_checksum(const uint8_t *data, uint8_t len)
{
    uint8_t x = 0;
    for (uint8_t i = 0; i < len; i++)
        x ^= data[i];
    return x;
}

/* protocol._unwrap: the checks common to every line. On success *payload_len
 * is the length of the payload (without CR and *HH). */
static proto_reject_t unwrap(const uint8_t *line, uint8_t len, bool require_checksum,
                             uint8_t *payload_len)
{
    if (len > 0 && line[len - 1] == '\r')
        len--;
    if (len == 0)
        return REJ_EMPTY;
    if ((uint16_t)len + 1u > PROTO_MAX_LINE)
        return REJ_TOO_LONG;
    for (uint8_t i = 0; i < len; i++)
        if (line[i] < 0x20 || line[i] > 0x7e)
            return REJ_NON_ASCII;
    /* the last '*', if exactly two hex digits follow it, starts a checksum */
    if (len >= 3 && line[len - 3] == '*' && is_hex(line[len - 2]) && is_hex(line[len - 1])) {
        uint8_t expected = (uint8_t)(hex_value(line[len - 2]) << 4 | hex_value(line[len - 1]));
        if (proto_checksum(line, (uint8_t)(len - 3)) != expected)
            return REJ_BAD_CHECKSUM;
        *payload_len = (uint8_t)(len - 3);
        return REJ_NONE;
    }
    if (require_checksum)
        return REJ_MISSING_CHECKSUM;
    *payload_len = len;
    return REJ_NONE;
}

/* 1..max_digits decimal digits making up the rest of the payload. */
static bool parse_digits(const uint8_t *s, uint8_t len, uint8_t max_digits, uint32_t *value)
{
    if (len == 0 || len > max_digits)
        return false;
    uint32_t v = 0;
    for (uint8_t i = 0; i < len; i++) {
        if (s[i] < '0' || s[i] > '9')
            return false;
        v = v * 10u + (uint32_t)(s[i] - '0');
    }
    *value = v;
    return true;
}

proto_reject_t proto_parse_command(const uint8_t *line, uint8_t len, bool require_checksum,
                                   command_t *out)
{
    uint8_t n = 0;
    proto_reject_t r = unwrap(line, len, require_checksum, &n);
    if (r != REJ_NONE)
        return r;
    if (n == 1 && line[0] == 'R') {
        out->kind = CMD_RESET;
        out->value = 0;
        return REJ_NONE;
    }
    if (n < 3 || line[1] != ' ')
        return REJ_MALFORMED;
    uint32_t value;
    if (line[0] == 'V') {
        if (!parse_digits(line + 2, (uint8_t)(n - 2), 5, &value))
            return REJ_MALFORMED;
        if (value > PROTO_MAX_COMMAND_MV)
            return REJ_OUT_OF_RANGE;    /* rejected, never clamped */
        out->kind = CMD_VOLTAGE;
        out->value = (uint16_t)value;
        return REJ_NONE;
    }
    if (line[0] == 'E') {
        if (n != 3 || (line[2] != '0' && line[2] != '1'))
            return REJ_MALFORMED;
        out->kind = CMD_ENABLE;
        out->value = (uint16_t)(line[2] - '0');
        return REJ_NONE;
    }
    return REJ_MALFORMED;
}

/* ---- formatting ---- */

/* Decimal digits without any division: the AVR has no divide instruction and
 * a 64-bit software division per digit would cost more than a sample period. */
static uint8_t put_u64(char *out, uint64_t v)
{
    static const uint64_t POW10[20] = {
        10000000000000000000ull, 1000000000000000000ull, 100000000000000000ull,
        10000000000000000ull, 1000000000000000ull, 100000000000000ull, 10000000000000ull,
        1000000000000ull, 100000000000ull, 10000000000ull, 1000000000ull, 100000000ull,
        10000000ull, 1000000ull, 100000ull, 10000ull, 1000ull, 100ull, 10ull, 1ull};
    uint8_t n = 0;
    uint8_t i = 0;
    if (v <= 0xffffffffull) {       /* 32-bit arithmetic for the first 71 minutes */
        static const uint32_t POW10_32[10] = {
            1000000000ul, 100000000ul, 10000000ul, 1000000ul, 100000ul, 10000ul, 1000ul,
            100ul, 10ul, 1ul};
        uint32_t w = (uint32_t)v;
        while (i < 9 && w < POW10_32[i])
            i++;
        for (; i < 10; i++) {
            char d = '0';
            while (w >= POW10_32[i]) {
                w -= POW10_32[i];
                d++;
            }
            out[n++] = d;
        }
        return n;
    }
    while (v < POW10[i])
        i++;
    for (; i < 20; i++) {
        char d = '0';
        while (v >= POW10[i]) {
            v -= POW10[i];
            d++;
        }
        out[n++] = d;
    }
    return n;
}

static uint8_t put_i32(char *out, int32_t v)
{
    if (v < 0) {
        out[0] = '-';
        return (uint8_t)(1 + put_u64(out + 1, (uint64_t)(-(int64_t)v)));
    }
    return put_u64(out, (uint64_t)v);
}

/* value / 10^decimals with exactly `decimals` digits after the point. */
static uint8_t put_fixed(char *out, int32_t value, uint8_t decimals)
{
    char digits[24];
    uint32_t mag = value < 0 ? (uint32_t)(-(int64_t)value) : (uint32_t)value;
    uint8_t want = (uint8_t)(decimals + 1);      /* at least one digit before the point */
    uint8_t len = put_u64(digits + 12, mag);
    uint8_t pad = len < want ? (uint8_t)(want - len) : 0;
    const char *d = digits + 12 - pad;
    for (uint8_t k = 0; k < pad; k++)
        digits[12 - pad + k] = '0';
    len = (uint8_t)(len + pad);
    uint8_t n = 0;
    if (value < 0)
        out[n++] = '-';
    for (uint8_t k = 0; k < len; k++) {
        if (decimals && k == len - decimals)
            out[n++] = '.';
        out[n++] = d[k];
    }
    return n;
}

static uint8_t put_text(char *out, uint8_t n, const char *text, uint8_t room)
{
    /* only printable ASCII, and never past room: a line must stay valid */
    while (*text && n < room) {
        char c = *text++;
        out[n++] = (c >= 0x20 && c <= 0x7e && c != '*') ? c : '?';
    }
    return n;
}

static const char HEX_DIGITS[] = "0123456789ABCDEF";

static uint8_t finish(char *out, uint8_t n, bool with_checksum)
{
    if (with_checksum) {
        uint8_t x = proto_checksum((const uint8_t *)out, n);
        out[n++] = '*';
        out[n++] = HEX_DIGITS[x >> 4];
        out[n++] = HEX_DIGITS[x & 0x0f];
    }
    out[n++] = '\n';
    return n;
}

/* room for the payload so that payload + "*HH" + LF fit PROTO_MAX_LINE */
#define PAYLOAD_ROOM (PROTO_MAX_LINE - 4)

uint8_t proto_format_load_cell(char *out, uint64_t t_us, int32_t counts, bool with_checksum)
{
    uint8_t n = put_u64(out, t_us);
    out[n++] = ',';
    n = (uint8_t)(n + put_i32(out + n, counts));
    return finish(out, n, with_checksum);
}

uint8_t proto_format_monitor(char *out, int32_t hv_dv, int32_t current_na, char mode,
                             const char *code, bool with_checksum)
{
    uint8_t n = 0;
    out[n++] = 'M';
    out[n++] = ' ';
    n = (uint8_t)(n + put_fixed(out + n, hv_dv, 1));
    out[n++] = ',';
    n = (uint8_t)(n + put_fixed(out + n, current_na, 3));
    out[n++] = ' ';
    out[n++] = mode;
    if (mode == 'F') {
        out[n++] = ' ';
        n = put_text(out, n, code, (uint8_t)(n + 8));
    }
    return finish(out, n, with_checksum);
}

uint8_t proto_format_fault(char *out, const char *code, const char *text, bool with_checksum)
{
    uint8_t n = 0;
    out[n++] = 'F';
    out[n++] = ' ';
    n = put_text(out, n, code, 10);
    if (text && *text) {
        out[n++] = ' ';
        n = put_text(out, n, text, PAYLOAD_ROOM);
    }
    return finish(out, n, with_checksum);
}

uint8_t proto_format_info(char *out, const char *text, bool with_checksum)
{
    uint8_t n = 0;
    out[n++] = 'I';
    if (text && *text) {
        out[n++] = ' ';
        n = put_text(out, n, text, PAYLOAD_ROOM);
    }
    return finish(out, n, with_checksum);
}
