//! The safety supervisor stage. Its logic is plain Rust without IPC; [`run`] wires it to its
//! services:
//!
//! - [`modes`]: the paper's four safety modes from the TCP–hand distance `d_RO`, FDCM with the
//!   `d_DCT` hysteresis and its reasons, the trust checks on every input (staleness, NaN,
//!   unknown enum values, time going backwards), and the vibration motors per mode;
//! - [`orientation`]: the hysteresis controller that turns the wearable's two servos so the
//!   marker stays near 40° about the camera y axis and 20° about its x axis.
//!
//! Units are SI (metres, radians, seconds; times are `CLOCK_MONOTONIC` nanoseconds passed in
//! by the caller), and spatial names carry their frame (`_base`: the UR10's base frame).

pub mod modes;
pub mod orientation;
pub mod run;

pub use modes::{Inputs, ModeMachine, SafetyParamError, SafetyParams, Verdict, motors_for_mode};
pub use orientation::{
    OrientationParamError, OrientationParams, SERVO_CENTRE_RAD, ServoController, measured_servo_angles, model_inclinations,
};
