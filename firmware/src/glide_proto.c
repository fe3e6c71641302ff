/**
 * @file glide_proto.c
 * @brief ArUcoGlide link protocol implementation: CRC-16/CCITT-FALSE, COBS, frame encode/parse
 *        and the resynchronising streaming decoder. Portable C99, no heap, never reads or
 *        writes outside the buffers it is given.
 */
#include "glide_proto.h"

uint16_t glide_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < len; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int b = 0; b < 8; b++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

size_t glide_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap)
{
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    if (cap == 0) {
        return 0;
    }
    for (size_t i = 0; i < len; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
            if (code_at >= cap) {
                return 0;
            }
        } else {
            if (o >= cap) {
                return 0;
            }
            out[o++] = in[i];
            code++;
            if (code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
                if (code_at >= cap) {
                    return 0;
                }
            }
        }
    }
    out[code_at] = code;
    return o;
}

int glide_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap)
{
    size_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i];
        if (code == 0 || i + code > len) {
            return GLIDE_ERR_COBS;
        }
        i++;
        for (uint8_t k = 1; k < code; k++) {
            if (o >= cap) {
                return GLIDE_ERR_OVERSIZE;
            }
            out[o++] = in[i++];
        }
        if (code < 0xFF && i < len) {
            if (o >= cap) {
                return GLIDE_ERR_OVERSIZE;
            }
            out[o++] = 0;
        }
    }
    return (int)o;
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        p[i] = (uint8_t)((v >> (8 * i)) & 0xFFu);
    }
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static int16_t as_i16(uint16_t v)
{
    /* Two's complement without implementation-defined conversion. */
    return v < 0x8000u ? (int16_t)v : (int16_t)(-(int32_t)(0x10000ul - v));
}

size_t glide_encode(const glide_frame_t *f, uint8_t *out, size_t cap)
{
    uint8_t raw[GLIDE_MAX_FRAME];
    size_t n = 3;
    raw[0] = GLIDE_PROTO_VERSION;
    raw[1] = f->type;
    raw[2] = f->seq;
    switch (f->type) {
    case GLIDE_TYPE_COMMAND:
        put_u16(raw + 3, (uint16_t)f->u.command.servo_lower_cdeg);
        put_u16(raw + 5, (uint16_t)f->u.command.servo_upper_cdeg);
        raw[7] = f->u.command.motors;
        raw[8] = f->u.command.mode;
        n += GLIDE_LEN_COMMAND;
        break;
    case GLIDE_TYPE_HEARTBEAT:
        break;
    case GLIDE_TYPE_STATE:
        put_u16(raw + 3, (uint16_t)f->u.state.servo_lower_cdeg);
        put_u16(raw + 5, (uint16_t)f->u.state.servo_upper_cdeg);
        raw[7] = f->u.state.motors;
        raw[8] = f->u.state.link_watchdog_tripped;
        put_u16(raw + 9, f->u.state.faults);
        put_u32(raw + 11, f->u.state.firmware_version);
        n += GLIDE_LEN_STATE;
        break;
    case GLIDE_TYPE_HELLO:
        put_u32(raw + 3, f->u.hello.firmware_version);
        raw[7] = f->u.hello.protocol_version;
        n += GLIDE_LEN_HELLO;
        break;
    default:
        return 0;
    }
    put_u16(raw + n, glide_crc16(raw, n));
    n += 2;
    size_t e = glide_cobs_encode(raw, n, out, cap);
    if (e == 0 || e >= cap) {
        return 0;
    }
    out[e] = 0x00;
    return e + 1;
}

int glide_parse(const uint8_t *frame, size_t len, glide_frame_t *out)
{
    if (len < GLIDE_OVERHEAD) {
        return GLIDE_ERR_SHORT;
    }
    if (len > GLIDE_MAX_FRAME) {
        return GLIDE_ERR_OVERSIZE;
    }
    uint16_t found = get_u16(frame + len - 2);
    if (glide_crc16(frame, len - 2) != found) {
        return GLIDE_ERR_CRC;
    }
    if (frame[0] != GLIDE_PROTO_VERSION) {
        return GLIDE_ERR_VERSION;
    }
    const uint8_t *p = frame + 3;
    size_t plen = len - GLIDE_OVERHEAD;
    size_t want;
    switch (frame[1]) {
    case GLIDE_TYPE_COMMAND: want = GLIDE_LEN_COMMAND; break;
    case GLIDE_TYPE_HEARTBEAT: want = GLIDE_LEN_HEARTBEAT; break;
    case GLIDE_TYPE_STATE: want = GLIDE_LEN_STATE; break;
    case GLIDE_TYPE_HELLO: want = GLIDE_LEN_HELLO; break;
    default: return GLIDE_ERR_TYPE;
    }
    if (plen != want) {
        return GLIDE_ERR_LENGTH;
    }
    out->type = frame[1];
    out->seq = frame[2];
    switch (frame[1]) {
    case GLIDE_TYPE_COMMAND:
        out->u.command.servo_lower_cdeg = as_i16(get_u16(p));
        out->u.command.servo_upper_cdeg = as_i16(get_u16(p + 2));
        out->u.command.motors = p[4];
        out->u.command.mode = p[5];
        break;
    case GLIDE_TYPE_STATE:
        out->u.state.servo_lower_cdeg = as_i16(get_u16(p));
        out->u.state.servo_upper_cdeg = as_i16(get_u16(p + 2));
        out->u.state.motors = p[4];
        out->u.state.link_watchdog_tripped = p[5];
        out->u.state.faults = get_u16(p + 6);
        out->u.state.firmware_version = get_u32(p + 8);
        break;
    case GLIDE_TYPE_HELLO:
        out->u.hello.firmware_version = get_u32(p);
        out->u.hello.protocol_version = p[4];
        break;
    default:
        break;
    }
    return GLIDE_OK_FRAME;
}

void glide_decoder_init(glide_decoder_t *d)
{
    d->len = 0;
    d->overflow = 0;
}

int glide_decoder_push(glide_decoder_t *d, uint8_t byte, glide_frame_t *out)
{
    if (byte != 0x00) {
        if (d->len < GLIDE_MAX_ENCODED) {
            d->buf[d->len++] = byte;
        } else {
            d->overflow = 1;
        }
        return GLIDE_NEED_MORE;
    }
    /* Delimiter: whatever came before it is one frame (or garbage). */
    size_t len = d->len;
    int overflow = d->overflow;
    glide_decoder_init(d);
    if (overflow) {
        return GLIDE_ERR_OVERSIZE;
    }
    if (len == 0) {
        return GLIDE_NEED_MORE;
    }
    uint8_t raw[GLIDE_MAX_FRAME];
    int n = glide_cobs_decode(d->buf, len, raw, sizeof raw);
    if (n < 0) {
        return n;
    }
    return glide_parse(raw, (size_t)n, out);
}

const char *glide_error_name(int code)
{
    switch (code) {
    case GLIDE_OK_FRAME: return "ok";
    case GLIDE_NEED_MORE: return "none";
    case GLIDE_ERR_OVERSIZE: return "oversize";
    case GLIDE_ERR_COBS: return "cobs";
    case GLIDE_ERR_SHORT: return "short";
    case GLIDE_ERR_CRC: return "crc";
    case GLIDE_ERR_VERSION: return "version";
    case GLIDE_ERR_TYPE: return "type";
    case GLIDE_ERR_LENGTH: return "length";
    default: return "unknown";
    }
}
