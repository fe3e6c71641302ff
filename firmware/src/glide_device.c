/**
 * @file glide_device.c
 * @brief ArUcoGlide device behaviour (see glide_device.h): the portable logic the ESP32 sketch
 *        and the host tests share.
 */
#include "glide_device.h"

static int16_t clamp_cdeg(int16_t v, uint16_t *faults)
{
    if (v < GLIDE_SERVO_MIN_CDEG) {
        *faults |= GLIDE_FAULT_TARGET_CLAMPED;
        return GLIDE_SERVO_MIN_CDEG;
    }
    if (v > GLIDE_SERVO_MAX_CDEG) {
        *faults |= GLIDE_FAULT_TARGET_CLAMPED;
        return GLIDE_SERVO_MAX_CDEG;
    }
    return v;
}

static void send(glide_device_t *dev, glide_frame_t *f)
{
    uint8_t wire[GLIDE_MAX_WIRE];
    f->seq = dev->tx_seq++;
    size_t n = glide_encode(f, wire, sizeof wire);
    if (n > 0 && dev->hal.uart_write) {
        dev->hal.uart_write(dev->hal.ctx, wire, n);
    }
}

void glide_device_init(glide_device_t *dev, const glide_hal_t *hal, uint32_t firmware_version, uint32_t now_ms)
{
    glide_hal_t none = {0, 0, 0, 0};
    dev->hal = hal ? *hal : none;
    glide_decoder_init(&dev->decoder);
    dev->firmware_version = firmware_version;
    for (int i = 0; i < 2; i++) {
        dev->servo_cdeg[i] = GLIDE_SERVO_CENTRE_CDEG;
        dev->target_cdeg[i] = GLIDE_SERVO_CENTRE_CDEG;
    }
    dev->motors = 0;
    dev->watchdog_tripped = 0;
    dev->faults = 0;
    dev->booted = 0;
    dev->tx_seq = 0;
    dev->last_step_ms = now_ms;
    dev->last_rx_ms = now_ms;
    dev->last_state_ms = now_ms;
    dev->last_hello_ms = now_ms;
    dev->frames_rejected = 0;
    dev->states_sent = 0;
    dev->hellos_sent = 0;
}

void glide_device_on_byte(glide_device_t *dev, uint8_t byte, uint32_t now_ms)
{
    glide_frame_t f;
    int r = glide_decoder_push(&dev->decoder, byte, &f);
    if (r == GLIDE_OK_FRAME) {
        glide_device_on_frame(dev, &f, now_ms);
    } else if (r < 0) {
        dev->frames_rejected++;
        dev->faults |= GLIDE_FAULT_RX_REJECTED;
    }
}

void glide_device_on_frame(glide_device_t *dev, const glide_frame_t *f, uint32_t now_ms)
{
    switch (f->type) {
    case GLIDE_TYPE_COMMAND:
        dev->faults &= (uint16_t)~GLIDE_FAULT_TARGET_CLAMPED;
        dev->target_cdeg[0] = clamp_cdeg(f->u.command.servo_lower_cdeg, &dev->faults);
        dev->target_cdeg[1] = clamp_cdeg(f->u.command.servo_upper_cdeg, &dev->faults);
        dev->motors = (uint8_t)(f->u.command.motors & (GLIDE_MOTOR_LEFT | GLIDE_MOTOR_RIGHT));
        dev->watchdog_tripped = 0;
        dev->last_rx_ms = now_ms;
        break;
    case GLIDE_TYPE_HEARTBEAT:
        /* Keeps the watchdog from tripping; only a COMMAND clears a tripped one. */
        dev->last_rx_ms = now_ms;
        break;
    default:
        break;
    }
}

static int16_t approach(int16_t at, int16_t target, int32_t max_step)
{
    int32_t d = (int32_t)target - (int32_t)at;
    if (d > max_step) {
        d = max_step;
    } else if (d < -max_step) {
        d = -max_step;
    }
    return (int16_t)((int32_t)at + d);
}

void glide_device_step(glide_device_t *dev, uint32_t now_ms)
{
    uint32_t dt = now_ms - dev->last_step_ms;
    if (dt > GLIDE_MAX_STEP_MS) {
        dt = GLIDE_MAX_STEP_MS;
    }
    dev->last_step_ms = now_ms;

    if (!dev->watchdog_tripped && (uint32_t)(now_ms - dev->last_rx_ms) > GLIDE_LINK_WATCHDOG_MS) {
        dev->watchdog_tripped = 1;
        dev->motors = GLIDE_MOTOR_LEFT | GLIDE_MOTOR_RIGHT;
        dev->target_cdeg[0] = dev->servo_cdeg[0];
        dev->target_cdeg[1] = dev->servo_cdeg[1];
    }

    int32_t max_step = (int32_t)dt * GLIDE_SERVO_CDEG_PER_MS;
    for (uint8_t i = 0; i < 2; i++) {
        dev->servo_cdeg[i] = approach(dev->servo_cdeg[i], dev->target_cdeg[i], max_step);
        if (dev->hal.servo_write) {
            dev->hal.servo_write(dev->hal.ctx, i, dev->servo_cdeg[i]);
        }
        if (dev->hal.motor_write) {
            dev->hal.motor_write(dev->hal.ctx, i, (uint8_t)((dev->motors >> i) & 1u));
        }
    }

    glide_frame_t f;
    if (!dev->booted || (uint32_t)(now_ms - dev->last_hello_ms) >= GLIDE_HELLO_PERIOD_MS) {
        f.type = GLIDE_TYPE_HELLO;
        f.u.hello.firmware_version = dev->firmware_version;
        f.u.hello.protocol_version = GLIDE_PROTO_VERSION;
        send(dev, &f);
        dev->last_hello_ms = now_ms;
        dev->hellos_sent++;
    }
    if (!dev->booted || (uint32_t)(now_ms - dev->last_state_ms) >= GLIDE_STATE_PERIOD_MS) {
        f.type = GLIDE_TYPE_STATE;
        f.u.state.servo_lower_cdeg = dev->servo_cdeg[0];
        f.u.state.servo_upper_cdeg = dev->servo_cdeg[1];
        f.u.state.motors = dev->motors;
        f.u.state.link_watchdog_tripped = dev->watchdog_tripped;
        f.u.state.faults = dev->faults;
        f.u.state.firmware_version = dev->firmware_version;
        send(dev, &f);
        dev->faults &= (uint16_t)~GLIDE_FAULT_RX_REJECTED;
        dev->last_state_ms = now_ms;
        dev->states_sent++;
    }
    dev->booted = 1;
}
