/**
 * @file test_main.c
 * @brief Host unit tests of the ArUcoGlide firmware's portable logic: CRC, COBS, the streaming
 *        decoder and each rejection, the device behaviour through a recording HAL, and the
 *        shared vectors (firmware/vectors/frames.txt, behaviour.txt) that the Rust tests also
 *        check. Usage: test_main <frames.txt> <behaviour.txt>; exit status 0 only if all pass.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "glide_device.h"
#include "glide_proto.h"

static int failures = 0;
static int checks = 0;

#define CHECK(cond, ...)                                                  \
    do {                                                                  \
        checks++;                                                         \
        if (!(cond)) {                                                    \
            failures++;                                                   \
            fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                 \
            fprintf(stderr, "\n");                                        \
        }                                                                 \
    } while (0)

/* ---- helpers ---- */

static int hex_nibble(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* Parses hex into out; returns the byte count or -1. */
static int parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[0] != ' ' && s[0] != '\n') {
        int hi = hex_nibble(s[0]), lo = s[1] ? hex_nibble(s[1]) : -1;
        if (hi < 0 || lo < 0 || n >= cap) return -1;
        out[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return (int)n;
}

static void to_hex(const uint8_t *b, size_t n, char *out)
{
    for (size_t i = 0; i < n; i++) sprintf(out + 2 * i, "%02x", b[i]);
    out[2 * n] = 0;
}

static void format_frame(const glide_frame_t *f, char *out, size_t cap)
{
    switch (f->type) {
    case GLIDE_TYPE_COMMAND:
        snprintf(out, cap, "command seq=%u lower=%d upper=%d motors=%u mode=%u", f->seq,
                 f->u.command.servo_lower_cdeg, f->u.command.servo_upper_cdeg, f->u.command.motors,
                 f->u.command.mode);
        break;
    case GLIDE_TYPE_HEARTBEAT:
        snprintf(out, cap, "heartbeat seq=%u", f->seq);
        break;
    case GLIDE_TYPE_STATE:
        snprintf(out, cap, "state seq=%u lower=%d upper=%d motors=%u watchdog=%u faults=%u fw=%lu", f->seq,
                 f->u.state.servo_lower_cdeg, f->u.state.servo_upper_cdeg, f->u.state.motors,
                 f->u.state.link_watchdog_tripped, f->u.state.faults,
                 (unsigned long)f->u.state.firmware_version);
        break;
    case GLIDE_TYPE_HELLO:
        snprintf(out, cap, "hello seq=%u fw=%lu proto=%u", f->seq, (unsigned long)f->u.hello.firmware_version,
                 f->u.hello.protocol_version);
        break;
    default:
        snprintf(out, cap, "?");
    }
}

/* Feeds bytes to a fresh decoder; writes the events as in frames.txt. */
static void decode_events(const uint8_t *b, size_t n, char *out, size_t cap)
{
    glide_decoder_t d;
    glide_decoder_init(&d);
    out[0] = 0;
    for (size_t i = 0; i < n; i++) {
        glide_frame_t f;
        int r = glide_decoder_push(&d, b[i], &f);
        char ev[160];
        if (r == GLIDE_NEED_MORE) continue;
        if (r == GLIDE_OK_FRAME) {
            char fr[150];
            format_frame(&f, fr, sizeof fr);
            snprintf(ev, sizeof ev, "ok %s", fr);
        } else {
            snprintf(ev, sizeof ev, "err %s", glide_error_name(r));
        }
        if (out[0]) strncat(out, "; ", cap - strlen(out) - 1);
        strncat(out, ev, cap - strlen(out) - 1);
    }
    if (!out[0]) snprintf(out, cap, "none");
}

static void trim(char *s)
{
    size_t n = strlen(s);
    while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ')) s[--n] = 0;
}

/* Values of the key=value tokens of an encode spec, in order. */
static int spec_values(const char *spec, long long *vals, int cap)
{
    int n = 0;
    const char *p = spec;
    while ((p = strchr(p, '=')) != NULL && n < cap) {
        vals[n++] = strtoll(p + 1, NULL, 10);
        p++;
    }
    return n;
}

/* ---- unit tests ---- */

static void test_crc(void)
{
    const char *s = "123456789";
    CHECK(glide_crc16((const uint8_t *)s, 9) == 0x29B1, "crc %04x", glide_crc16((const uint8_t *)s, 9));
    CHECK(glide_crc16(NULL, 0) == 0xFFFF, "empty crc");
}

static void test_cobs_round_trips(void)
{
    uint8_t in[300], enc[310], dec[310];
    unsigned seed = 12345;
    for (size_t len = 0; len <= 300; len += (len < 10 ? 1 : 17)) {
        for (int pattern = 0; pattern < 4; pattern++) {
            for (size_t i = 0; i < len; i++) {
                seed = seed * 1103515245u + 12345u;
                in[i] = pattern == 0 ? 0 : pattern == 1 ? (uint8_t)(1 + i % 255) : (uint8_t)(seed >> 16);
                if (pattern == 3 && i % 5 == 0) in[i] = 0;
            }
            size_t e = glide_cobs_encode(in, len, enc, sizeof enc);
            CHECK(e == len + 1 + len / 254 || (pattern != 1 && e >= len + 1), "encoded length %zu for %zu", e, len);
            int zero = 0;
            for (size_t i = 0; i < e; i++) zero |= enc[i] == 0;
            CHECK(!zero, "no zero in the encoding (len %zu)", len);
            int d = glide_cobs_decode(enc, e, dec, sizeof dec);
            CHECK(d == (int)len && memcmp(in, dec, len) == 0, "round trip len %zu pattern %d got %d", len, pattern, d);
        }
    }
    uint8_t small[4];
    CHECK(glide_cobs_encode(in, 10, small, sizeof small) == 0, "encode refuses a small buffer");
}

static void test_frame_round_trips(void)
{
    glide_frame_t f, g;
    uint8_t wire[GLIDE_MAX_WIRE];
    memset(&f, 0, sizeof f);
    f.type = GLIDE_TYPE_STATE;
    f.seq = 42;
    f.u.state.servo_lower_cdeg = -1234;
    f.u.state.servo_upper_cdeg = 17999;
    f.u.state.motors = 3;
    f.u.state.link_watchdog_tripped = 1;
    f.u.state.faults = 0xBEEF;
    f.u.state.firmware_version = 0xDEADBEEFul;
    size_t n = glide_encode(&f, wire, sizeof wire);
    CHECK(n > 0 && wire[n - 1] == 0, "encoded");
    glide_decoder_t d;
    glide_decoder_init(&d);
    int r = GLIDE_NEED_MORE;
    for (size_t i = 0; i < n; i++) {
        r = glide_decoder_push(&d, wire[i], &g);
        if (i + 1 < n) CHECK(r == GLIDE_NEED_MORE, "no event before the delimiter");
    }
    CHECK(r == GLIDE_OK_FRAME && g.type == f.type && g.seq == 42 && g.u.state.servo_lower_cdeg == -1234 &&
              g.u.state.servo_upper_cdeg == 17999 && g.u.state.faults == 0xBEEF &&
              g.u.state.firmware_version == 0xDEADBEEFul && g.u.state.link_watchdog_tripped == 1,
          "state round trip");
    f.type = 0x33;
    CHECK(glide_encode(&f, wire, sizeof wire) == 0, "unknown type not encoded");
}

static int push_all(glide_decoder_t *d, const uint8_t *b, size_t n, glide_frame_t *f)
{
    int last = GLIDE_NEED_MORE;
    for (size_t i = 0; i < n; i++) {
        int r = glide_decoder_push(d, b[i], f);
        if (r != GLIDE_NEED_MORE) last = r;
    }
    return last;
}

static void test_rejections_and_resync(void)
{
    glide_decoder_t d;
    glide_frame_t f;
    glide_decoder_init(&d);
    uint8_t hb[GLIDE_MAX_WIRE];
    f.type = GLIDE_TYPE_HEARTBEAT;
    f.seq = 9;
    size_t hbn = glide_encode(&f, hb, sizeof hb);
    uint8_t raw[GLIDE_MAX_FRAME], enc[GLIDE_MAX_WIRE];

    /* Garbage without zeros overflowing the buffer, then the delimiter. */
    uint8_t garbage[200];
    memset(garbage, 0x5A, sizeof garbage);
    CHECK(push_all(&d, garbage, sizeof garbage, &f) == GLIDE_NEED_MORE, "no event while no delimiter");
    CHECK(glide_decoder_push(&d, 0, &f) == GLIDE_ERR_OVERSIZE, "oversize");
    CHECK(push_all(&d, hb, hbn, &f) == GLIDE_OK_FRAME && f.type == GLIDE_TYPE_HEARTBEAT && f.seq == 9, "resync");

    /* Each rejection, with a valid CRC where the check is after the CRC. */
    struct { uint8_t version, type, plen; int want; } cases[] = {
        {2, GLIDE_TYPE_HEARTBEAT, 0, GLIDE_ERR_VERSION},
        {1, 0x7F, 0, GLIDE_ERR_TYPE},
        {1, GLIDE_TYPE_COMMAND, 5, GLIDE_ERR_LENGTH},
        {1, GLIDE_TYPE_STATE, 13, GLIDE_ERR_LENGTH},
        {1, GLIDE_TYPE_HELLO, 4, GLIDE_ERR_LENGTH},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        raw[0] = cases[c].version;
        raw[1] = cases[c].type;
        raw[2] = 0;
        for (uint8_t i = 0; i < cases[c].plen; i++) raw[3 + i] = (uint8_t)(i + 1);
        size_t n = 3u + cases[c].plen;
        uint16_t crc = glide_crc16(raw, n);
        raw[n++] = (uint8_t)(crc & 0xFF);
        raw[n++] = (uint8_t)(crc >> 8);
        size_t e = glide_cobs_encode(raw, n, enc, sizeof enc);
        enc[e++] = 0;
        CHECK(push_all(&d, enc, e, &f) == cases[c].want, "case %zu", c);
        /* The same with the CRC broken is a CRC error. */
        raw[n - 1] ^= 0x10;
        e = glide_cobs_encode(raw, n, enc, sizeof enc);
        enc[e++] = 0;
        CHECK(push_all(&d, enc, e, &f) == GLIDE_ERR_CRC, "case %zu with a bad crc", c);
    }
    /* Truncated (decoded shorter than 5 bytes) and malformed COBS. */
    uint8_t shortf[] = {0x03, 0x01, 0x02, 0x00};
    CHECK(push_all(&d, shortf, sizeof shortf, &f) == GLIDE_ERR_SHORT, "short");
    uint8_t badcobs[] = {0x09, 0x01, 0x00};
    CHECK(push_all(&d, badcobs, sizeof badcobs, &f) == GLIDE_ERR_COBS, "cobs");
    CHECK(push_all(&d, hb, hbn, &f) == GLIDE_OK_FRAME, "still in sync");
    /* Distinct codes. */
    int codes[] = {GLIDE_ERR_OVERSIZE, GLIDE_ERR_COBS, GLIDE_ERR_SHORT, GLIDE_ERR_CRC,
                   GLIDE_ERR_VERSION, GLIDE_ERR_TYPE, GLIDE_ERR_LENGTH};
    for (int i = 0; i < 7; i++)
        for (int j = i + 1; j < 7; j++) CHECK(codes[i] != codes[j], "distinct codes");
    /* Every byte value after every byte value: never crashes, never a false frame. */
    int ok = 0;
    for (int a = 0; a < 256; a++) {
        for (int b = 0; b < 256; b++) {
            glide_decoder_push(&d, (uint8_t)a, &f);
            if (glide_decoder_push(&d, (uint8_t)b, &f) == GLIDE_OK_FRAME) ok++;
        }
    }
    CHECK(ok == 0, "two bytes never make a frame");
}

/* ---- device through a recording HAL ---- */

typedef struct {
    int16_t servo[2];
    uint8_t motor[2];
    int servo_writes, motor_writes;
    uint8_t tx[4096];
    size_t tx_len;
    int uart_calls;
} rec_t;

static void rec_servo(void *ctx, uint8_t i, int16_t cdeg)
{
    rec_t *r = ctx;
    if (i < 2) r->servo[i] = cdeg;
    r->servo_writes++;
}

static void rec_motor(void *ctx, uint8_t i, uint8_t on)
{
    rec_t *r = ctx;
    if (i < 2) r->motor[i] = on;
    r->motor_writes++;
}

static void rec_uart(void *ctx, const uint8_t *b, size_t n)
{
    rec_t *r = ctx;
    if (r->tx_len + n <= sizeof r->tx) {
        memcpy(r->tx + r->tx_len, b, n);
        r->tx_len += n;
    }
    r->uart_calls++;
}

static void feed(glide_device_t *dev, const glide_frame_t *f, uint32_t now)
{
    uint8_t w[GLIDE_MAX_WIRE];
    size_t n = glide_encode(f, w, sizeof w);
    for (size_t i = 0; i < n; i++) glide_device_on_byte(dev, w[i], now);
}

static glide_frame_t command(int16_t lo, int16_t up, uint8_t motors)
{
    glide_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = GLIDE_TYPE_COMMAND;
    f.u.command.servo_lower_cdeg = lo;
    f.u.command.servo_upper_cdeg = up;
    f.u.command.motors = motors;
    return f;
}

static void test_device_hal(void)
{
    rec_t rec;
    memset(&rec, 0, sizeof rec);
    glide_hal_t hal = {&rec, rec_servo, rec_motor, rec_uart};
    glide_device_t dev;
    glide_device_init(&dev, &hal, GLIDE_FIRMWARE_VERSION, 1000);
    glide_device_step(&dev, 1000);
    /* Boot: HELLO then STATE, one uart write per frame. */
    CHECK(rec.uart_calls == 2, "two frames at boot, %d writes", rec.uart_calls);
    glide_decoder_t d;
    glide_decoder_init(&d);
    glide_frame_t f;
    int kinds[4], nk = 0;
    for (size_t i = 0; i < rec.tx_len; i++) {
        if (glide_decoder_push(&d, rec.tx[i], &f) == GLIDE_OK_FRAME && nk < 4) {
            kinds[nk++] = f.type;
            if (f.type == GLIDE_TYPE_HELLO)
                CHECK(f.u.hello.firmware_version == GLIDE_FIRMWARE_VERSION && f.u.hello.protocol_version == 1, "hello");
            if (f.type == GLIDE_TYPE_STATE)
                CHECK(f.u.state.servo_lower_cdeg == 9000 && f.u.state.motors == 0, "boot state");
        }
    }
    CHECK(nk == 2 && kinds[0] == GLIDE_TYPE_HELLO && kinds[1] == GLIDE_TYPE_STATE, "hello, state");
    CHECK(rec.servo[0] == 9000 && rec.servo[1] == 9000, "servos centred");

    /* Servo speed and clamp, motors. */
    glide_frame_t c = command(20000, -3000, GLIDE_MOTOR_RIGHT);
    feed(&dev, &c, 1000);
    glide_device_step(&dev, 1001);
    CHECK(rec.servo[0] == 9060 && rec.servo[1] == 8940, "60 cdeg per ms: %d %d", rec.servo[0], rec.servo[1]);
    CHECK(rec.motor[0] == 0 && rec.motor[1] == 1, "motors as commanded");
    for (uint32_t t = 1002; t <= 1300; t++) glide_device_step(&dev, t);
    CHECK(rec.servo[0] == 18000 && rec.servo[1] == 0, "clamped to range: %d %d", rec.servo[0], rec.servo[1]);
    CHECK(dev.faults & GLIDE_FAULT_TARGET_CLAMPED, "clamp flagged");
    /* STATE every 20 ms: 1000, 1020, ..., 1300 → 16. */
    CHECK(dev.states_sent == 16, "states %lu", (unsigned long)dev.states_sent);

    /* Watchdog, across the uint32 millisecond wrap. */
    glide_device_init(&dev, &hal, GLIDE_FIRMWARE_VERSION, 0xFFFFFF00ul);
    feed(&dev, &c, 0xFFFFFF00ul);
    uint32_t t = 0xFFFFFF00ul;
    for (int i = 0; i <= 500; i++, t++) glide_device_step(&dev, t);
    CHECK(!dev.watchdog_tripped && rec.motor[0] == 0, "not yet at 500 ms");
    glide_device_step(&dev, t);
    CHECK(dev.watchdog_tripped && rec.motor[0] == 1 && rec.motor[1] == 1, "tripped after 500 ms");
    int16_t held = rec.servo[0];
    glide_device_step(&dev, t + 100);
    CHECK(rec.servo[0] == held, "held");
    c = command(9000, 9000, 0);
    feed(&dev, &c, t + 100);
    glide_device_step(&dev, t + 101);
    CHECK(!dev.watchdog_tripped && rec.motor[0] == 0 && rec.motor[1] == 0, "a command clears it");
}

/* ---- shared vectors ---- */

static void test_frame_vectors(const char *path)
{
    FILE *fp = fopen(path, "r");
    CHECK(fp != NULL, "open %s", path);
    if (!fp) return;
    char line[2048];
    int n = 0;
    while (fgets(line, sizeof line, fp)) {
        trim(line);
        if (!line[0] || line[0] == '#') continue;
        char *arrow = strstr(line, " => ");
        CHECK(arrow != NULL, "malformed vector line: %s", line);
        if (!arrow) continue;
        *arrow = 0;
        const char *want = arrow + 4;
        n++;
        uint8_t bytes[1024];
        char got[2048];
        if (strncmp(line, "encode ", 7) == 0) {
            const char *spec = line + 7;
            long long v[8];
            int nv = spec_values(spec, v, 8);
            glide_frame_t f;
            memset(&f, 0, sizeof f);
            f.seq = (uint8_t)v[0];
            if (strncmp(spec, "command ", 8) == 0 && nv == 5) {
                f.type = GLIDE_TYPE_COMMAND;
                f.u.command.servo_lower_cdeg = (int16_t)v[1];
                f.u.command.servo_upper_cdeg = (int16_t)v[2];
                f.u.command.motors = (uint8_t)v[3];
                f.u.command.mode = (uint8_t)v[4];
            } else if (strncmp(spec, "heartbeat ", 10) == 0 && nv == 1) {
                f.type = GLIDE_TYPE_HEARTBEAT;
            } else if (strncmp(spec, "state ", 6) == 0 && nv == 7) {
                f.type = GLIDE_TYPE_STATE;
                f.u.state.servo_lower_cdeg = (int16_t)v[1];
                f.u.state.servo_upper_cdeg = (int16_t)v[2];
                f.u.state.motors = (uint8_t)v[3];
                f.u.state.link_watchdog_tripped = (uint8_t)v[4];
                f.u.state.faults = (uint16_t)v[5];
                f.u.state.firmware_version = (uint32_t)v[6];
            } else if (strncmp(spec, "hello ", 6) == 0 && nv == 3) {
                f.type = GLIDE_TYPE_HELLO;
                f.u.hello.firmware_version = (uint32_t)v[1];
                f.u.hello.protocol_version = (uint8_t)v[2];
            } else {
                CHECK(0, "unknown encode spec: %s", spec);
                continue;
            }
            size_t w = glide_encode(&f, bytes, sizeof bytes);
            to_hex(bytes, w, got);
            CHECK(strcmp(got, want) == 0, "encode %s: got %s want %s", spec, got, want);
            /* And the wire bytes decode back to the spec. */
            int b = parse_hex(want, bytes, sizeof bytes);
            decode_events(bytes, b < 0 ? 0 : (size_t)b, got, sizeof got);
            char expect[2100];
            snprintf(expect, sizeof expect, "ok %s", spec);
            CHECK(strcmp(got, expect) == 0, "decode of encoded %s: got %s", spec, got);
        } else if (strncmp(line, "decode ", 7) == 0) {
            int b = parse_hex(line + 7, bytes, sizeof bytes);
            CHECK(b >= 0, "bad hex %s", line + 7);
            if (b < 0) continue;
            decode_events(bytes, (size_t)b, got, sizeof got);
            CHECK(strcmp(got, want) == 0, "decode %s: got '%s' want '%s'", line + 7, got, want);
        } else {
            CHECK(0, "unknown vector: %s", line);
        }
    }
    fclose(fp);
    CHECK(n >= 15, "at least 15 vectors, found %d", n);
    printf("frames.txt: %d vectors\n", n);
}

static void test_behaviour(const char *path)
{
    FILE *fp = fopen(path, "r");
    CHECK(fp != NULL, "open %s", path);
    if (!fp) return;
    glide_device_t dev;
    glide_device_init(&dev, NULL, GLIDE_FIRMWARE_VERSION, 0);
    char line[1024];
    int lineno = 0, n = 0;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        trim(line);
        if (!line[0] || line[0] == '#') continue;
        char op[32] = {0};
        long a = 0, b = 0, c = 0, d = 0, e = 0;
        char hex[512] = {0};
        int k = sscanf(line, "%31s %ld %ld %ld %ld %ld", op, &a, &b, &c, &d, &e);
        n++;
        if (strcmp(op, "init") == 0 && k == 2) {
            glide_device_init(&dev, NULL, (uint32_t)a, 0);
        } else if (strcmp(op, "step") == 0 && k == 2) {
            glide_device_step(&dev, (uint32_t)a);
        } else if (strcmp(op, "run") == 0 && k == 4 && c > 0) {
            for (long t = a; t <= b; t += c) glide_device_step(&dev, (uint32_t)t);
        } else if (strcmp(op, "command") == 0 && k == 6) {
            glide_frame_t f = command((int16_t)b, (int16_t)c, (uint8_t)d);
            f.u.command.mode = (uint8_t)e;
            feed(&dev, &f, (uint32_t)a);
        } else if (strcmp(op, "heartbeat") == 0 && k == 2) {
            glide_frame_t f;
            memset(&f, 0, sizeof f);
            f.type = GLIDE_TYPE_HEARTBEAT;
            feed(&dev, &f, (uint32_t)a);
        } else if (strcmp(op, "bytes") == 0 && sscanf(line, "%31s %ld %511s", op, &a, hex) == 3) {
            uint8_t bytes[256];
            int nb = parse_hex(hex, bytes, sizeof bytes);
            CHECK(nb >= 0, "line %d: bad hex", lineno);
            for (int i = 0; i < nb; i++) glide_device_on_byte(&dev, bytes[i], (uint32_t)a);
        } else if (strcmp(op, "expect") == 0 && k == 5) {
            CHECK(dev.servo_cdeg[0] == a && dev.servo_cdeg[1] == b && dev.motors == c && dev.watchdog_tripped == d,
                  "line %d: got %d %d %u %u", lineno, dev.servo_cdeg[0], dev.servo_cdeg[1], dev.motors,
                  dev.watchdog_tripped);
        } else if (strcmp(op, "expect_faults") == 0 && k == 2) {
            CHECK(dev.faults == a, "line %d: faults %u", lineno, dev.faults);
        } else if (strcmp(op, "expect_tx") == 0 && k == 3) {
            CHECK(dev.states_sent == (uint32_t)a && dev.hellos_sent == (uint32_t)b, "line %d: tx %lu %lu", lineno,
                  (unsigned long)dev.states_sent, (unsigned long)dev.hellos_sent);
        } else if (strcmp(op, "expect_rejected") == 0 && k == 2) {
            CHECK(dev.frames_rejected == (uint32_t)a, "line %d: rejected %lu", lineno,
                  (unsigned long)dev.frames_rejected);
        } else {
            CHECK(0, "line %d: unknown or malformed: %s", lineno, line);
        }
    }
    fclose(fp);
    printf("behaviour.txt: %d lines\n", n);
}

int main(int argc, char **argv)
{
    const char *frames = argc > 1 ? argv[1] : "vectors/frames.txt";
    const char *behaviour = argc > 2 ? argv[2] : "vectors/behaviour.txt";
    test_crc();
    test_cobs_round_trips();
    test_frame_round_trips();
    test_rejections_and_resync();
    test_device_hal();
    test_frame_vectors(frames);
    test_behaviour(behaviour);
    printf("%d checks, %d failures\n", checks, failures);
    return failures == 0 ? 0 : 1;
}
