//! A simulated ArUcoGlide wearable: two SG90 servos that turn at their rated speed within their
//! range, two vibration motors, and the firmware's link watchdog (silence → both motors on,
//! servos held), as the real device is specified to behave.

use ipc_types::{WearableCommand, WearableState};

use crate::driver::{DriverError, WearableDriver};

/// SG90: about 0.1 s per 60° at 4.8 V.
pub const SERVO_SPEED_RAD_S: f64 = std::f64::consts::FRAC_PI_3 / 0.1;
/// Servo range, radians.
pub const SERVO_RANGE_RAD: (f64, f64) = (0.0, std::f64::consts::PI);
/// Silence after which the device warns the wearer by itself, seconds.
pub const LINK_WATCHDOG_S: f64 = 0.5;

/// The simulated device.
pub struct SimWearable {
    servo_rad: [f64; 2],
    target_rad: [f64; 2],
    motors: [bool; 2],
    silent_s: f64,
}

impl Default for SimWearable {
    fn default() -> Self {
        let centre = std::f64::consts::FRAC_PI_2;
        Self { servo_rad: [centre; 2], target_rad: [centre; 2], motors: [false; 2], silent_s: 0.0 }
    }
}

impl SimWearable {
    /// Servo angles now (lower, upper), radians.
    pub fn servo_rad(&self) -> [f64; 2] {
        self.servo_rad
    }
}

impl WearableDriver for SimWearable {
    fn cycle(&mut self, command: Option<&WearableCommand>, dt_s: f64) -> Result<WearableState, DriverError> {
        match command {
            Some(c) if c.servo_angle_rad.iter().all(|v| v.is_finite()) => {
                self.silent_s = 0.0;
                for i in 0..2 {
                    self.target_rad[i] = c.servo_angle_rad[i].clamp(SERVO_RANGE_RAD.0, SERVO_RANGE_RAD.1);
                    self.motors[i] = c.motor_on[i] != 0;
                }
            }
            _ => {
                self.silent_s += dt_s;
                if self.silent_s > LINK_WATCHDOG_S {
                    self.motors = [true, true];
                    self.target_rad = self.servo_rad;
                }
            }
        }
        let step = SERVO_SPEED_RAD_S * dt_s;
        for i in 0..2 {
            self.servo_rad[i] += (self.target_rad[i] - self.servo_rad[i]).clamp(-step, step);
        }
        Ok(WearableState {
            servo_angle_rad: self.servo_rad,
            motor_on: [u8::from(self.motors[0]), u8::from(self.motors[1])],
            link_up: 1,
            firmware_version: 0,
            ..WearableState::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(servo: [f64; 2], motors: [u8; 2]) -> WearableCommand {
        WearableCommand { servo_angle_rad: servo, motor_on: motors, ..WearableCommand::default() }
    }

    #[test]
    fn servos_turn_at_sg90_speed_within_range() {
        let mut w = SimWearable::default();
        let c = command([std::f64::consts::FRAC_PI_2 + 1.0, 4.0], [1, 0]);
        let s = w.cycle(Some(&c), 0.05).expect("sim");
        // 10.47 rad/s for 50 ms: 0.52 rad.
        assert!((s.servo_angle_rad[0] - (std::f64::consts::FRAC_PI_2 + SERVO_SPEED_RAD_S * 0.05)).abs() < 1e-12);
        assert_eq!(s.motor_on, [1, 0]);
        for _ in 0..20 {
            w.cycle(Some(&c), 0.05).expect("sim");
        }
        let s = w.cycle(Some(&c), 0.05).expect("sim");
        assert!((s.servo_angle_rad[0] - (std::f64::consts::FRAC_PI_2 + 1.0)).abs() < 1e-12);
        assert!((s.servo_angle_rad[1] - std::f64::consts::PI).abs() < 1e-12, "clamped to the range");
    }

    #[test]
    fn silence_turns_both_motors_on_and_holds_the_servos() {
        let mut w = SimWearable::default();
        w.cycle(Some(&command([1.0, 2.0], [0, 0])), 0.01).expect("sim");
        // Within the watchdog's limit the servos go on to the last target.
        let mut s = w.cycle(None, 0.3).expect("sim");
        assert_eq!(s.motor_on, [0, 0]);
        assert_eq!(s.servo_angle_rad, [1.0, 2.0]);
        let held = w.servo_rad();
        s = w.cycle(None, 0.3).expect("sim");
        assert_eq!(s.motor_on, [1, 1]);
        assert_eq!(s.servo_angle_rad, held);
        let bad = command([f64::NAN, 1.0], [0, 0]);
        s = w.cycle(Some(&bad), 0.01).expect("sim");
        assert_eq!(s.motor_on, [1, 1], "a malformed command is no command");
    }
}
