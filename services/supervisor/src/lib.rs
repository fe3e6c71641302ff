//! The safety supervisor's logic: plain Rust, no IPC and no stage runtime (the stage that wires
//! it to its services is `stage/`, the `glide-supervisor` binary):
//!
//! - [`modes`]: the paper's four safety modes on the whole-body separation, FDCM with its
//!   hysteresis and deliberate release and its reasons, the trust checks on every input
//!   (staleness, NaN, unknown enum values, time going backwards), the vibration motors per
//!   mode, and the published safety state of a verdict; `[safety]` of the workcell config
//!   ([`SafetyParams`]);
//! - [`orientation`]: the hysteresis controller that turns the wearable's two servos so the
//!   marker stays near 40° about the camera y axis and 20° about its x axis; `[orientation]`
//!   ([`OrientationParams`]).
//!
//! Units are SI (metres, radians, seconds; times are `CLOCK_MONOTONIC` nanoseconds passed in
//! by the caller), and spatial names carry their frame (`_base`: the UR10's base frame).

pub mod modes;
pub mod orientation;

pub use modes::{Inputs, ModeMachine, SafetyParams, Verdict, motors_for_mode};
pub use orientation::{
    OrientationParams, SERVO_CENTRE_RAD, SERVO_HISTORY_LEN, SERVO_RANGE_RAD, ServoController,
    ServoHistory, measured_servo_angles, model_inclinations,
};
