/**
 * @file glide_device.h
 * @brief ArUcoGlide device behaviour, hardware-independent: two SG90 servos (0–180°, at most
 *        60° per 0.1 s), two vibration motors, the link watchdog (500 ms without a valid
 *        COMMAND or HEARTBEAT → both motors on, servos held, flagged in STATE until the next
 *        COMMAND), HELLO at boot and every 1 s, STATE every 20 ms. Hardware is reached only
 *        through glide_hal_t so the host tests drive it; the Rust twin is
 *        tools/sim/wearable/src/device.rs.
 */
#ifndef GLIDE_DEVICE_H
#define GLIDE_DEVICE_H

#include <stddef.h>
#include <stdint.h>

#include "glide_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GLIDE_SERVO_MIN_CDEG 0
#define GLIDE_SERVO_MAX_CDEG 18000
#define GLIDE_SERVO_CENTRE_CDEG 9000
/** SG90 rated speed: 60° per 0.1 s = 60 centidegrees per millisecond. */
#define GLIDE_SERVO_CDEG_PER_MS 60
#define GLIDE_LINK_WATCHDOG_MS 500u
#define GLIDE_STATE_PERIOD_MS 20u
#define GLIDE_HELLO_PERIOD_MS 1000u
/** Longest time step applied at once (a stalled loop does not overflow the arithmetic). */
#define GLIDE_MAX_STEP_MS 1000u

/** The hardware, as function pointers; any may be NULL. */
typedef struct {
    void *ctx;
    /** Servo `index` (0 lower, 1 upper) to `cdeg` centidegrees, 0..18000. */
    void (*servo_write)(void *ctx, uint8_t index, int16_t cdeg);
    /** Motor `index` (0 left, 1 right) on (1) or off (0). */
    void (*motor_write)(void *ctx, uint8_t index, uint8_t on);
    /** Sends `len` bytes on the serial link (one whole frame per call). */
    void (*uart_write)(void *ctx, const uint8_t *bytes, size_t len);
} glide_hal_t;

typedef struct {
    glide_hal_t hal;
    glide_decoder_t decoder;
    uint32_t firmware_version;
    int16_t servo_cdeg[2];  /**< position now (lower, upper) */
    int16_t target_cdeg[2]; /**< where each servo is going */
    uint8_t motors;         /**< GLIDE_MOTOR_* bits as driven */
    uint8_t watchdog_tripped;
    uint16_t faults;        /**< GLIDE_FAULT_* bits for the next STATE */
    uint8_t booted;         /**< 0 until the first step sent HELLO */
    uint8_t tx_seq;
    uint32_t last_step_ms, last_rx_ms, last_state_ms, last_hello_ms;
    uint32_t frames_rejected;
    uint32_t states_sent, hellos_sent;
} glide_device_t;

/** Boot at `now_ms`: servos centred, motors off, watchdog armed from now. */
void glide_device_init(glide_device_t *dev, const glide_hal_t *hal, uint32_t firmware_version, uint32_t now_ms);

/** A byte arrived on the link at `now_ms`. */
void glide_device_on_byte(glide_device_t *dev, uint8_t byte, uint32_t now_ms);

/** A decoded frame arrived at `now_ms` (COMMAND and HEARTBEAT act; other types are ignored). */
void glide_device_on_frame(glide_device_t *dev, const glide_frame_t *f, uint32_t now_ms);

/** Advances to `now_ms`: watchdog, servo motion, HAL writes, HELLO/STATE when due. */
void glide_device_step(glide_device_t *dev, uint32_t now_ms);

#ifdef __cplusplus
}
#endif

#endif /* GLIDE_DEVICE_H */
