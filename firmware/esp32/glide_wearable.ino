/**
 * @file glide_wearable.ino
 * @brief ArUcoGlide wearable firmware entry for the ESP32 (Arduino core): Bluetooth SPP serial,
 *        two SG90 servos on LEDC PWM, two vibration motors on GPIOs, and the portable logic in
 *        ../src (glide_proto, glide_device) that the host tests cover. Thin on purpose.
 *        Build: copy or symlink ../src/glide_*.{h,c} next to this sketch. Not compiled in CI.
 */
#include <BluetoothSerial.h>

extern "C" {
#include "glide_device.h"
#include "glide_proto.h"
}

static const int SERVO_PIN[2] = {18, 19};
static const int MOTOR_PIN[2] = {25, 26};
static const int SERVO_CHANNEL[2] = {0, 1};
static const int SERVO_HZ = 50, SERVO_BITS = 16;
/* SG90: 0.5 ms .. 2.5 ms pulse for 0..180 degrees, in a 20 ms period. */
static const uint32_t PULSE_MIN_US = 500, PULSE_MAX_US = 2500, PERIOD_US = 20000;

static BluetoothSerial bt;
static glide_device_t dev;

static void servo_write(void *, uint8_t i, int16_t cdeg)
{
    if (i > 1) return;
    uint32_t us = PULSE_MIN_US + (uint32_t)cdeg * (PULSE_MAX_US - PULSE_MIN_US) / 18000u;
    ledcWrite(SERVO_CHANNEL[i], us * ((1u << SERVO_BITS) - 1u) / PERIOD_US);
}

static void motor_write(void *, uint8_t i, uint8_t on)
{
    if (i < 2) digitalWrite(MOTOR_PIN[i], on ? HIGH : LOW);
}

static void uart_write(void *, const uint8_t *bytes, size_t len)
{
    if (bt.hasClient()) bt.write(bytes, len);
}

void setup()
{
    for (int i = 0; i < 2; i++) {
        ledcSetup(SERVO_CHANNEL[i], SERVO_HZ, SERVO_BITS);
        ledcAttachPin(SERVO_PIN[i], SERVO_CHANNEL[i]);
        pinMode(MOTOR_PIN[i], OUTPUT);
        digitalWrite(MOTOR_PIN[i], LOW);
    }
    bt.begin("ArUcoGlide");
    glide_hal_t hal = {nullptr, servo_write, motor_write, uart_write};
    glide_device_init(&dev, &hal, GLIDE_FIRMWARE_VERSION, millis());
}

void loop()
{
    uint32_t now = millis();
    while (bt.available() > 0) {
        int b = bt.read();
        if (b >= 0) glide_device_on_byte(&dev, (uint8_t)b, now);
    }
    glide_device_step(&dev, now);
    delay(1);
}
