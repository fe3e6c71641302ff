/**
 * @file glide_proto.h
 * @brief ArUcoGlide link protocol: frame layout, COBS framing, CRC-16/CCITT-FALSE and a
 *        streaming decoder that resynchronises at the next 0x00 delimiter. Portable C99, no heap.
 *        The byte layout is specified in firmware/PROTOCOL.md; the Rust twin is
 *        services/wearable-link/src/protocol.rs and both are checked against
 *        firmware/vectors/frames.txt.
 */
#ifndef GLIDE_PROTO_H
#define GLIDE_PROTO_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Protocol version carried in every frame's first byte. */
#define GLIDE_PROTO_VERSION 1u
/** The firmware's version: major << 16 | minor << 8 | patch (1.0.0). */
#define GLIDE_FIRMWARE_VERSION 0x00010000ul

/** Largest decoded frame (version..CRC), bytes. */
#define GLIDE_MAX_FRAME 64u
/** Largest COBS-encoded frame without its delimiter (one code byte per 254 data bytes). */
#define GLIDE_MAX_ENCODED (GLIDE_MAX_FRAME + 1u)
/** Largest frame on the wire: encoded bytes plus the 0x00 delimiter. */
#define GLIDE_MAX_WIRE (GLIDE_MAX_ENCODED + 1u)
/** Header (version, type, seq) plus CRC, bytes. */
#define GLIDE_OVERHEAD 5u

/** Frame types. */
#define GLIDE_TYPE_COMMAND 0x01u   /**< PC → device, 6-byte payload */
#define GLIDE_TYPE_HEARTBEAT 0x02u /**< PC → device, empty payload */
#define GLIDE_TYPE_STATE 0x81u     /**< device → PC, 12-byte payload */
#define GLIDE_TYPE_HELLO 0x82u     /**< device → PC, 5-byte payload */

#define GLIDE_LEN_COMMAND 6u
#define GLIDE_LEN_HEARTBEAT 0u
#define GLIDE_LEN_STATE 12u
#define GLIDE_LEN_HELLO 5u

/** Motor bits. */
#define GLIDE_MOTOR_LEFT 0x01u
#define GLIDE_MOTOR_RIGHT 0x02u

/** STATE fault bits. */
#define GLIDE_FAULT_RX_REJECTED 0x0001u   /**< a frame was rejected since the previous STATE */
#define GLIDE_FAULT_TARGET_CLAMPED 0x0002u /**< the last COMMAND asked for a target out of range */

/** Decoder results: > 0 a frame is ready, 0 need more bytes, < 0 a rejected frame. */
#define GLIDE_OK_FRAME 1
#define GLIDE_NEED_MORE 0
#define GLIDE_ERR_OVERSIZE (-1) /**< more than GLIDE_MAX_ENCODED bytes before a delimiter */
#define GLIDE_ERR_COBS (-2)     /**< a COBS code byte points past the end of the frame */
#define GLIDE_ERR_SHORT (-3)    /**< decoded frame shorter than header + CRC (truncated) */
#define GLIDE_ERR_CRC (-4)      /**< CRC mismatch */
#define GLIDE_ERR_VERSION (-5)  /**< version byte is not GLIDE_PROTO_VERSION */
#define GLIDE_ERR_TYPE (-6)     /**< unknown frame type */
#define GLIDE_ERR_LENGTH (-7)   /**< payload length wrong for the type */

typedef struct {
    int16_t servo_lower_cdeg; /**< target, centidegrees */
    int16_t servo_upper_cdeg; /**< target, centidegrees */
    uint8_t motors;           /**< bit0 left, bit1 right */
    uint8_t mode;             /**< SafetyMode wire value */
} glide_command_t;

typedef struct {
    int16_t servo_lower_cdeg; /**< reached, centidegrees */
    int16_t servo_upper_cdeg; /**< reached, centidegrees */
    uint8_t motors;           /**< bit0 left, bit1 right, as driven */
    uint8_t link_watchdog_tripped;
    uint16_t faults;          /**< GLIDE_FAULT_* bits */
    uint32_t firmware_version;
} glide_state_t;

typedef struct {
    uint32_t firmware_version;
    uint8_t protocol_version;
} glide_hello_t;

typedef struct {
    uint8_t type; /**< GLIDE_TYPE_* */
    uint8_t seq;
    union {
        glide_command_t command;
        glide_state_t state;
        glide_hello_t hello;
    } u;
} glide_frame_t;

/** CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor). */
uint16_t glide_crc16(const uint8_t *data, size_t len);

/** COBS-encodes `len` bytes into `out` (no delimiter); returns the encoded length, 0 if `cap`
 *  is too small. */
size_t glide_cobs_encode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);

/** COBS-decodes `len` bytes (no delimiter) into `out`; returns the decoded length or a
 *  negative GLIDE_ERR_* (GLIDE_ERR_COBS, GLIDE_ERR_OVERSIZE). */
int glide_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);

/** Encodes `f` as wire bytes including the trailing 0x00 into `out` (cap ≥ GLIDE_MAX_WIRE is
 *  always enough); returns the wire length, 0 on an unknown type or a too-small buffer. */
size_t glide_encode(const glide_frame_t *f, uint8_t *out, size_t cap);

/** Parses a decoded (un-COBSed) frame; returns GLIDE_OK_FRAME or a negative GLIDE_ERR_*. */
int glide_parse(const uint8_t *frame, size_t len, glide_frame_t *out);

/** Streaming decoder state. Zero-initialise or call glide_decoder_init. */
typedef struct {
    uint8_t buf[GLIDE_MAX_ENCODED];
    uint8_t len;
    uint8_t overflow;
} glide_decoder_t;

void glide_decoder_init(glide_decoder_t *d);

/** Feeds one byte; returns GLIDE_OK_FRAME with `out` filled, GLIDE_NEED_MORE, or a negative
 *  GLIDE_ERR_* when the bytes up to this delimiter were rejected. Empty frames (two delimiters
 *  in a row) are skipped silently. */
int glide_decoder_push(glide_decoder_t *d, uint8_t byte, glide_frame_t *out);

/** Short name of a decoder result ("oversize", "cobs", "short", "crc", "version", "type",
 *  "length"), as used in the test vectors. */
const char *glide_error_name(int code);

#ifdef __cplusplus
}
#endif

#endif /* GLIDE_PROTO_H */
